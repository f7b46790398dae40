"""MAVLink .tlog files of any origin, read as time series (:func:`read_tlog`).

*Format.* A .tlog is a run of records, each an 8-byte big-endian µs timestamp followed by
one raw MAVLink 1 or 2 packet, as MAVProxy, QGroundControl, ``sitl_mock`` and ``apf-mav fly``
write it.

*Frames.* Positions are ENU metres at ``origin`` (the mission's); without one, at the lowest
vehicle system id's take-off home (its first HOME_POSITION once armed, else its last), else its
first GPS_GLOBAL_ORIGIN, else its first
GLOBAL_POSITION_INT. They come from GLOBAL_POSITION_INT converted with pymap3d, so vehicles'
own local NED frames are never mixed; a vehicle that only sends LOCAL_POSITION_NED is placed
through its own GPS_GLOBAL_ORIGIN (or HOME_POSITION, where it says where home is in the
local frame: not nan), else left in its local frame
(:attr:`VehicleLog.frame` says which). Velocities are ENU m/s. Times are seconds since the
log's first record.

*Damage.* The parser walks the records once in Python (only the framing: timestamp,
start byte, length) and does everything else — CRC checks, field decoding, per-system
grouping — vectorised with numpy, one message type at a time. A record whose start byte,
timestamp (more than :data:`MAX_BACKSTEP_S` before the previous one, or
:data:`MAX_GAP_S` after it, unless the records after it agree with it: the clock was set)
or CRC is wrong is skipped and counted; the parser then resynchronises on the next record
that frames, checks and is followed by another one. A truncated last record is counted too.
So is a record whose timestamp stands out from both of its neighbours', which agree (a
flipped bit: further than :data:`MAX_DISORDER_S` from each, and further from them than
they are from each other), or a run of up to :data:`MAX_STRAY_RUN` records that stand out
together, the same way, from the records on either side of the run, which agree (flipped
bits in neighbouring records), and a LOCAL_POSITION_NED or GLOBAL_POSITION_INT that is no
position (a NaN or infinite field; a latitude beyond ±90° or a longitude beyond ±180°).
Nothing short of an empty file, a file without a single valid record or one without a
single position is fatal; those raise :class:`~apf_mav.errors.TelemetryError`.

*Clock steps.* Where the timestamps step back more than :data:`MAX_BACKSTEP_S`, or forward
more than :data:`MAX_GAP_S`, and stay there (a companion computer setting its clock from
GPS mid-flight), the records from the step on are retimed to follow the ones before it
after the log's usual interval between records, so durations and rates span the step as
one flight; :attr:`TelemetryLog.clock_steps` counts them. They are not damage. A step
back of less than MAX_BACKSTEP_S cannot be told from records written out of order: its
records are sorted in by their times, among the ones before the step.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as _dialect

from apf_mav.errors import TelemetryError
from apf_mav.files import regular_file
from apf_mav.logs.series import (
    BoolArray,
    Diagnostic,
    FloatArray,
    IntArray,
    StatusText,
    TelemetryLog,
    VehicleLog,
)
from apf_mav.mavlink.autopilots import decode_mode
from apf_mav.mavlink.protocol import (
    HOME_POSITION,
    MAV_AUTOPILOT_INVALID,
    MAV_MODE_FLAG_SAFETY_ARMED,
    NOT_VEHICLE_TYPES,
)

__all__ = [
    "MAX_BACKSTEP_S",
    "MAX_DISORDER_S",
    "MAX_GAP_S",
    "MAX_STRAY_RUN",
    "read_tlog",
    "read_tlogs",
]

#: A record more than this many seconds older than the one before it is taken as damage.
MAX_BACKSTEP_S = 60.0
#: A record more than this many seconds after the one before it is taken as damage (or,
#: when the records after it agree with it, as the clock set forward).
MAX_GAP_S = 86_400.0
#: Records are written up to this many seconds out of time order (telemetry received during
#: a tick after the tick's own records): a timestamp further than this from both of its
#: neighbours', which agree, is damage, and a step back further than this, which the
#: records after it keep, is the clock set back.
MAX_DISORDER_S = 1.0
#: Up to this many neighbouring records whose timestamps stand out together from the
#: records either side, which agree, are damage; a longer run is the clock set.
MAX_STRAY_RUN = 8
#: Timestamps at or above this (µs, the year 2255) are not timestamps.
_MAX_USEC = 1 << 53

# MAVLink ids this reader decodes.
HEARTBEAT = 0
LOCAL_POSITION_NED = 32
GLOBAL_POSITION_INT = 33
GPS_GLOBAL_ORIGIN = 49
SET_POSITION_TARGET_LOCAL_NED = 84
POSITION_TARGET_LOCAL_NED = 85
EXTENDED_SYS_STATE = 245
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

#: SET_POSITION_TARGET type_mask bits that ignore vx, vy, vz.
_IGNORE_VELOCITY = 0b111000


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
    vectorised. A record that frames with a timestamp out of range of the previous one's is
    taken if it strongly starts a record (:func:`_strong`, judged on its own): the clock
    was set, and the records that follow it keep the new time. After damage, a position is
    taken as the next record only if it frames, its timestamp is plausible, its CRC checks,
    and the record after it frames too (or it ends the file).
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
                # out of range but followed by records that agree with it: the clock was
                # set (a lone record out of range fails _strong: its successor disagrees)
                if prev - back <= ts <= prev + gap or _strong(data, pos, -1):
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
    return _read(_bytes(p), p, origin)


def read_tlogs(
    paths: Sequence[str | Path], *, origin: tuple[float, float, float] | None = None
) -> TelemetryLog:
    """Several .tlogs of one flight read as one: the logs of its companion computers, one
    per vehicle (``apf-mav fly --vehicle``). Their records are merged by time (a stable
    sort: records of one file keep their order; each file's clock steps taken out first);
    vehicles are told apart by system id as in one log, and the controllers' records (one
    system id, 245) tell vehicles apart by their targets and names. Damage is skipped and
    counted per file, as for one; a file without a single valid record is an error, as
    alone."""
    if len(paths) == 1:
        return read_tlog(paths[0], origin=origin)
    records: list[tuple[int, int, int, bytes]] = []
    skipped = skipped_bytes = clock_steps = 0
    for k, path in enumerate(paths):
        data = _bytes(Path(path))
        found = _records(data, Path(path))
        skipped += found.skipped
        skipped_bytes += found.skipped_bytes
        clock_steps += found.clock_steps
        for i, (st, ln, us) in enumerate(
            zip(
                found.starts.tolist(),
                found.frames.flen.tolist(),
                found.usec.tolist(),
                strict=True,
            )
        ):
            records.append((us, k, i, us.to_bytes(8, "big") + data[st + 8 : st + 8 + ln]))
    records.sort(key=lambda r: r[:3])
    log = _read(b"".join(r[3] for r in records), Path(paths[0]), origin)
    log.skipped += skipped
    log.skipped_bytes += skipped_bytes
    log.clock_steps += clock_steps
    # offsets into the merged records, not into any one file: nothing to re-stream
    log.record_offsets = log.record_lengths = log.record_usec = np.zeros(0, dtype=np.int64)
    return log


def _bytes(p: Path) -> bytes:
    regular_file(p, "a telemetry log", lambda problem: TelemetryError(problem, file=p))
    try:
        data = p.read_bytes()
    except OSError as e:
        raise TelemetryError(f"cannot read: {e.strerror or e}", file=p) from None
    if not data:
        raise TelemetryError("empty file", file=p)
    return data


@dataclass
class _Frames:
    """The MAVLink frames of records (the header fields, vectorised): the packet at
    ``f``, ``flen`` bytes long."""

    f: IntArray
    v2: BoolArray
    plen: IntArray
    hdr: IntArray
    sysid: IntArray
    compid: IntArray
    msgid: IntArray
    flen: IntArray

    @classmethod
    def of(cls, u8: NDArray[np.uint8], starts: IntArray) -> _Frames:
        f = starts + 8
        last = len(u8) - 1

        def col(k: int) -> IntArray:
            out: IntArray = u8[np.minimum(f + k, last)].astype(np.int64)
            return out

        v2 = col(0) == 0xFD
        plen = col(1)
        hdr = np.where(v2, 10, 6)
        flen = hdr + plen + 2 + np.where(v2 & (col(2) & 1 == 1), 13, 0)
        return cls(
            f=f,
            v2=v2,
            plen=plen,
            hdr=hdr,
            sysid=np.where(v2, col(5), col(3)),
            compid=np.where(v2, col(6), col(4)),
            msgid=np.where(v2, col(7) | col(8) << 8 | col(9) << 16, col(5)),
            flen=flen,
        )

    def take(self, mask: BoolArray) -> _Frames:
        return _Frames(*(getattr(self, k)[mask] for k in self.__dataclass_fields__))


@dataclass
class _Records:
    """The valid records of one .tlog's bytes, in file order: where each starts, its
    frame, and its timestamp (µs, the clock's steps taken out); and the damage skipped."""

    starts: IntArray
    frames: _Frames
    usec: IntArray
    skipped: int
    skipped_bytes: int
    clock_steps: int


def _records(data: bytes, p: Path) -> _Records:
    """Walk, check the CRCs of, and retime the records of ``data`` (read from ``p``); a
    :class:`TelemetryError` without a single valid record."""
    starts_list, skipped, skipped_bytes = _walk(data)
    u8 = np.frombuffer(data, dtype=np.uint8)
    starts = np.asarray(starts_list, dtype=np.int64)
    if len(starts) == 0:
        raise TelemetryError(f"not a MAVLink .tlog: no valid record in {len(data)} bytes", file=p)
    fr = _Frames.of(u8, starts)
    usec = np.zeros(len(starts), dtype=np.int64)
    for k in range(8):  # big-endian µs; < 2**53, so int64 holds it
        usec = usec << 8 | u8[starts + k].astype(np.int64)

    # CRC, one (msgid, version, length) group at a time.
    valid = np.ones(len(starts), dtype=bool)
    key = fr.msgid * 1024 + fr.v2 * 512 + fr.plen
    order = np.argsort(key, kind="stable")
    skey = key[order]
    bounds = np.flatnonzero(np.diff(skey)) + 1
    for idx in np.split(order, bounds):
        mid = int(fr.msgid[idx[0]])
        extra = _CRC_EXTRA.get(mid)
        if extra is None:
            continue  # a message of another dialect: kept, never decoded
        width = int(fr.hdr[idx[0]] - 1 + fr.plen[idx[0]])
        for chunk in np.array_split(idx, max(1, len(idx) // _CHUNK)):
            rows = _gather(u8, fr.f[chunk] + 1, width)
            want = _crc_vector(rows, extra)
            tail = _gather(u8, fr.f[chunk] + 1 + width, 2).astype(np.int64)
            valid[chunk] = want == (tail[:, 0] | tail[:, 1] << 8)
    if not valid.any():
        raise TelemetryError(f"not a MAVLink .tlog: no valid record in {len(data)} bytes", file=p)
    # A timestamp that stands out from its neighbours' is damage too (a flipped bit).
    ok = np.flatnonzero(valid)
    valid[ok[_stray(usec[ok])]] = False
    bad = ~valid
    skipped += int(bad.sum())
    skipped_bytes += int((fr.flen[bad] + 8).sum())
    retimed, steps = _unstep(usec[valid])
    return _Records(starts[valid], fr.take(valid), retimed, skipped, skipped_bytes, steps)


def _stray(usec: IntArray) -> BoolArray:
    """Records (in file order) whose timestamp stands out from both neighbours' on one
    side, further than the neighbours are from each other: a flipped bit, not the clock
    (the records after a clock step agree with it). Later than both by more than
    :data:`MAX_DISORDER_S`, or earlier by more than :data:`MAX_BACKSTEP_S` (records are
    written late, never early; a record less early is taken as written out of order); the
    first and the last record, judged against the two after or before them only, either
    way by more than :data:`MAX_BACKSTEP_S`. Then, alike, the runs of 2 …
    :data:`MAX_STRAY_RUN` records that stand out together, all later or all earlier, from
    the records either side of the run, which agree within MAX_DISORDER_S (flipped bits in
    neighbouring records)."""
    n = len(usec)
    out = np.zeros(n, dtype=bool)
    if n < 3:
        return out
    late, back = int(MAX_DISORDER_S * 1e6), int(MAX_BACKSTEP_S * 1e6)
    mid = usec[1:-1]
    after_prev, after_next = mid - usec[:-2], mid - usec[2:]
    limit = np.maximum(late, np.abs(usec[2:] - usec[:-2]))
    lo = np.minimum(after_prev, after_next)  # > 0: later than both
    hi = np.maximum(after_prev, after_next)  # < 0: earlier than both
    out[1:-1] = (lo > limit) | (-hi > np.maximum(back, limit))
    for end, a, b in ((0, 1, 2), (n - 1, n - 2, n - 3)):
        one, two = int(usec[end] - usec[a]), int(usec[end] - usec[b])
        edge = max(back, abs(int(usec[a] - usec[b])))
        out[end] = (one > 0) == (two > 0) and min(abs(one), abs(two)) > edge
    # Runs: from a jump (more than MAX_DISORDER_S either way) to the first record after it
    # that is back within MAX_DISORDER_S of the record before the jump.
    for a in (np.flatnonzero(np.abs(np.diff(usec)) > late) + 1).tolist():
        before = int(usec[a - 1])
        for e in range(a + 2, min(a + MAX_STRAY_RUN, n - 1) + 1):
            if abs(int(usec[e]) - before) <= late:
                off = usec[a:e] - before
                if (off > late).all() or (off < -back).all():
                    out[a:e] = True
                break
    return out


def _unstep(usec: IntArray) -> tuple[IntArray, int]:
    """The timestamps (in file order) with the clock's steps taken out, and how many there
    were: from each step (back more than :data:`MAX_BACKSTEP_S`, or forward more than
    :data:`MAX_GAP_S`) on, the records follow the latest one before it after the log's
    median interval between records."""
    tol, gap = int(MAX_DISORDER_S * 1e6), int(MAX_GAP_S * 1e6)
    d = np.diff(usec)
    steps = np.flatnonzero((d < -int(MAX_BACKSTEP_S * 1e6)) | (d > gap)) + 1
    if len(steps) == 0:
        return usec, 0
    ordinary = d[(d > 0) & (d <= tol)]
    interval = int(np.median(ordinary)) if len(ordinary) else 0
    bounds = np.concatenate([[0], steps])
    latest = np.maximum.reduceat(usec, bounds)  # each stretch's latest, before its shift
    shift = np.zeros(len(bounds), dtype=np.int64)
    top = int(latest[0])
    for k in range(1, len(bounds)):
        shift[k] = top + interval - int(usec[bounds[k]])
        top = max(top, int(latest[k]) + int(shift[k]))
    out: IntArray = usec + np.repeat(shift, np.diff(np.append(bounds, len(usec))))
    return out, len(steps)


def _read(data: bytes, p: Path, origin: tuple[float, float, float] | None) -> TelemetryLog:
    found = _records(data, p)
    skipped, skipped_bytes = found.skipped, found.skipped_bytes
    u8 = np.frombuffer(data, dtype=np.uint8)
    fr = found.frames
    f, hdr, plen, usec = fr.f, fr.hdr, fr.plen, found.usec
    valid = np.ones(len(f), dtype=bool)

    tables: dict[int, _Table] = {}
    unplaced: dict[int, int] = {}  # system id -> position records that are no position
    for mid in _DECODED:
        sel = np.flatnonzero(fr.msgid == mid)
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
        if mid in (LOCAL_POSITION_NED, GLOBAL_POSITION_INT):
            place = _is_position(mid, rec)
            for sid in fr.sysid[sel[~place]].tolist():
                unplaced[sid] = unplaced.get(sid, 0) + 1
            valid[sel[~place]] = False
            sel, rec = sel[place], rec[place]
            if len(sel) == 0:
                continue
        tables[mid] = _Table(usec[sel], fr.sysid[sel], fr.compid[sel], rec)
    bad = ~valid
    skipped += int(bad.sum())
    skipped_bytes += int((fr.flen[bad] + 8).sum())

    ok = np.flatnonzero(valid)
    if len(ok) == 0:  # every record a position that is none
        raise TelemetryError(_no_positions(unplaced), file=p)
    start_usec = int(usec[ok[0]])
    log = _assemble(p, "tlog", tables, origin, start_usec, unplaced)
    log.records = len(ok)
    log.skipped = skipped
    log.skipped_bytes = skipped_bytes
    log.clock_steps = found.clock_steps
    log.duration = float(usec[ok].max() - start_usec) / 1e6
    log.record_offsets = f[ok]
    log.record_lengths = fr.flen[ok]
    log.record_usec = usec[ok]
    return log


def _is_position(mid: int, rec: NDArray[Any]) -> BoolArray:
    """Which LOCAL_POSITION_NED or GLOBAL_POSITION_INT records hold a position: every
    field finite; a latitude within ±90° and a longitude within ±180°."""
    if mid == LOCAL_POSITION_NED:
        out: BoolArray = np.logical_and.reduce(
            [np.isfinite(rec[k]) for k in ("x", "y", "z", "vx", "vy", "vz")]
        )
        return out
    within: BoolArray = (np.abs(rec["lat"]) <= 900_000_000) & (np.abs(rec["lon"]) <= 1_800_000_000)
    return within


def _no_positions(unplaced: dict[int, int]) -> str:
    """Why a log has no vehicle positions when the only ones it had were no position."""
    systems = ", ".join(str(sid) for sid in sorted(unplaced))
    return (
        f"no vehicle positions in the log: the {sum(unplaced.values())} LOCAL_POSITION_NED or"
        f" GLOBAL_POSITION_INT record(s) of system(s) {systems} hold no position (NaN or"
        " infinite fields, or a latitude or longitude out of range)"
    )


def _text_bytes(a: NDArray[Any]) -> list[bytes]:
    """Each fixed-width text field's bytes up to its first NUL."""
    return [bytes(x).split(b"\0", 1)[0] for x in a]


_SUFFIX = re.compile(r"^(.*?[^\d._:#@-])[._:#@-]?(\d+)$")


def _assemble(
    path: Path,
    fmt: str,
    tables: dict[int, _Table],
    origin: tuple[float, float, float] | None,
    start_usec: int,
    unplaced: dict[int, int] | None = None,
) -> TelemetryLog:
    """The log's vehicles and records from its decoded tables; ``unplaced`` counts, per
    system, the position records dropped as no position (for the error without any)."""

    def sec(usec: IntArray) -> FloatArray:
        return (usec - start_usec) / 1e6

    gpi = tables.get(GLOBAL_POSITION_INT)
    lpn = tables.get(LOCAL_POSITION_NED)
    vehicle_ids = sorted(
        {int(s) for tb in (gpi, lpn) if tb is not None for s in np.unique(tb.sysid)}
    )
    if not vehicle_ids:
        raise TelemetryError(
            _no_positions(unplaced)
            if unplaced
            else "no vehicle positions in the log (no GLOBAL_POSITION_INT or LOCAL_POSITION_NED)",
            file=path,
        )

    def first_arming_usec(sid: int) -> int | None:
        hb = tables.get(HEARTBEAT)
        if hb is None:
            return None
        armed = np.flatnonzero(
            (hb.sysid == sid) & ((hb.rec["base_mode"] & MAV_MODE_FLAG_SAFETY_ARMED) != 0)
        )
        return int(hb.usec[armed[0]]) if len(armed) else None

    def take_off_home(sid: int) -> Any:
        """The HOME_POSITION record ``sid`` took off from: autopilots reset home where they
        arm (PX4's sits 0.45 m below the ground until then), so the first one sent once
        armed, else the last before; None without one."""
        tb = tables.get(HOME_POSITION)
        if tb is None:
            return None
        sel = np.flatnonzero(
            (tb.sysid == sid) & ((tb.rec["latitude"] != 0) | (tb.rec["longitude"] != 0))
        )
        if len(sel) == 0:
            return None
        armed_at = first_arming_usec(sid)
        after = sel[tb.usec[sel] >= armed_at] if armed_at is not None else sel[:0]
        return tb.rec[after[0] if len(after) else sel[-1]]

    def first_geo(mid: int, sid: int) -> tuple[float, float, float] | None:
        if mid == HOME_POSITION:
            r = take_off_home(sid)
            if r is None:
                return None
            return (
                float(r["latitude"]) / 1e7,
                float(r["longitude"]) / 1e7,
                float(r["altitude"]) / 1e3,
            )
        tb = tables.get(mid)
        if tb is None:
            return None
        sel = np.flatnonzero(tb.sysid == sid)
        if len(sel) == 0:
            return None
        lat_key, lon_key, alt_key = (
            ("lat", "lon", "alt")
            if mid == GLOBAL_POSITION_INT
            else (
                "latitude",
                "longitude",
                "altitude",
            )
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
        # The lowest system id that gives one (docs/design.md §6); a vehicle with local positions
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
    no_fix: list[int] = []
    for sid in vehicle_ids:
        home = first_geo(HOME_POSITION, sid)
        # Autopilots without a fix send lat = lon = 0 (ArduPilot before GPS lock): not a
        # place, so those records are no position; a vehicle with no other is left out.
        fixed = None
        if gpi is not None and origin is not None:
            with_fix = (gpi.sysid == sid) & ((gpi.rec["lat"] != 0) | (gpi.rec["lon"] != 0))
            fixed = gpi.take(with_fix) if with_fix.any() else None
        local_only = lpn is not None and bool((lpn.sysid == sid).any())
        if fixed is not None and origin is not None:  # (fixed is only taken with one)
            tb = _main_component(fixed)
            r = tb.rec
            lat, lon, alt = r["lat"] / 1e7, r["lon"] / 1e7, r["alt"] / 1e3
            e, n_, u = pymap3d.geodetic2enu(lat, lon, alt, *origin)
            pos = np.column_stack([e, n_, u]).astype(float)
            vel = np.column_stack([r["vy"], r["vx"], -r["vz"].astype(float)]) / 100.0
            t, frame = sec(tb.usec), "enu"
        elif local_only:
            assert lpn is not None
            tb = _main_component(lpn.take(lpn.sysid == sid))
            r = tb.rec
            local = np.column_stack([r["y"], r["x"], -r["z"]]).astype(float)
            vel = np.column_stack([r["vy"], r["vx"], -r["vz"]]).astype(float)
            # where the local frame's origin is: GPS_GLOBAL_ORIGIN, or the home less the
            # home's own place in the local frame (unknown, nan: it anchors nothing)
            anchor = first_geo(GPS_GLOBAL_ORIGIN, sid)
            anchor_local = np.zeros(3)
            if anchor is None and home is not None:
                hp = take_off_home(sid)
                where = np.array([hp["y"], hp["x"], -hp["z"]], dtype=float)
                if np.isfinite(where).all():
                    anchor, anchor_local = home, where
            frame = "local"
            if anchor is not None and origin is not None:
                shift = np.array(pymap3d.geodetic2enu(*anchor, *origin), dtype=float)
                local = local + (shift - anchor_local)
                frame = "enu"
            pos, t = local, sec(tb.usec)
        else:
            no_fix.append(sid)
            continue
        o = np.argsort(t, kind="stable")
        v = VehicleLog(sid, t[o], pos[o], vel[o], frame=frame, home=home)
        hb = tables.get(HEARTBEAT)
        if hb is not None:
            m = hb.rec
            own = (
                (hb.sysid == sid)
                & (m["autopilot"] != MAV_AUTOPILOT_INVALID)
                & ~np.isin(m["type"], list(NOT_VEHICLE_TYPES))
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
                v.armed = (h.rec["base_mode"] & MAV_MODE_FLAG_SAFETY_ARMED) != 0
                ids, counts = np.unique(h.rec["autopilot"], return_counts=True)
                v.autopilot = int(ids[np.argmax(counts)])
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
    if not vehicles:
        unfixed = ", ".join(str(sid) for sid in no_fix)
        raise TelemetryError(
            f"no vehicle positions in the log: the GLOBAL_POSITION_INT of system(s) {unfixed}"
            " never has a fix (lat = lon = 0) and there is no LOCAL_POSITION_NED"
            + (f"; {_no_positions(unplaced).split(': ', 1)[1]}" if unplaced else ""),
            file=path,
        )

    # Diagnostics: a vehicle's own, or the controller's with the vehicle's system id as a
    # name suffix ("rho_g1", "U.3", "esc_2").
    shared: dict[str, Diagnostic] = {}
    for mid in (NAMED_VALUE_FLOAT, DEBUG_VECT):
        found = tables.get(mid)
        if found is None:
            continue
        raw_names, name_of = np.unique(found.rec["name"], return_inverse=True)
        names = [b.decode("utf-8", "replace") for b in _text_bytes(raw_names)]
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
        # A long text comes in chunks sharing a non-zero id: join their bytes, then decode
        # (a chunk may end inside a UTF-8 character the next one completes).
        heads: list[tuple[float, int, int]] = []  # each text's time, system, severity
        raw: list[bytes] = []  # and its bytes
        open_chunk: dict[tuple[int, int], int] = {}  # (system, id) -> index in heads
        for ti, sid, sev, text, ident, seq in zip(
            sec(st.usec),
            st.sysid,
            st.rec["severity"],
            _text_bytes(st.rec["text"]),
            st.rec["id"],
            st.rec["chunk_seq"],
            strict=True,
        ):
            key = (int(sid), int(ident))
            if ident and seq and key in open_chunk:
                raw[open_chunk[key]] += text
                continue
            if ident:
                open_chunk[key] = len(heads)
            heads.append((float(ti), int(sid), int(sev)))
            raw.append(text)
        texts = [
            StatusText(*head, data.decode("utf-8", "replace"))
            for head, data in zip(heads, raw, strict=True)
        ]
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
