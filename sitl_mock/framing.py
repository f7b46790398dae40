"""MAVLink bytes: datagrams split into frames, frames decoded, messages packed, packets recorded.

Every datagram is split into frames by hand (:func:`split_frames`: v1 0xFE / v2 0xFD start
bytes, length, optional signature) and each frame is decoded with pymavlink inside ``try``
(:class:`Unpacker`): a bad CRC, a truncated frame, an unknown message id or plain garbage is
reported as a :class:`FrameError`, never raised. The parser holds no state across datagrams,
so a mutated datagram cannot corrupt the next one.
"""

from __future__ import annotations

import enum
import struct
from typing import Any, BinaryIO

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["FrameError", "Packer", "PacketRecorder", "Unpacker", "frame_msgid", "split_frames"]

#: A decoded pymavlink message (pymavlink has no type annotations).
Message = Any

V1_START = 0xFE
V2_START = 0xFD
_V1_HEADER = 6
_V2_HEADER = 10
_CRC_LEN = 2
_SIGNATURE_LEN = 13
#: The v2 incompat flag of a signed frame.
_SIGNED = 0x01


class FrameError(enum.Enum):
    """Why a frame was not decoded."""

    UNKNOWN_ID = "unknown message id"
    MALFORMED = "malformed"


def split_frames(data: bytes) -> tuple[list[bytes], int]:
    """Split a datagram into candidate MAVLink frames.

    Returns the frames and the number of junk runs (bytes before a start byte, or a frame cut
    short by the datagram's end). CRCs are checked later, by the decoder.
    """
    frames: list[bytes] = []
    junk = 0
    i, n = 0, len(data)
    while i < n:
        b = data[i]
        if b == V2_START:
            if i + 2 >= n:
                junk += 1
                break
            length = data[i + 1]
            sig = _SIGNATURE_LEN if data[i + 2] & _SIGNED else 0
            flen = _V2_HEADER + length + _CRC_LEN + sig
        elif b == V1_START:
            if i + 1 >= n:
                junk += 1
                break
            flen = _V1_HEADER + data[i + 1] + _CRC_LEN
        else:
            j = i + 1
            while j < n and data[j] not in (V2_START, V1_START):
                j += 1
            junk += 1
            i = j
            continue
        if i + flen > n:
            junk += 1
            break
        frames.append(data[i : i + flen])
        i += flen
    return frames, junk


def frame_msgid(frame: bytes) -> int:
    """The message id in a frame's header (v2: 24 bits at bytes 7-9; v1: byte 5)."""
    if frame[0] == V2_START:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5]


class Unpacker:
    """Decodes single frames; holds no state from one frame to the next that matters."""

    def __init__(self) -> None:
        self._rx = mavlink.MAVLink(None)
        self._rx.robust_parsing = True

    def decode(self, frame: bytes) -> Message | FrameError:
        """The frame's message, or why there is none."""
        if frame_msgid(frame) not in mavlink.mavlink_map:
            return FrameError.UNKNOWN_ID
        try:
            msg = self._rx.decode(bytearray(frame))
        except Exception:  # pymavlink raises a zoo of errors on bad input
            return FrameError.MALFORMED
        if msg is None or msg.get_type() == "BAD_DATA":
            return FrameError.MALFORMED
        return msg


class Packer:
    """Packs messages as one MAVLink 2 sender (system id, component 1), with its own sequence.

    :attr:`mav` is also the encoder: ``packer.mav.heartbeat_encode(...)`` builds a message.
    """

    def __init__(self, system_id: int, component_id: int = 1) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)

    def pack(self, msg: Message) -> bytes:
        """The packet of ``msg``, taking the next sequence number."""
        mav = self.mav
        buf: bytes = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        return buf


class PacketRecorder:
    """Raw packets, as sent or received, into a MAVProxy-format .tlog: per packet an 8-byte
    big-endian µs timestamp and the packet's bytes, untouched."""

    def __init__(self, path: str) -> None:
        self._f: BinaryIO | None = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._ts = struct.Struct(">Q")

    def write(self, usec: int, packet: bytes) -> None:
        if self._f is not None:
            self._f.write(self._ts.pack(usec) + packet)

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
