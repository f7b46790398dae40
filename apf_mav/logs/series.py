"""What reading a log gives: a :class:`TelemetryLog` of :class:`VehicleLog` time series,
one per MAVLink system id that reports a position (docs/design.md §6). Both readers
(:mod:`~apf_mav.logs.tlog_reader`, :mod:`~apf_mav.logs.ulog`) build these."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apf_mav.mavlink.protocol import LANDED_IN_AIR

__all__ = [
    "BoolArray",
    "Diagnostic",
    "FloatArray",
    "IntArray",
    "StatusText",
    "TelemetryLog",
    "VehicleLog",
    "hold",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Diagnostic:
    """One named series: NAMED_VALUE_FLOAT values (m,) or DEBUG_VECT vectors (m, 3)."""

    t: FloatArray
    values: FloatArray


@dataclass(frozen=True)
class StatusText:
    t: float
    system_id: int
    severity: int
    text: str


@dataclass
class VehicleLog:
    """The time series of one vehicle (one MAVLink system id).

    Attributes
    ----------
    system_id : its MAVLink system id
    t : (k,) seconds since the log's start, of each position sample
    position : (k, 3) ENU metres (the log's frame, see :attr:`frame`)
    velocity : (k, 3) ENU m/s
    frame : "enu" (at the log's origin) or "local" (its own local frame, no geodetic anchor)
    mode_t, mode : (h,) times and names of its HEARTBEATs' flight modes
    armed : (h,) armed flags of the same HEARTBEATs
    landed_t, landed_state : (e,) EXTENDED_SYS_STATE landed states (MAV_LANDED_STATE)
    setpoint_t : (s,) times of the velocity setpoints sent to it
    setpoint_velocity : (s, 3) ENU m/s (nan where the setpoint ignored velocity)
    setpoint_type_mask : (s,) the setpoints' type_mask
    diagnostics : name -> series, the planner's values for this vehicle
    home : its first HOME_POSITION (lat°, lon°, alt m AMSL), if any
    autopilot : the MAV_AUTOPILOT its HEARTBEATs name (0 if none: a log of bare positions)
    """

    system_id: int
    t: FloatArray
    position: FloatArray
    velocity: FloatArray
    frame: str = "enu"
    mode_t: FloatArray = field(default_factory=lambda: np.zeros(0))
    mode: NDArray[np.object_] = field(default_factory=lambda: np.zeros(0, dtype=object))
    armed: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    landed_t: FloatArray = field(default_factory=lambda: np.zeros(0))
    landed_state: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    setpoint_t: FloatArray = field(default_factory=lambda: np.zeros(0))
    setpoint_velocity: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    setpoint_type_mask: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    diagnostics: dict[str, Diagnostic] = field(default_factory=dict)
    home: tuple[float, float, float] | None = None
    autopilot: int = 0

    def mode_at(self, t: FloatArray) -> NDArray[np.object_]:
        """The flight mode in force at each time (``""`` before the first HEARTBEAT)."""
        return hold(self.mode_t, self.mode, t, "")

    def armed_at(self, t: FloatArray) -> BoolArray:
        """Armed at each time (False before the first HEARTBEAT)."""
        out: BoolArray = hold(self.mode_t, self.armed, t, False).astype(bool)
        return out

    def airborne_at(self, t: FloatArray) -> BoolArray:
        """In the air at each time: EXTENDED_SYS_STATE where the log has it, else armed,
        else (a log of positions only) always."""
        if len(self.landed_t):
            state = hold(self.landed_t, self.landed_state, t, 0)
            out: BoolArray = np.isin(state, LANDED_IN_AIR)
            return out
        if len(self.mode_t):
            return self.armed_at(t)
        return np.ones(len(t), dtype=bool)


@dataclass
class TelemetryLog:
    """A whole log.

    Attributes
    ----------
    path : the file read
    format : "tlog" or "ulog"
    origin : (lat°, lon°, alt m AMSL) of the ENU frame
    origin_source : where the origin came from ("mission", "HOME_POSITION of system 1", ...)
    vehicles : system id -> its series, in system id order
    statustexts : every STATUSTEXT, in order
    diagnostics : NAMED_VALUE_FLOAT / DEBUG_VECT series not tied to one vehicle
    records : valid records read
    skipped : corrupt or truncated records (and runs of garbage) skipped, with records
        whose timestamp or position is damage (docs/design.md §6)
    skipped_bytes : bytes those took
    clock_steps : steps of the recording's clock taken out of the times (a .tlog's clock
        set mid-flight: not damage)
    duration : seconds from the first to the last record
    start_usec : the first record's timestamp (µs, as in the file)
    record_offsets, record_lengths, record_usec : (r,) the valid .tlog records' packets
        (byte offset and length of the packet, its timestamp): what ``--stream`` re-sends
    """

    path: Path
    format: str
    origin: tuple[float, float, float] | None
    origin_source: str
    vehicles: dict[int, VehicleLog]
    statustexts: list[StatusText]
    diagnostics: dict[str, Diagnostic]
    records: int
    skipped: int
    skipped_bytes: int
    duration: float
    start_usec: int
    clock_steps: int = 0
    record_offsets: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    record_lengths: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    record_usec: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def packets(self) -> Iterable[tuple[float, bytes]]:
        """(seconds since start, raw packet) of every valid .tlog record, in file order."""
        data = self.path.read_bytes()
        t = (self.record_usec - self.start_usec) / 1e6
        for ti, off, ln in zip(t, self.record_offsets, self.record_lengths, strict=True):
            yield float(ti), data[int(off) : int(off + ln)]


def hold(t_src: FloatArray, values: NDArray[Any], t: FloatArray, before: Any) -> NDArray[Any]:
    """Zero-order hold of ``values`` (at ``t_src``) at times ``t``; ``before`` earlier."""
    if len(t_src) == 0:
        return np.full(len(t), before, dtype=object if isinstance(before, str) else None)
    i = np.searchsorted(t_src, t, side="right") - 1
    out = values[np.maximum(i, 0)].copy()
    if (i < 0).any():
        if out.dtype == object:
            out[i < 0] = before
        else:
            out = np.where((i < 0).reshape(-1, *([1] * (out.ndim - 1))), before, out)
    return out
