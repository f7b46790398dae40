"""Telemetry logs in: MAVLink .tlog files of any origin and PX4 ULog files, as time series.

:func:`read_log` reads a log into a :class:`TelemetryLog`: one :class:`VehicleLog` per
system that reports a position, mapped by MAVLink system id (DESIGN.md §6).

*Formats.* A .tlog is a run of records, each an 8-byte big-endian µs timestamp followed by
one raw MAVLink 1 or 2 packet, as MAVProxy, QGroundControl, ``sitl_mock`` and ``apf-mav fly``
write it. A PX4 ULog (``.ulg``, told apart by its magic bytes, not its name) is read with
pyulog.

*Frames.* Positions are ENU metres at ``origin`` (the mission's); without one, at the lowest
vehicle system id's first HOME_POSITION, else its first GPS_GLOBAL_ORIGIN, else its first
GLOBAL_POSITION_INT. They come from GLOBAL_POSITION_INT converted with pymap3d, so vehicles'
own local NED frames are never mixed; a vehicle that only sends LOCAL_POSITION_NED is placed
through its own GPS_GLOBAL_ORIGIN (or HOME_POSITION), else left in its local frame
(:attr:`VehicleLog.frame` says which). Velocities are ENU m/s. Times are seconds since the
log's first record.

*Damage.* The .tlog parser walks the records once in Python (only the framing: timestamp,
start byte, length) and does everything else — CRC checks, field decoding, per-system
grouping — vectorised with numpy, one message type at a time. A record whose start byte,
timestamp (more than :data:`MAX_BACKSTEP_S` before the previous one, or
:data:`MAX_GAP_S` after it) or CRC is wrong is skipped and counted; the parser then
resynchronises on the next record that frames, checks and is followed by another one. A
truncated last record is counted too. Nothing short of an empty file or a file without a
single valid record is fatal; those raise :class:`~apf_mav.errors.TelemetryError`.
"""

from __future__ import annotations

import contextlib
import io
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as _dialect

from apf_mav.errors import TelemetryError

__all__ = [
    "ARDUCOPTER_MODES",
    "LANDED_IN_AIR",
    "MAX_BACKSTEP_S",
    "MAX_GAP_S",
    "Diagnostic",
    "StatusText",
    "TelemetryLog",
    "VehicleLog",
    "decode_mode",
    "px4_mode_name",
    "read_log",
    "read_tlog",
    "read_ulog",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: A record more than this many seconds older than the one before it is taken as damage.
MAX_BACKSTEP_S = 60.0
#: A record more than this many seconds after the one before it is taken as damage.
MAX_GAP_S = 86_400.0
#: Timestamps at or above this (µs, the year 2255) are not timestamps.
_MAX_USEC = 1 << 53

ULOG_MAGIC = b"ULog\x01\x12\x35"

# MAVLink ids this reader decodes.
HEARTBEAT = 0
LOCAL_POSITION_NED = 32
GLOBAL_POSITION_INT = 33
GPS_GLOBAL_ORIGIN = 49
SET_POSITION_TARGET_LOCAL_NED = 84
POSITION_TARGET_LOCAL_NED = 85
EXTENDED_SYS_STATE = 245
HOME_POSITION = 242
DEBUG_VECT = 250
NAMED_VALUE_FLOAT = 251
STATUSTEXT = 253

_DECODED = (
    HEARTBEAT,
    LOCAL_POSITION_NED,
    GLOBAL_POSITION_INT,
    GPS_GLOBAL_ORIGIN,
    SET_POSITION_TARGET_LOCAL_NED,
    POSITION_TARGET_LOCAL_NED,
    EXTENDED_SYS_STATE,
    HOME_POSITION,
    DEBUG_VECT,
    NAMED_VALUE_FLOAT,
    STATUSTEXT,
)

#: MAV_LANDED_STATE values that count as airborne: IN_AIR, TAKEOFF, LANDING.
LANDED_IN_AIR = (2, 3, 4)

_MAV_AUTOPILOT_ARDUPILOTMEGA = 3
_MAV_AUTOPILOT_INVALID = 8
_MAV_AUTOPILOT_PX4 = 12
#: MAV_TYPE values of things that are not vehicles: GCS 6, ONBOARD_CONTROLLER 18,
#: GIMBAL 26, ADSB 27, CAMERA 30, CHARGING_STATION 31, ... (their heartbeats are ignored).
_NOT_VEHICLE_TYPES = frozenset({6, 18, 26, 27, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39})
_MAV_MODE_FLAG_SAFETY_ARMED = 128
_MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
#: SET_POSITION_TARGET type_mask bits that ignore vx, vy, vz.
_IGNORE_VELOCITY = 0b111000

# --- modes --------------------------------------------------------------------------------
_PX4_MAIN = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
    9: "SIMPLE",
    10: "TERMINATION",
}
_PX4_AUTO_SUB = {
    1: "READY",
    2: "TAKEOFF",
    3: "HOLD",
    4: "MISSION",
    5: "RTL",
    6: "LAND",
    7: "RTGS",
    8: "FOLLOW_TARGET",
    9: "PRECLAND",
    10: "VTOL_TAKEOFF",
}
_PX4_POSCTL_SUB = {1: "ORBIT", 2: "POSCTL_SLOW"}

#: ArduCopter's custom_mode numbers (also used by ArduPilot's multirotor MAV_TYPEs).
ARDUCOPTER_MODES = {
    0: "STABILIZE",
    1: "ACRO",
    2: "ALT_HOLD",
    3: "AUTO",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    7: "CIRCLE",
    9: "LAND",
    11: "DRIFT",
    13: "SPORT",
    14: "FLIP",
    15: "AUTOTUNE",
    16: "POSHOLD",
    17: "BRAKE",
    18: "THROW",
    19: "AVOID_ADSB",
    20: "GUIDED_NOGPS",
    21: "SMART_RTL",
    22: "FLOWHOLD",
    23: "FOLLOW",
    24: "ZIGZAG",
    25: "SYSTEMID",
    26: "AUTOROTATE",
    27: "AUTO_RTL",
}

#: PX4's vehicle_status.nav_state (ULog) as the names above.
_PX4_NAV_STATE = {
    0: "MANUAL",
    1: "ALTCTL",
    2: "POSCTL",
    3: "MISSION",
    4: "HOLD",
    5: "RTL",
    6: "POSCTL_SLOW",
    10: "ACRO",
    12: "DESCEND",
    13: "TERMINATION",
    14: "OFFBOARD",
    15: "STABILIZED",
    17: "TAKEOFF",
    18: "LAND",
    19: "FOLLOW_TARGET",
    20: "PRECLAND",
    21: "ORBIT",
    22: "VTOL_TAKEOFF",
}


def px4_mode_name(custom_mode: int) -> str:
    """PX4's ``custom_mode = main << 16 | sub << 24`` as a name (``OFFBOARD``, ``HOLD`` ...)."""
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    if main == 4:
        return _PX4_AUTO_SUB.get(sub, f"AUTO.{sub}")
    if main == 3 and sub in _PX4_POSCTL_SUB:
        return _PX4_POSCTL_SUB[sub]
    return _PX4_MAIN.get(main, f"PX4({main}.{sub})")


def decode_mode(autopilot: int, base_mode: int, custom_mode: int) -> str:
    """A HEARTBEAT's flight mode as a name: PX4 and ArduCopter decoded, others numbered."""
    if not base_mode & _MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return f"BASE({base_mode})"
    if autopilot == _MAV_AUTOPILOT_PX4:
        return px4_mode_name(custom_mode)
    if autopilot == _MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ARDUCOPTER_MODES.get(custom_mode, f"MODE({custom_mode})")
    return f"MODE({custom_mode})"


# --- results ------------------------------------------------------------------------------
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

    def mode_at(self, t: FloatArray) -> NDArray[np.object_]:
        """The flight mode in force at each time (``""`` before the first HEARTBEAT)."""
        return _hold(self.mode_t, self.mode, t, "")

    def armed_at(self, t: FloatArray) -> BoolArray:
        """Armed at each time (False before the first HEARTBEAT)."""
        out: BoolArray = _hold(self.mode_t, self.armed, t, False).astype(bool)
        return out

    def airborne_at(self, t: FloatArray) -> BoolArray:
        """In the air at each time: EXTENDED_SYS_STATE where the log has it, else armed,
        else (a log of positions only) always."""
        if len(self.landed_t):
            state = _hold(self.landed_t, self.landed_state, t, 0)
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
    skipped : corrupt or truncated records (and runs of garbage) skipped
    skipped_bytes : bytes those took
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
    record_offsets: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    record_lengths: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    record_usec: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def packets(self) -> Iterable[tuple[float, bytes]]:
        """(seconds since start, raw packet) of every valid .tlog record, in file order."""
        data = self.path.read_bytes()
        t = (self.record_usec - self.start_usec) / 1e6
        for ti, off, ln in zip(t, self.record_offsets, self.record_lengths, strict=True):
            yield float(ti), data[int(off) : int(off + ln)]


def read_log(path: str | Path, *, origin: tuple[float, float, float] | None = None) -> TelemetryLog:
    """Read a .tlog or a .ulg (told apart by content); see the module docs.

    Parameters
    ----------
    path : the log
    origin : (lat°, lon°, alt m AMSL) of the ENU frame, normally the mission's
    """
    p = Path(path)
    try:
        with p.open("rb") as f:
            head = f.read(len(ULOG_MAGIC))
    except OSError as e:
        raise TelemetryError(f"cannot read: {e.strerror or e}", file=p) from None
    if head == ULOG_MAGIC:
        return read_ulog(p, origin=origin)
    return read_tlog(p, origin=origin)


# --- .tlog: framing -----------------------------------------------------------------------
def _crc_extra() -> dict[int, int]:
    return {msgid: cls.crc_extra for msgid, cls in _dialect.mavlink_map.items()}


_CRC_EXTRA = _crc_extra()


def _x25(data: bytes | bytearray | memoryview, extra: int) -> int:
    crc = 0xFFFF
    for b in bytes(data) + bytes((extra,)):
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def _frame_len(data: bytes, f: int) -> int:
    """Length of the MAVLink frame starting at ``f`` from its header, 0 if it cannot start
    one (``data`` must hold at least ``f + 3`` bytes)."""
    magic = data[f]
    if magic == 0xFD:
        return 12 + data[f + 1] + (13 if data[f + 2] & 1 else 0)
    if magic == 0xFE:
        return 8 + data[f + 1]
    return 0


def _crc_ok(data: bytes, f: int) -> bool | None:
    """The frame at ``f``'s CRC is right (None: unknown message, cannot tell)."""
    v2 = data[f] == 0xFD
    ln = data[f + 1]
    hdr = 10 if v2 else 6
    msgid = (data[f + 7] | data[f + 8] << 8 | data[f + 9] << 16) if v2 else data[f + 5]
    extra = _CRC_EXTRA.get(msgid)
    if extra is None:
        return None
    end = f + hdr + ln
    got = data[end] | data[end + 1] << 8
    return _x25(data[f + 1 : end], extra) == got


def _walk(data: bytes) -> tuple[list[int], int, int]:
    """Record starts of a .tlog, and (skipped records or runs, skipped bytes).

    Only framing is checked in the main loop; the CRC of every record is checked later,
    vectorised. After damage, a position is taken as the next record only if it frames,
    its timestamp is plausible, its CRC checks, and the record after it frames too (or it
    ends the file).
    """
    n = len(data)
    starts: list[int] = []
    append = starts.append
    skipped = skipped_bytes = 0
    back = int(MAX_BACKSTEP_S * 1e6)
    gap = int(MAX_GAP_S * 1e6)
    from_bytes = int.from_bytes
    pos = 0
    prev = -1  # timestamp of the last accepted record (-1: none yet: resynchronise)
    while pos < n:
        if prev >= 0 and pos + 11 <= n:
            magic = data[pos + 8]
            if magic == 0xFD:
                flen = 12 + data[pos + 9] + (13 if data[pos + 10] & 1 else 0)
            elif magic == 0xFE:
                flen = 8 + data[pos + 9]
            else:
                flen = 0
            end = pos + 8 + flen
            if flen and end <= n:
                ts = from_bytes(data[pos : pos + 8], "big")
                if prev - back <= ts <= prev + gap:
                    append(pos)
                    prev = ts
                    pos = end
                    continue
            elif flen:  # frames, but the file ends inside it: a truncated last record
                ts = from_bytes(data[pos : pos + 8], "big")
                if prev - back <= ts <= prev + gap:
                    skipped += 1
                    skipped_bytes += n - pos
                    break
        found = _resync(data, pos, prev)
        if found < 0:
            skipped += 1
            skipped_bytes += n - pos
            break
        if found > pos:
            skipped += 1
            skipped_bytes += found - pos
        pos = found
        prev = from_bytes(data[pos : pos + 8], "big")
        append(pos)
        pos += 8 + _frame_len(data, pos + 8)
    return starts, skipped, skipped_bytes


def _plausible(ts: int, prev: int) -> bool:
    if prev < 0:
        return ts < _MAX_USEC
    return prev - int(MAX_BACKSTEP_S * 1e6) <= ts <= prev + int(MAX_GAP_S * 1e6)


def _strong(data: bytes, pos: int, prev: int) -> bool:
    """A record at ``pos`` that frames, has a plausible time and CRC, and is followed by a
    record that frames (or by the end of the file)."""
    n = len(data)
    if pos < 0 or pos + 11 > n:
        return False
    flen = _frame_len(data, pos + 8)
    end = pos + 8 + flen
    if not flen or end > n:
        return False
    ts = int.from_bytes(data[pos : pos + 8], "big")
    if not _plausible(ts, prev):
        return False
    crc = _crc_ok(data, pos + 8)
    if crc is False:
        return False
    if end == n:  # the last record: alone, it must be the whole file
        return crc is True and (prev >= 0 or pos == 0)
    if end + 11 > n:
        return False
    nlen = _frame_len(data, end + 8)
    if not nlen or end + 8 + nlen > n:
        return False
    return _plausible(int.from_bytes(data[end : end + 8], "big"), ts)


def _resync(data: bytes, pos: int, prev: int) -> int:
    """The first position >= ``pos`` where a record strongly starts, or -1.

    Timestamps are first judged against ``prev``; if nothing after ``pos`` fits, the clock
    jumped (a companion computer setting its clock from GPS mid-flight): look again with
    absolute plausibility only.
    """
    found = _scan(data, pos, prev)
    if found < 0 and prev >= 0:
        found = _scan(data, pos, -1)
    return found


def _scan(data: bytes, pos: int, prev: int) -> int:
    n = len(data)
    look = pos + 8
    while look < n:
        a = data.find(b"\xfd", look)
        b = data.find(b"\xfe", look)
        hits = [h for h in (a, b) if h >= 0]
        if not hits:
            return -1
        hit = min(hits)
        if _strong(data, hit - 8, prev):
            return hit - 8
        look = hit + 1
    return -1


# --- .tlog: vectorised decoding ------------------------------------------------------------
_STRUCT_TO_NUMPY = {
    "b": "i1",
    "B": "u1",
    "h": "<i2",
    "H": "<u2",
    "i": "<i4",
    "I": "<u4",
    "q": "<i8",
    "Q": "<u8",
    "f": "<f4",
    "d": "<f8",
    "c": "S1",
}


def _dtype(msgid: int) -> np.dtype[Any]:
    """The packed numpy dtype of a message's full (untruncated) payload."""
    cls = _dialect.mavlink_map[msgid]
    fmt = cls.unpacker.format
    fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
    tokens = re.findall(r"(\d*)([a-zA-Z?])", fmt.lstrip("<"))
    names = list(cls.ordered_fieldnames)
    if len(tokens) != len(names):
        raise AssertionError(f"{cls.msgname}: {fmt} vs {names}")
    fields: list[tuple[str, Any] | tuple[str, Any, tuple[int, ...]]] = []
    for name, (count, code) in zip(names, tokens, strict=True):
        if code == "s":
            fields.append((name, f"S{count or 1}"))
        elif count and int(count) > 1:
            fields.append((name, _STRUCT_TO_NUMPY[code], (int(count),)))
        else:
            fields.append((name, _STRUCT_TO_NUMPY[code]))
    dt = np.dtype(fields)
    if dt.itemsize != cls.unpacker.size:
        raise AssertionError(f"{cls.msgname}: dtype {dt.itemsize} vs {cls.unpacker.size}")
    return dt


_DTYPES = {msgid: _dtype(msgid) for msgid in _DECODED}


def _crc_vector(rows: NDArray[np.uint8], extra: int) -> IntArray:
    """X.25 CRC (MAVLink's CRC-16/MCRF4XX) of many equal-length byte rows at once."""
    crc: IntArray = np.full(len(rows), 0xFFFF, dtype=np.int64)
    for j in range(rows.shape[1] + 1):
        b = rows[:, j].astype(np.int64) if j < rows.shape[1] else np.int64(extra)
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@dataclass
class _Table:
    """The decoded records of one message type: fields plus who sent them and when."""

    usec: IntArray
    sysid: IntArray
    compid: IntArray
    rec: NDArray[Any]

    def __len__(self) -> int:
        return len(self.usec)

    def take(self, mask: BoolArray | IntArray) -> _Table:
        return _Table(self.usec[mask], self.sysid[mask], self.compid[mask], self.rec[mask])


#: Rows decoded at once (bounds the index matrices' memory to a few MB).
_CHUNK = 1 << 16


def _gather(u8: NDArray[np.uint8], start: IntArray, width: int) -> NDArray[np.uint8]:
    idx = start[:, None] + np.arange(width, dtype=np.int64)[None, :]
    out: NDArray[np.uint8] = u8[np.minimum(idx, len(u8) - 1)]
    return out


def read_tlog(
    path: str | Path, *, origin: tuple[float, float, float] | None = None
) -> TelemetryLog:
    """Read a MAVLink .tlog; see the module docs. Raises :class:`TelemetryError` for an
    empty or unreadable file and for one without a single valid record."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise TelemetryError(f"cannot read: {e.strerror or e}", file=p) from None
    if not data:
        raise TelemetryError("empty file", file=p)
    starts_list, skipped, skipped_bytes = _walk(data)
    u8 = np.frombuffer(data, dtype=np.uint8)
    starts = np.asarray(starts_list, dtype=np.int64)
    if len(starts) == 0:
        raise TelemetryError(f"not a MAVLink .tlog: no valid record in {len(data)} bytes", file=p)
    f = starts + 8
    last = len(u8) - 1

    def col(k: int) -> IntArray:
        out: IntArray = u8[np.minimum(f + k, last)].astype(np.int64)
        return out

    v2 = col(0) == 0xFD
    plen = col(1)
    hdr = np.where(v2, 10, 6)
    sysid = np.where(v2, col(5), col(3))
    compid = np.where(v2, col(6), col(4))
    msgid = np.where(v2, col(7) | col(8) << 8 | col(9) << 16, col(5))
    usec = np.zeros(len(starts), dtype=np.int64)
    for k in range(8):  # big-endian µs; < 2**53, so int64 holds it
        usec = usec << 8 | u8[starts + k].astype(np.int64)
    flen = hdr + plen + 2 + np.where(v2 & (col(2) & 1 == 1), 13, 0)

    # CRC, one (msgid, version, length) group at a time.
    valid = np.ones(len(starts), dtype=bool)
    key = msgid * 1024 + v2 * 512 + plen
    order = np.argsort(key, kind="stable")
    skey = key[order]
    bounds = np.flatnonzero(np.diff(skey)) + 1
    for idx in np.split(order, bounds):
        mid = int(msgid[idx[0]])
        extra = _CRC_EXTRA.get(mid)
        if extra is None:
            continue  # a message of another dialect: kept, never decoded
        width = int(hdr[idx[0]] - 1 + plen[idx[0]])
        for chunk in np.array_split(idx, max(1, len(idx) // _CHUNK)):
            rows = _gather(u8, f[chunk] + 1, width)
            want = _crc_vector(rows, extra)
            tail = _gather(u8, f[chunk] + 1 + width, 2).astype(np.int64)
            valid[chunk] = want == (tail[:, 0] | tail[:, 1] << 8)
    bad = int((~valid).sum())
    skipped += bad
    skipped_bytes += int((flen[~valid] + 8).sum())
    if not valid.any():
        raise TelemetryError(f"not a MAVLink .tlog: no valid record in {len(data)} bytes", file=p)

    tables: dict[int, _Table] = {}
    for mid in _DECODED:
        sel = np.flatnonzero(valid & (msgid == mid))
        if len(sel) == 0:
            continue
        dt = _DTYPES[mid]
        size = dt.itemsize
        rec = np.empty(len(sel), dtype=dt)
        for lo in range(0, len(sel), _CHUNK):
            part = sel[lo : lo + _CHUNK]
            raw = _gather(u8, f[part] + hdr[part], size)
            raw[np.arange(size)[None, :] >= plen[part][:, None]] = 0  # MAVLink 2 truncation
            rec[lo : lo + len(part)] = raw.reshape(-1).view(dt)
        tables[mid] = _Table(usec[sel], sysid[sel], compid[sel], rec)

    ok = np.flatnonzero(valid)
    start_usec = int(usec[ok[0]])
    log = _assemble(p, "tlog", tables, origin, start_usec)
    log.records = len(ok)
    log.skipped = skipped
    log.skipped_bytes = skipped_bytes
    log.duration = float(usec[ok].max() - start_usec) / 1e6
    log.record_offsets = f[ok]
    log.record_lengths = flen[ok]
    log.record_usec = usec[ok]
    return log


def _text(a: NDArray[Any]) -> list[str]:
    return [bytes(x).split(b"\0", 1)[0].decode("ascii", "replace") for x in a]


def _hold(t_src: FloatArray, values: NDArray[Any], t: FloatArray, before: Any) -> NDArray[Any]:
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


_SUFFIX = re.compile(r"^(.*?[^\d._:#@-])[._:#@-]?(\d+)$")


def _assemble(
    path: Path,
    fmt: str,
    tables: dict[int, _Table],
    origin: tuple[float, float, float] | None,
    start_usec: int,
) -> TelemetryLog:
    def sec(usec: IntArray) -> FloatArray:
        return (usec - start_usec) / 1e6

    gpi = tables.get(GLOBAL_POSITION_INT)
    lpn = tables.get(LOCAL_POSITION_NED)
    vehicle_ids = sorted(
        {int(s) for tb in (gpi, lpn) if tb is not None for s in np.unique(tb.sysid)}
    )
    if not vehicle_ids:
        raise TelemetryError(
            "no vehicle positions in the log (no GLOBAL_POSITION_INT or LOCAL_POSITION_NED)",
            file=path,
        )

    def first_geo(mid: int, sid: int) -> tuple[float, float, float] | None:
        tb = tables.get(mid)
        if tb is None:
            return None
        sel = np.flatnonzero(tb.sysid == sid)
        if len(sel) == 0:
            return None
        lat_key, lon_key, alt_key = (
            ("lat", "lon", "alt")
            if mid == GLOBAL_POSITION_INT
            else ("latitude", "longitude", "altitude")
        )
        rec = tb.rec[sel]
        # Autopilots without a fix send lat = lon = 0 (ArduPilot before GPS lock): not a place.
        fixed = np.flatnonzero((rec[lat_key] != 0) | (rec[lon_key] != 0))
        if len(fixed) == 0:
            return None
        r = rec[fixed[0]]
        return (float(r[lat_key]) / 1e7, float(r[lon_key]) / 1e7, float(r[alt_key]) / 1e3)

    if origin is not None:
        source = "mission"
    else:
        # The lowest system id that gives one (DESIGN §6); a vehicle with local positions
        # only cannot anchor the frame, so the next one is asked.
        kinds = (
            (HOME_POSITION, "HOME_POSITION"),
            (GPS_GLOBAL_ORIGIN, "GPS_GLOBAL_ORIGIN"),
            (GLOBAL_POSITION_INT, "GLOBAL_POSITION_INT"),
        )
        first_fix = next(
            (
                (geo, f"first {name} of system {candidate}")
                for candidate in vehicle_ids
                for mid, name in kinds
                if (geo := first_geo(mid, candidate)) is not None
            ),
            None,
        )
        origin, source = first_fix if first_fix is not None else (None, "none: local frames")
    vehicles: dict[int, VehicleLog] = {}
    for sid in vehicle_ids:
        home = first_geo(HOME_POSITION, sid)
        if gpi is not None and (gpi.sysid == sid).any():
            tb = _main_component(gpi.take(gpi.sysid == sid))
            r = tb.rec
            lat, lon, alt = r["lat"] / 1e7, r["lon"] / 1e7, r["alt"] / 1e3
            assert origin is not None  # a GLOBAL_POSITION_INT gives one
            e, n_, u = pymap3d.geodetic2enu(lat, lon, alt, *origin)
            pos = np.column_stack([e, n_, u]).astype(float)
            vel = np.column_stack([r["vy"], r["vx"], -r["vz"].astype(float)]) / 100.0
            t, frame = sec(tb.usec), "enu"
        else:
            assert lpn is not None
            tb = _main_component(lpn.take(lpn.sysid == sid))
            r = tb.rec
            local = np.column_stack([r["y"], r["x"], -r["z"]]).astype(float)
            vel = np.column_stack([r["vy"], r["vx"], -r["vz"]]).astype(float)
            anchor = first_geo(GPS_GLOBAL_ORIGIN, sid) or home
            frame = "local"
            if anchor is not None and origin is not None:
                shift = np.array(pymap3d.geodetic2enu(*anchor, *origin), dtype=float)
                if anchor is home and home is not None:
                    hp = tables[HOME_POSITION].take(tables[HOME_POSITION].sysid == sid).rec[0]
                    shift -= np.array([hp["y"], hp["x"], -hp["z"]], dtype=float)
                local = local + shift
                frame = "enu"
            pos, t = local, sec(tb.usec)
        o = np.argsort(t, kind="stable")
        v = VehicleLog(sid, t[o], pos[o], vel[o], frame=frame, home=home)
        hb = tables.get(HEARTBEAT)
        if hb is not None:
            m = hb.rec
            own = (
                (hb.sysid == sid)
                & (m["autopilot"] != _MAV_AUTOPILOT_INVALID)
                & ~np.isin(m["type"], list(_NOT_VEHICLE_TYPES))
            )
            if own.any():
                h = _main_component(hb.take(own))
                v.mode_t = sec(h.usec)
                v.mode = np.array(
                    [
                        decode_mode(int(a), int(b), int(c))
                        for a, b, c in zip(
                            h.rec["autopilot"],
                            h.rec["base_mode"],
                            h.rec["custom_mode"],
                            strict=True,
                        )
                    ],
                    dtype=object,
                )
                v.armed = (h.rec["base_mode"] & _MAV_MODE_FLAG_SAFETY_ARMED) != 0
        es = tables.get(EXTENDED_SYS_STATE)
        if es is not None and (es.sysid == sid).any():
            e_ = es.take(es.sysid == sid)
            v.landed_t = sec(e_.usec)
            v.landed_state = e_.rec["landed_state"].astype(np.int64)
        sp = tables.get(SET_POSITION_TARGET_LOCAL_NED)
        sel = None
        if sp is not None:
            sel = (sp.rec["target_system"] == sid) & (sp.sysid != sid)
        if sp is None or sel is None or not sel.any():
            sp = tables.get(POSITION_TARGET_LOCAL_NED)  # the autopilot's echo of its target
            sel = None if sp is None else sp.sysid == sid
        if sp is not None and sel is not None and sel.any():
            s = sp.take(sel)
            r = s.rec
            vel_sp = np.column_stack([r["vy"], r["vx"], -r["vz"]]).astype(float)
            ignored = (r["type_mask"] & _IGNORE_VELOCITY) != 0
            vel_sp[ignored] = np.nan
            v.setpoint_t = sec(s.usec)
            v.setpoint_velocity = vel_sp
            v.setpoint_type_mask = r["type_mask"].astype(np.int64)
        vehicles[sid] = v

    # Diagnostics: a vehicle's own, or the controller's with the vehicle's system id as a
    # name suffix ("rho_g1", "U.3", "esc_2").
    shared: dict[str, Diagnostic] = {}
    for mid in (NAMED_VALUE_FLOAT, DEBUG_VECT):
        found = tables.get(mid)
        if found is None:
            continue
        raw_names, name_of = np.unique(found.rec["name"], return_inverse=True)
        names = _text(raw_names)
        if mid == NAMED_VALUE_FLOAT:
            values = found.rec["value"].astype(float)
        else:
            rec = found.rec
            values = np.column_stack([rec["x"], rec["y"], rec["z"]]).astype(float)
        pair = found.sysid * len(raw_names) + name_of.ravel()
        for key in np.unique(pair):
            sid, name = int(key) // len(raw_names), names[int(key) % len(raw_names)]
            sel_ = pair == key
            series = Diagnostic(sec(found.usec[sel_]), values[sel_])
            if sid in vehicles:
                vehicles[sid].diagnostics[name] = series
                continue
            m_ = _SUFFIX.match(name)
            if m_ and int(m_.group(2)) in vehicles:
                vehicles[int(m_.group(2))].diagnostics[m_.group(1)] = series
            else:
                shared[name if name not in shared else f"{name}@{sid}"] = series
    texts: list[StatusText] = []
    st = tables.get(STATUSTEXT)
    if st is not None:
        # A long text comes in chunks sharing a non-zero id: join them into one.
        open_chunk: dict[tuple[int, int], int] = {}  # (system, id) -> index in texts
        for ti, sid, sev, text, ident, seq in zip(
            sec(st.usec),
            st.sysid,
            st.rec["severity"],
            _text(st.rec["text"]),
            st.rec["id"],
            st.rec["chunk_seq"],
            strict=True,
        ):
            key = (int(sid), int(ident))
            if ident and seq and key in open_chunk:
                k = open_chunk[key]
                first = texts[k]
                texts[k] = StatusText(first.t, first.system_id, first.severity, first.text + text)
                continue
            if ident:
                open_chunk[key] = len(texts)
            texts.append(StatusText(float(ti), int(sid), int(sev), text))
    return TelemetryLog(
        path=path,
        format=fmt,
        origin=origin,
        origin_source=source,
        vehicles=vehicles,
        statustexts=texts,
        diagnostics=shared,
        records=0,
        skipped=0,
        skipped_bytes=0,
        duration=0.0,
        start_usec=start_usec,
    )


def _main_component(tb: _Table) -> _Table:
    """Only the records of the component that sent most of them (the autopilot, normally)."""
    comps, counts = np.unique(tb.compid, return_counts=True)
    if len(comps) <= 1:
        return tb
    return tb.take(tb.compid == comps[np.argmax(counts)])


# --- ULog ---------------------------------------------------------------------------------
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
    chatter = io.StringIO()  # pyulog prints its warnings about damage to stdout
    try:
        with contextlib.redirect_stdout(chatter):
            ulog = ULog(str(p), _ULOG_TOPICS)
    except Exception as e:  # pyulog raises bare Exceptions on damage
        raise TelemetryError(f"not a readable ULog: {_first_line(e)}", file=p) from None
    damaged = bool(getattr(ulog, "file_corruption", False)) or "corrupt" in chatter.getvalue()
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
        raise TelemetryError(
            "no vehicle positions in the ULog (no vehicle_global_position or "
            "vehicle_local_position)",
            file=p,
        )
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
    v = VehicleLog(sid, t, pos, vel, frame=frame, home=home)
    vs = topics.get("vehicle_status")
    if vs is not None and len(vs["timestamp"]):
        v.mode_t = sec(vs["timestamp"])
        v.mode = np.array(
            [_PX4_NAV_STATE.get(int(s), f"NAV({int(s)})") for s in vs["nav_state"]], dtype=object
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
        skipped=int(damaged),  # pyulog does not say how much it skipped
        skipped_bytes=0,
        duration=(end - t0) / 1e6,
        start_usec=t0,
    )


def _level(raw: Any) -> int:
    """ULog log levels are ASCII digits '0'..'7' (pyulog gives the byte value)."""
    level = int(raw)
    return level - ord("0") if level >= ord("0") else level


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else type(e).__name__
