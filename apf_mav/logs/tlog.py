"""The flight's .tlog (docs/design.md §6), written while flying.

Each record is ``struct.pack(">Q", unix_usec) + raw MAVLink 2 packet``, as MAVProxy and
QGroundControl write, so ``mavlogdump.py`` and MAVExplorer read it. What goes in:

- every vehicle's telemetry as MAVSDK received it — MAVSDK 4 gives fields, not bytes, so the
  fields are re-encoded with pymavlink under the vehicle's own system id (component 1);
- every velocity setpoint the controller handed to MAVSDK (SET_POSITION_TARGET_LOCAL_NED,
  frame LOCAL_NED, type_mask 0x9C7, as MAVSDK sends it);
- planner diagnostics (DEBUG_VECT per vehicle, NAMED_VALUE_FLOAT for the fleet: the least
  separation, the formation error and how late the tick was) and events
  (STATUSTEXT), under the controller's own system id.

One pymavlink encoder per source system id keeps each source's sequence numbers its own.

The encoding (pymavlink packs in Python: ~13 µs a message, 2 ms a tick at 50 vehicles) is
done by a writer thread, off the control loop: the loop only hands over what to write,
stamped when it happened, and :meth:`TlogWriter.flush` (called every tick) passes the tick's
batch on, which the thread writes and flushes to the file. A crash loses at most the batch
being written; :meth:`TlogWriter.close` writes everything handed over before it returns.
"""

from __future__ import annotations

import queue
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

from pymavlink.dialects.v20 import common as mavlink

from apf_mav.errors import TelemetryError
from apf_mav.mavlink.protocol import CONTROLLER_COMPONENT, MAV_TYPE_GCS

__all__ = [
    "CONTROLLER_COMPONENT",
    "GOAL_DISTANCE_DIAGNOSTIC",
    "LAG_DIAGNOSTIC",
    "LATE_TICK_DIAGNOSTIC",
    "VELOCITY_TYPE_MASK",
    "TlogWriter",
]

#: SET_POSITION_TARGET_LOCAL_NED type mask of a velocity + yaw setpoint (MAVSDK's).
VELOCITY_TYPE_MASK = 0x9C7
_STAMP = struct.Struct(">Q")
#: NAMED_VALUE_FLOAT written just before each tick's setpoints: the seconds the barrier's
#: model of the vehicles was run on for (``Motion.later``; 0 for a tick on time), so a
#: replan applies the same.
LATE_TICK_DIAGNOSTIC = "late"
#: The per-vehicle DEBUG_VECT ``apf<system id>`` ``apf-mav fly`` records every tick: x the
#: distance to its target (a follower's: to the slot flown), y its escape, z its speed.
GOAL_DISTANCE_DIAGNOSTIC = "apf"
#: The per-vehicle NAMED_VALUE_FLOAT ``lag<system id>``, written just before a tick's
#: setpoints when the lag the barrier plans the vehicle with changes: the fitted τ as a
#: multiple of its autopilot's model (apf_mav.control.response), so a replan applies the
#: same from that tick on.
LAG_DIAGNOSTIC = "lag"


def _usec() -> int:
    return time.time_ns() // 1000


#: One thing to write: how to build the message (a pymavlink class, or a builder), its
#: arguments, the source system and component, and the time (unix µs).
_Item = tuple[Callable[..., Any], tuple[Any, ...], int, int, int]


class TlogWriter:
    """Append MAVLink 2 packets with timestamps to ``path`` (created with its folder), from
    a writer thread (see the module's docstring)."""

    def __init__(self, path: str | Path, controller_system_id: int) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f: BinaryIO | None = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as e:
            raise TelemetryError(f"cannot write the flight log: {e.strerror}", file=path) from e
        self.controller_system_id = controller_system_id
        self._encoders: dict[tuple[int, int], Any] = {}
        self.records = 0  # handed over to be written
        self.boot = time.monotonic()
        self._pending: list[_Item] = []
        self._batches: queue.SimpleQueue[list[_Item] | None] = queue.SimpleQueue()
        self._error: OSError | None = None
        self._thread = threading.Thread(target=self._run, name="apf-mav-tlog", daemon=True)
        self._thread.start()

    # -- the writer thread ---------------------------------------------------------------------
    def _run(self) -> None:
        while (batch := self._batches.get()) is not None:
            if self._f is None or self._error is not None:
                continue
            try:
                for build, args, system_id, component_id, usec in batch:
                    self._write(build, args, system_id, component_id, usec)
                self._f.flush()
            except OSError as e:
                self._error = e

    def _write(
        self, build: Callable[..., Any], args: tuple[Any, ...], sid: int, comp: int, usec: int
    ) -> None:
        assert self._f is not None
        try:
            msg = build(*args)
            if msg is None:
                return
            enc = self._encoders.get((sid, comp))
            if enc is None:
                enc = mavlink.MAVLink(None, srcSystem=sid, srcComponent=comp)
                self._encoders[(sid, comp)] = enc
            packet: bytes = msg.pack(enc)
        except (TypeError, ValueError, struct.error):
            return  # fields MAVSDK gave that do not encode: not logged
        enc.seq = (enc.seq + 1) & 0xFF
        self._f.write(_STAMP.pack(usec) + packet)

    # -- what the loop hands over ------------------------------------------------------------
    def _put(
        self,
        build: Callable[..., Any],
        args: tuple[Any, ...],
        system_id: int,
        component_id: int,
        usec: int | None = None,
    ) -> None:
        self._pending.append(
            (build, args, system_id, component_id, _usec() if usec is None else usec)
        )
        self.records += 1

    def write_fields(
        self, usec: int, system_id: int, component_id: int, name: str, fields: dict[str, Any]
    ) -> bool:
        """Re-encode a message given as MAVSDK's field dict; False if there is no such
        message (fields that do not encode are left out when written)."""
        cls = _CLASSES.get(name)
        if cls is None:
            return False
        self._put(_from_fields, (cls, fields), system_id, component_id, usec)
        return True

    def _ours(self, build: Callable[..., Any], *args: Any) -> None:
        self._put(build, args, self.controller_system_id, CONTROLLER_COMPONENT)

    def _boot_ms(self) -> int:
        return int((time.monotonic() - self.boot) * 1000) & 0xFFFFFFFF

    def setpoint(self, target_system: int, ned: tuple[float, float, float], yaw_rad: float) -> None:
        self._ours(
            mavlink.MAVLink_set_position_target_local_ned_message,
            self._boot_ms(), target_system, 1, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_TYPE_MASK,
            0.0, 0.0, 0.0, ned[0], ned[1], ned[2], 0.0, 0.0, 0.0, yaw_rad, 0.0,
        )  # fmt: skip

    def debug_vect(self, name: str, x: float, y: float, z: float) -> None:
        self._ours(mavlink.MAVLink_debug_vect_message, name.encode()[:10], _usec(), x, y, z)

    def named_value(self, name: str, value: float) -> None:
        self._ours(
            mavlink.MAVLink_named_value_float_message, self._boot_ms(), name.encode()[:10], value
        )

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """An event; texts longer than 50 characters are split over several STATUSTEXTs."""
        data = text.encode("utf-8", "replace")
        chunks = [data[i : i + 50] for i in range(0, len(data), 50)] or [b""]
        # a chunked text's id: 1…65535 (0 means "not chunked", and its parts would not join)
        ident = (self.records % 0xFFFF) + 1 if len(chunks) > 1 else 0
        for k, chunk in enumerate(chunks):
            self._ours(mavlink.MAVLink_statustext_message, severity, chunk, ident, k)

    def heartbeat(self) -> None:
        self._ours(
            mavlink.MAVLink_heartbeat_message, MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE, 3,
        )  # fmt: skip

    def flush(self) -> None:
        """Hand what was given since the last flush to the writer thread (every tick)."""
        if self._error is not None:
            e, self._error = self._error, None
            raise TelemetryError(f"cannot write the flight log: {e.strerror}", file=self.path)
        if self._pending:
            batch, self._pending = self._pending, []
            self._batches.put(batch)

    def close(self) -> None:
        """Write everything handed over, then close the file."""
        if self._f is None:
            return
        if self._pending:
            self._batches.put(self._pending)
            self._pending = []
        self._batches.put(None)
        self._thread.join()
        self._f.close()
        self._f = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _from_fields(cls: Any, fields: dict[str, Any]) -> Any:
    """A pymavlink message of class ``cls`` from MAVSDK's field dict."""
    names, types = cls.fieldnames, cls.fieldtypes
    return cls(*[_field(fields.get(f), t) for f, t in zip(names, types, strict=True)])


_CLASSES: dict[str, Any] = {cls.msgname: cls for cls in mavlink.mavlink_map.values()}


def _field(value: Any, ftype: str) -> Any:
    """A MAVSDK JSON field value as pymavlink packs it (missing → zero, null → nan)."""
    if ftype == "char":
        return b"" if value is None else str(value).encode("utf-8", "replace")
    if value is None:
        return float("nan") if ftype in ("float", "double") else 0
    return value
