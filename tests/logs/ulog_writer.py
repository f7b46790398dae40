"""A minimal PX4 ULog writer (format version 1) for tests: pyulog only reads.

Follows the ULog spec (docs.px4.io, "ULog File Format"): a 16-byte header, a flag-bits
message, then format ('F'), parameter ('P'), subscription ('A'), data ('D') and logging
('L') messages, each with a (uint16 size, uint8 type) header.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path

MAGIC = b"ULog\x01\x12\x35"

_TYPES = {
    "uint64_t": "Q",
    "int32_t": "i",
    "uint8_t": "B",
    "bool": "?",
    "float": "f",
    "double": "d",
}


class ULogWriter:
    """Definitions (formats, parameters) go before the data section, which the first
    subscription starts; :meth:`save` puts them in that order."""

    def __init__(self, start_usec: int = 1_000_000) -> None:
        self.head = bytearray(MAGIC + b"\x01" + struct.pack("<Q", start_usec))
        self.defs = bytearray()
        self.body = bytearray()
        self._msg(self.defs, b"B", bytes(16) + struct.pack("<QQQ", 0, 0, 0))
        self._formats: dict[str, list[tuple[str, str, int]]] = {}
        self._ids: dict[str, int] = {}

    @staticmethod
    def _msg(into: bytearray, kind: bytes, payload: bytes) -> None:
        into += struct.pack("<HB", len(payload), kind[0]) + payload

    def topic(self, name: str, fields: Sequence[tuple[str, str]]) -> None:
        """Declare and subscribe ``name`` with fields (type, name); ``float[3]`` arrays ok."""
        parsed: list[tuple[str, str, int]] = []
        text = []
        for ftype, fname in fields:
            count = 1
            base = ftype
            if "[" in ftype:
                base, rest = ftype.split("[")
                count = int(rest.rstrip("]"))
            parsed.append((base, fname, count))
            text.append(f"{ftype} {fname};")
        self._formats[name] = parsed
        self._msg(self.defs, b"F", f"{name}:{''.join(text)}".encode())
        msg_id = len(self._ids)
        self._ids[name] = msg_id
        self._msg(self.body, b"A", struct.pack("<BH", 0, msg_id) + name.encode())

    def parameter(self, name: str, value: int) -> None:
        key = f"int32_t {name}".encode()
        self._msg(self.defs, b"P", struct.pack("<B", len(key)) + key + struct.pack("<i", value))

    def data(self, name: str, *values: float | Sequence[float]) -> None:
        out = bytearray(struct.pack("<H", self._ids[name]))
        for (base, _, count), value in zip(self._formats[name], values, strict=True):
            code = _TYPES[base]
            items = list(value) if isinstance(value, list | tuple) else [value]
            assert len(items) == count
            out += struct.pack("<" + code * count, *items)
        self._msg(self.body, b"D", bytes(out))

    def log(self, level: int, usec: int, text: str) -> None:
        self._msg(self.body, b"L", struct.pack("<BQ", ord("0") + level, usec) + text.encode())

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.write_bytes(bytes(self.head + self.defs + self.body))
        return p
