"""PX4 ULog files (``.ulg``), read with pyulog as time series (:func:`read_ulog`).

*Damage.* pyulog reports corruption it skips (counted once: it does not say how much) but
stops silently where a file is cut short; a file whose reads end inside a message is cut
(counted too, with the bytes of the message cut; with corruption, the two are counted as
one). A file cut at a message boundary cannot be told from a whole one.
"""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
from numpy.typing import NDArray

from apf_mav.errors import TelemetryError
from apf_mav.files import regular_file
from apf_mav.logs.series import FloatArray, StatusText, TelemetryLog, VehicleLog
from apf_mav.mavlink.protocol import MAV_AUTOPILOT_PX4
from apf_mav.mavlink.px4 import NAV_STATE_NAMES

__all__ = ["ULOG_MAGIC", "read_ulog"]

#: The first bytes of every ULog file.
ULOG_MAGIC = b"ULog\x01\x12\x35"

_ULOG_TOPICS = [
    "vehicle_global_position",
    "vehicle_local_position",
    "vehicle_status",
    "vehicle_land_detected",
    "trajectory_setpoint",
    "home_position",
]


def read_ulog(
    path: str | Path, *, origin: tuple[float, float, float] | None = None
) -> TelemetryLog:
    """Read a PX4 ULog with pyulog: one vehicle, its system id from ``MAV_SYS_ID``."""
    from pyulog import ULog

    p = Path(path)
    regular_file(p, "a telemetry log", lambda problem: TelemetryError(problem, file=p))
    chatter = io.StringIO()  # pyulog prints its warnings about damage to stdout
    try:
        fh = _CutWatch(io.FileIO(p, "rb"))
        with fh, contextlib.redirect_stdout(chatter):  # pyulog closes it when done
            ulog = ULog(fh, _ULOG_TOPICS)
    except OSError as e:
        raise TelemetryError(f"cannot read: {e.strerror or e}", file=p) from None
    except Exception as e:  # pyulog raises bare Exceptions on damage
        raise TelemetryError(f"not a readable ULog: {_first_line(e)}", file=p) from None
    damaged = bool(getattr(ulog, "file_corruption", False)) or "corrupt" in chatter.getvalue()
    cut = fh.cut_at
    topics = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    sid = int(ulog.initial_parameters.get("MAV_SYS_ID", 1))
    t0 = int(ulog.start_timestamp)

    def sec(ts: NDArray[Any]) -> FloatArray:
        return (np.asarray(ts, dtype=np.int64) - t0) / 1e6

    # A topic that is present but empty (a log cut right after its header) holds nothing.
    gp = topics.get("vehicle_global_position")
    lp = topics.get("vehicle_local_position")
    gp = gp if gp is not None and len(gp["timestamp"]) else None
    lp = lp if lp is not None and len(lp["timestamp"]) else None
    if gp is None and lp is None:
        none = "no vehicle_global_position or vehicle_local_position"
        said = ["damaged (pyulog reports corruption)"] if damaged else []
        if cut is not None:
            said.append(f"cut short, {fh.size - cut} byte(s) into a message at byte {cut}")
        why = f" ({none})"
        if said:
            before = " before the cut" if cut is not None else ""
            why = f": the file is {' and '.join(said)}, with {none}{before}"
        raise TelemetryError(f"no vehicle positions in the ULog{why}", file=p)
    home: tuple[float, float, float] | None = None
    hp = topics.get("home_position")
    if hp is not None and len(hp["timestamp"]):
        home = (float(hp["lat"][0]), float(hp["lon"][0]), float(hp["alt"][0]))
    source = "mission"
    frame = "enu"
    if gp is not None:
        if origin is None:
            if home is not None:
                origin, source = home, f"first home_position of system {sid}"
            else:
                origin = (float(gp["lat"][0]), float(gp["lon"][0]), float(gp["alt"][0]))
                source = f"first vehicle_global_position of system {sid}"
        t = sec(gp["timestamp"])
        east, north, up = pymap3d.geodetic2enu(gp["lat"], gp["lon"], gp["alt"], *origin)
        pos = np.column_stack([east, north, up]).astype(float)
        if lp is not None:
            tl = sec(lp["timestamp"])
            vel = np.column_stack(
                [
                    np.interp(t, tl, lp["vy"]),
                    np.interp(t, tl, lp["vx"]),
                    -np.interp(t, tl, lp["vz"]),
                ]
            )
        else:
            vel = np.gradient(pos, t, axis=0) if len(t) > 1 else np.zeros_like(pos)
    else:
        assert lp is not None
        t = sec(lp["timestamp"])
        pos = np.column_stack([lp["y"], lp["x"], -lp["z"]]).astype(float)
        vel = np.column_stack([lp["vy"], lp["vx"], -lp["vz"]]).astype(float)
        ref = (float(lp["ref_lat"][0]), float(lp["ref_lon"][0]), float(lp["ref_alt"][0]))
        if origin is None:
            origin, source = ref, f"vehicle_local_position reference of system {sid}"
        if bool(lp["xy_global"][0]):
            pos = pos + np.array(pymap3d.geodetic2enu(*ref, *origin), dtype=float)
        else:
            frame = "local"
    v = VehicleLog(sid, t, pos, vel, frame=frame, home=home, autopilot=MAV_AUTOPILOT_PX4)
    vs = topics.get("vehicle_status")
    if vs is not None and len(vs["timestamp"]):
        v.mode_t = sec(vs["timestamp"])
        v.mode = np.array(
            [NAV_STATE_NAMES.get(int(s), f"NAV({int(s)})") for s in vs["nav_state"]], dtype=object
        )
        v.armed = np.asarray(vs["arming_state"]) == 2
    ld = topics.get("vehicle_land_detected")
    if ld is not None and len(ld["timestamp"]):
        v.landed_t = sec(ld["timestamp"])
        v.landed_state = np.where(np.asarray(ld["landed"]) != 0, 1, 2).astype(np.int64)
    ts_ = topics.get("trajectory_setpoint")
    if ts_ is not None and len(ts_["timestamp"]) and "velocity[0]" in ts_:
        v.setpoint_t = sec(ts_["timestamp"])
        v.setpoint_velocity = np.column_stack(
            [ts_["velocity[1]"], ts_["velocity[0]"], -np.asarray(ts_["velocity[2]"])]
        ).astype(float)
        v.setpoint_type_mask = np.zeros(len(v.setpoint_t), dtype=np.int64)
    end = int(ulog.last_timestamp)
    return TelemetryLog(
        path=p,
        format="ulog",
        origin=origin,
        origin_source=source,
        vehicles={sid: v},
        statustexts=[
            StatusText(float((m.timestamp - t0) / 1e6), sid, _level(m.log_level), m.message)
            for m in ulog.logged_messages
        ],
        diagnostics={},
        records=sum(len(d.data["timestamp"]) for d in ulog.data_list),
        # pyulog does not say how much it skipped; after corruption it may read a bogus size
        # to the end of the file, so a cut is counted with it as one
        skipped=int(damaged or cut is not None),
        skipped_bytes=0 if cut is None else fh.size - cut,
        duration=(end - t0) / 1e6,
        start_usec=t0,
    )


class _CutWatch(io.BufferedReader):
    """A ULog opened for pyulog, noting where the file ends inside a message: pyulog reads
    a message's 3-byte header, then its body, and stops without a word when either comes
    short (a clean end reads no header at all: nothing is left)."""

    def __init__(self, raw: io.FileIO) -> None:
        super().__init__(raw)
        self.size = os.fstat(raw.fileno()).st_size
        #: offset of the message the file ends inside, None if it ends between two
        self.cut_at: int | None = None
        self._header_at: int | None = None  # where the last 3-byte read started

    def read(self, size: int | None = -1, /) -> bytes:
        at = self.tell()
        data = super().read(size)
        if size is not None and size > 0 and (data or size != 3):
            # The last such read decides (a search for a sync marker after corruption
            # reads short at the end and goes on): a body short of its size, from its
            # header on, or a header cut inside.
            short = len(data) < size
            self.cut_at = (at - 3 if self._header_at == at - 3 else at) if short else None
        self._header_at = at if size == 3 else None
        return data


def _level(raw: Any) -> int:
    """ULog log levels are ASCII digits '0'..'7' (pyulog gives the byte value)."""
    level = int(raw)
    return level - ord("0") if level >= ord("0") else level


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else type(e).__name__
