"""The controller's events in a flight log: the STATUSTEXT prefixes ``apf-mav fly`` writes
under its own system id and ``apf-mav replay`` reads back (docs/design.md §6).

One vocabulary for both sides: the flight builds its event lines from these, and the
replay finds the mission phase and the flight's own ending by them. The lines the flight
ends with (apf_mav/flight/sequence.py):

* ``arrived: leader … m from the goal, worst follower … m from its slot``;
* ``abort: <reason>`` — a failsafe, a phase timeout, a separation below the minimum, or
  ``interrupted by SIGINT`` after a signal;
* ``signal: SIGINT received`` (or SIGTERM) — always written before that abort;
* ``error: <message>`` — a :class:`~apf_mav.errors.FlightError` ended the flight.

The first of them is how the flight ended (:func:`flight_ending`); what follows it (the
hold, the return, the landing) is not the mission.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from apf_mav.logs.series import TelemetryLog

__all__ = [
    "ABORT",
    "ARRIVED",
    "BARRIER",
    "ERROR",
    "MISSION_START",
    "PLANNER",
    "SIGNAL",
    "Ending",
    "EndingKind",
    "controller_texts",
    "flight_ending",
    "mission_window",
    "reported_outcome",
]

#: The mission phase begins (the formation leaves its starts for the goal).
MISSION_START = "mission: to the goal"
#: A planner event: ``planner: <vehicle> <kind> <detail>``.
PLANNER = "planner:"
#: The velocity barrier plans a vehicle with a new fitted lag:
#: ``barrier: <vehicle> follows its setpoints with tau … s ...`` (ASCII).
BARRIER = "barrier:"
#: The formation arrived: ``arrived: leader … m from the goal, …``.
ARRIVED = "arrived"
#: A failsafe fired: ``abort: <reason>``.
ABORT = "abort"
#: SIGINT or SIGTERM reached the controller: ``signal: SIGINT received``.
SIGNAL = "signal:"
#: A flight error ended the flight: ``error: <message>`` (written by the flight as text).
ERROR = "error:"

#: How a flight ended, in the flight's own words (``FlightOutcome``); ``error`` is a
#: :class:`~apf_mav.errors.FlightError` the flight raised.
EndingKind = Literal["arrived", "aborted", "interrupted", "error"]


@dataclass(frozen=True)
class Ending:
    """The controller's first ending event.

    Attributes
    ----------
    t : seconds since the log's start
    kind : arrived | aborted | interrupted | error
    text : the whole event line
    reason : the part after the prefix (``"separation 0.80 m between …"``, ``"SIGINT"``)
    """

    t: float
    kind: EndingKind
    text: str
    reason: str


def controller_texts(log: TelemetryLog, controller: int | None = None) -> list[tuple[float, str]]:
    """(time, text) of the controller's STATUSTEXTs: those under system id ``controller``
    (the mission's ``flight.controller_system_id``), or with ``None`` every STATUSTEXT not
    from a vehicle of the log."""
    if controller is not None:
        return [(s.t, s.text) for s in log.statustexts if s.system_id == controller]
    return [(s.t, s.text) for s in log.statustexts if s.system_id not in log.vehicles]


def _ending_of(t: float, text: str) -> Ending | None:
    """The ending ``text`` is, if it is one."""
    head, sep, rest = text.partition(":")
    if not sep:
        return None
    rest = rest.strip()
    if head == ARRIVED:
        return Ending(t, "arrived", text, rest)
    if head == ABORT:
        return Ending(t, "aborted", text, rest)
    if f"{head}:" == SIGNAL:
        return Ending(t, "interrupted", text, rest.removesuffix(" received"))
    if f"{head}:" == ERROR:
        return Ending(t, "error", text, rest)
    return None


def flight_ending(log: TelemetryLog, controller: int | None = None) -> Ending | None:
    """The first of the controller's ending events after the mission phase began (or, in a
    log without that event, the first at all), if the log has one."""
    texts = controller_texts(log, controller)
    begin = next((k for k, (_, s) in enumerate(texts) if s.startswith(MISSION_START)), 0)
    for t, text in texts[begin:]:
        ending = _ending_of(t, text)
        if ending is not None:
            return ending
    return None


def mission_window(log: TelemetryLog, controller: int | None = None) -> tuple[float, float] | None:
    """(start, end) of ``apf-mav fly``'s mission phase from its events, if the log has them:
    from "mission: to the goal" to the next event of the controller that is not a planner
    or barrier event (arrival, signal, abort, ...), or the end of the log. In the merged logs of
    several companion computers each says "mission: to the goal": the window opens at the
    first and goes on through the others."""
    texts = controller_texts(log, controller)
    for k, (t0, text) in enumerate(texts):
        if text.startswith(MISSION_START):
            for t1, later in texts[k + 1 :]:
                if not later.startswith((PLANNER, BARRIER, MISSION_START)):
                    return t0, t1
            return t0, log.duration
    return None


def reported_outcome(log: TelemetryLog, controller: int | None = None) -> str | None:
    """The flight's own last word on how it went ("arrived: ...", "abort: ...",
    "signal: ...", "error: ..."), if any."""
    for _, text in reversed(controller_texts(log, controller)):
        ending = _ending_of(0.0, text)
        if ending is not None:
            return text
    return None
