"""An independent .tlog reader for the tests: pymavlink's own, not apf_mav's.

``tlog_messages(path)`` yields ``(unix µs, message)`` for every packet of a .tlog as
``mavutil`` decodes it, so a test of what apf_mav or the mock wrote does not trust apf_mav's
reader to say so.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pymavlink import mavutil


def tlog_messages(path: str | Path) -> Iterator[tuple[int, Any]]:
    """``(unix µs, message)`` of every decodable packet of the .tlog ``path``, in order."""
    log = mavutil.mavlink_connection(str(path), dialect="common")
    try:
        while True:
            msg = log.recv_match()
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                continue
            yield round(msg._timestamp * 1e6), msg
    finally:
        log.close()
