"""The controller's events in a flight log: the STATUSTEXT prefixes ``apf-mav fly`` writes
under its own system id and ``apf-mav replay`` reads back (docs/design.md §6).

One vocabulary for both sides: the flight builds its event lines from these, and the
replay finds the mission phase and the flight's own outcome by them.
"""

from __future__ import annotations

from apf_mav.logs.series import TelemetryLog

__all__ = [
    "ABORT",
    "ARRIVED",
    "MISSION_START",
    "PLANNER",
    "SIGNAL",
    "controller_texts",
    "mission_window",
    "reported_outcome",
]

#: The mission phase begins (the formation leaves its starts for the goal).
MISSION_START = "mission: to the goal"
#: A planner event: ``planner: <vehicle> <kind> <detail>``.
PLANNER = "planner:"
#: The formation arrived: ``arrived: leader … m from the goal, …``.
ARRIVED = "arrived"
#: A failsafe fired: ``abort: <reason>``.
ABORT = "abort"
#: SIGINT or SIGTERM reached the controller: ``signal: SIGINT received``.
SIGNAL = "signal:"


def controller_texts(log: TelemetryLog) -> list[tuple[float, str]]:
    """(time, text) of every STATUSTEXT not from a vehicle of the log: the controller's."""
    return [(s.t, s.text) for s in log.statustexts if s.system_id not in log.vehicles]


def mission_window(log: TelemetryLog) -> tuple[float, float] | None:
    """(start, end) of ``apf-mav fly``'s mission phase from its events, if the log has them:
    from "mission: to the goal" to the next event of the controller that is not a planner
    event (arrival, abort, ...), or the end of the log."""
    texts = controller_texts(log)
    for k, (t0, text) in enumerate(texts):
        if text.startswith(MISSION_START):
            for t1, later in texts[k + 1 :]:
                if not later.startswith(PLANNER):
                    return t0, t1
            return t0, log.duration
    return None


def reported_outcome(log: TelemetryLog) -> str | None:
    """The flight's own last word on how it went ("arrived: ...", "abort: ..."), if any."""
    for _, text in reversed(controller_texts(log)):
        if text.startswith((ARRIVED, ABORT)):
            return text
    return None
