"""The planner: one pure-numpy step for the whole fleet, shared by the offline simulator
and the flight.

``Planner.step(FleetState, PlannerState) -> (Commands, PlannerState)`` is pure: positions
in, motion directions out, the planner's memory (previous potentials, breadcrumbs, escapes)
an explicit state that is copied, never mutated, so a step is reproducible and replayable.

- :mod:`~apf_mav.planner.config` — the ``planner:`` section: Table 1's gains and the
  switches of ``method: robust``;
- :mod:`~apf_mav.planner.state` — :class:`FleetState`, :class:`PlannerState`,
  :class:`Commands`, :class:`Event`;
- :mod:`~apf_mav.planner.step` — :class:`Planner`: forces, memory, the step;
- :mod:`~apf_mav.planner.escapes` — local-minimum detection and the escapes;
- :mod:`~apf_mav.planner.guards` — line of sight and the collision guard;
- :mod:`~apf_mav.planner.samples` — :class:`FreshSamples`, which live samples the
  detectors see as fresh (the flight's and the re-planner's).
"""

from apf_mav.planner.config import (
    FIX_NAMES,
    METHODS,
    OPT_IN_FIXES,
    Method,
    PlannerConfig,
    Switches,
)
from apf_mav.planner.samples import FreshSamples
from apf_mav.planner.state import Commands, Event, EventKind, FleetState, PlannerState
from apf_mav.planner.step import Planner, PlanningProblem

__all__ = [
    "FIX_NAMES",
    "METHODS",
    "OPT_IN_FIXES",
    "Commands",
    "Event",
    "EventKind",
    "FleetState",
    "FreshSamples",
    "Method",
    "Planner",
    "PlannerConfig",
    "PlannerState",
    "PlanningProblem",
    "Switches",
]
