"""Telemetry logs in: :func:`read_log` reads a MAVLink .tlog of any origin or a PX4 ULog
(told apart by their first bytes, not their names) into a :class:`TelemetryLog`: one
:class:`VehicleLog` per system that reports a position, mapped by MAVLink system id
(docs/design.md §6). See :mod:`~apf_mav.logs.tlog_reader` for frames and damage.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from apf_mav.errors import TelemetryError
from apf_mav.files import regular_file
from apf_mav.logs.series import Diagnostic, StatusText, TelemetryLog, VehicleLog
from apf_mav.logs.tlog_reader import read_tlog, read_tlogs
from apf_mav.logs.ulog import ULOG_MAGIC, read_ulog

__all__ = [
    "Diagnostic",
    "StatusText",
    "TelemetryLog",
    "VehicleLog",
    "read_log",
    "read_logs",
    "read_tlog",
    "read_tlogs",
    "read_ulog",
]


def read_logs(
    paths: Sequence[str | Path], *, origin: tuple[float, float, float] | None = None
) -> TelemetryLog:
    """One log, or several .tlogs of one flight read as one (:func:`read_tlogs`: the logs
    of its companion computers); a ULog holds one vehicle's own log and is read alone."""
    if len(paths) == 1:
        return read_log(paths[0], origin=origin)
    for path in paths:
        if _is_ulog(Path(path)):
            raise TelemetryError("a ULog is read alone, not merged with other logs", file=path)
    return read_tlogs(paths, origin=origin)


def _is_ulog(p: Path) -> bool:
    """The file starts as a ULog does (a .tlog otherwise: told apart by content); a FIFO
    or a device is refused before it is opened (:func:`~apf_mav.files.regular_file`)."""
    regular_file(p, "a telemetry log", lambda problem: TelemetryError(problem, file=p))
    try:
        with p.open("rb") as f:
            return f.read(len(ULOG_MAGIC)) == ULOG_MAGIC
    except OSError as e:
        raise TelemetryError(f"cannot read: {e.strerror or e}", file=p) from None


def read_log(path: str | Path, *, origin: tuple[float, float, float] | None = None) -> TelemetryLog:
    """Read a .tlog or a .ulg (told apart by content); see the module docs.

    Parameters
    ----------
    path : the log
    origin : (lat°, lon°, alt m AMSL) of the ENU frame, normally the mission's
    """
    p = Path(path)
    if _is_ulog(p):
        return read_ulog(p, origin=origin)
    return read_tlog(p, origin=origin)
