"""Logs: the flight's .tlog written, any .tlog or PX4 ULog read back, replayed, re-planned,
exported (docs/design.md §6).

- :mod:`~apf_mav.logs.tlog` — :class:`TlogWriter`, the flight's log;
- :mod:`~apf_mav.logs.reader` — :func:`read_log` (:mod:`~apf_mav.logs.tlog_reader`,
  :mod:`~apf_mav.logs.ulog`) into :mod:`~apf_mav.logs.series`;
- :mod:`~apf_mav.logs.events` — the controller's event lines, written and read;
- :mod:`~apf_mav.logs.replay` — what a recorded flight did, measured;
- :mod:`~apf_mav.logs.replan` — the planner and setpoint law re-run on a log;
- :mod:`~apf_mav.logs.export` — CSV, and re-streaming as live MAVLink.
"""

from apf_mav.logs.export import stream, write_csv
from apf_mav.logs.reader import read_log, read_logs
from apf_mav.logs.replan import ReplanResult, replan
from apf_mav.logs.replay import ReplaySummary, VehicleSummary, summarise
from apf_mav.logs.series import TelemetryLog, VehicleLog
from apf_mav.logs.tlog import TlogWriter

__all__ = [
    "ReplanResult",
    "ReplaySummary",
    "TelemetryLog",
    "TlogWriter",
    "VehicleLog",
    "VehicleSummary",
    "read_log",
    "read_logs",
    "replan",
    "stream",
    "summarise",
    "write_csv",
]
