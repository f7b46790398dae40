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
:meth:`TlogWriter.flush` is called every tick: a crash loses at most one tick.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

from pymavlink.dialects.v20 import common as mavlink

from apf_mav.errors import TelemetryError
from apf_mav.mavlink.protocol import CONTROLLER_COMPONENT, MAV_TYPE_GCS

__all__ = ["CONTROLLER_COMPONENT", "LATE_TICK_DIAGNOSTIC", "VELOCITY_TYPE_MASK", "TlogWriter"]

#: SET_POSITION_TARGET_LOCAL_NED type mask of a velocity + yaw setpoint (MAVSDK's).
VELOCITY_TYPE_MASK = 0x9C7
_STAMP = struct.Struct(">Q")
#: NAMED_VALUE_FLOAT written just before each tick's setpoints: the seconds the barrier's
#: model of the vehicles was run on for (``Motion.later``; 0 for a tick on time), so a
#: replan applies the same.
LATE_TICK_DIAGNOSTIC = "late"


def _usec() -> int:
    return time.time_ns() // 1000


class TlogWriter:
    """Append MAVLink 2 packets with timestamps to ``path`` (created with its folder)."""

    def __init__(self, path: str | Path, controller_system_id: int) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f: BinaryIO | None = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as e:
            raise TelemetryError(f"cannot write the flight log: {e.strerror}", file=path) from e
        self.controller_system_id = controller_system_id
        self._encoders: dict[tuple[int, int], Any] = {}
        self.records = 0
        self.boot = time.monotonic()

    def _encoder(self, system_id: int, component_id: int) -> Any:
        key = (system_id, component_id)
        enc = self._encoders.get(key)
        if enc is None:
            enc = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
            self._encoders[key] = enc
        return enc

    def write(self, msg: Any, system_id: int, component_id: int, usec: int | None = None) -> None:
        """Pack ``msg`` (a pymavlink message) as ``system_id/component_id`` and write it."""
        if self._f is None:
            return
        enc = self._encoder(system_id, component_id)
        packet: bytes = msg.pack(enc)
        enc.seq = (enc.seq + 1) & 0xFF
        self._f.write(_STAMP.pack(_usec() if usec is None else usec) + packet)
        self.records += 1

    def write_fields(
        self, usec: int, system_id: int, component_id: int, name: str, fields: dict[str, Any]
    ) -> bool:
        """Re-encode a message given as MAVSDK's field dict; False if it cannot be."""
        cls = _CLASSES.get(name)
        if cls is None:
            return False
        try:
            names, types = cls.fieldnames, cls.fieldtypes
            args = [_field(fields.get(f), t) for f, t in zip(names, types, strict=True)]
            msg = cls(*args)
            self.write(msg, system_id, component_id, usec)
        except (TypeError, ValueError, struct.error):
            return False
        return True

    # -- controller records ------------------------------------------------------------------
    def _boot_ms(self) -> int:
        return int((time.monotonic() - self.boot) * 1000) & 0xFFFFFFFF

    def setpoint(self, target_system: int, ned: tuple[float, float, float], yaw_rad: float) -> None:
        msg = mavlink.MAVLink_set_position_target_local_ned_message(
            self._boot_ms(), target_system, 1, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_TYPE_MASK,
            0.0, 0.0, 0.0, ned[0], ned[1], ned[2], 0.0, 0.0, 0.0, yaw_rad, 0.0,
        )  # fmt: skip
        self.write(msg, self.controller_system_id, CONTROLLER_COMPONENT)

    def debug_vect(self, name: str, x: float, y: float, z: float) -> None:
        msg = mavlink.MAVLink_debug_vect_message(name.encode()[:10], _usec(), x, y, z)
        self.write(msg, self.controller_system_id, CONTROLLER_COMPONENT)

    def named_value(self, name: str, value: float) -> None:
        msg = mavlink.MAVLink_named_value_float_message(self._boot_ms(), name.encode()[:10], value)
        self.write(msg, self.controller_system_id, CONTROLLER_COMPONENT)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """An event; texts longer than 50 characters are split over several STATUSTEXTs."""
        data = text.encode("utf-8", "replace")
        chunks = [data[i : i + 50] for i in range(0, len(data), 50)] or [b""]
        ident = (self.records & 0xFFFF) if len(chunks) > 1 else 0
        for k, chunk in enumerate(chunks):
            msg = mavlink.MAVLink_statustext_message(severity, chunk, ident, k)
            self.write(msg, self.controller_system_id, CONTROLLER_COMPONENT)

    def heartbeat(self) -> None:
        msg = mavlink.MAVLink_heartbeat_message(
            MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE, 3,
        )  # fmt: skip
        self.write(msg, self.controller_system_id, CONTROLLER_COMPONENT)

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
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


_CLASSES: dict[str, Any] = {cls.msgname: cls for cls in mavlink.mavlink_map.values()}


def _field(value: Any, ftype: str) -> Any:
    """A MAVSDK JSON field value as pymavlink packs it (missing → zero, null → nan)."""
    if ftype == "char":
        return b"" if value is None else str(value).encode("utf-8", "replace")
    if value is None:
        return float("nan") if ftype in ("float", "double") else 0
    return value
