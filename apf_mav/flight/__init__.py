"""The flight: the mission flown over MAVSDK 4, one planner tick for the whole fleet.

- :mod:`~apf_mav.flight.link` — the :class:`VehicleLink` contract and the vehicle state;
- :mod:`~apf_mav.flight.mavsdk_link` — its MAVSDK 4 implementation (the only mavsdk user);
- :mod:`~apf_mav.flight.watchdog` — the thread that stops the fleet when the loop stalls;
- :mod:`~apf_mav.flight.realtime` — SCHED_FIFO for the loop and the watchdog, on request;
- :mod:`~apf_mav.flight.failsafes` — the checks of every tick, as pure functions;
- :mod:`~apf_mav.flight.sequence` — :class:`Flight`: phases, ticks, endings;
- :mod:`~apf_mav.flight.result` — :class:`FlightResult`, :class:`FlightLimits`, the abort;
- :mod:`~apf_mav.flight.fly` — :func:`fly`, the entry point.
"""

from apf_mav.flight.fly import fly
from apf_mav.flight.link import Sample, VehicleLink, VehicleState
from apf_mav.flight.realtime import check_realtime
from apf_mav.flight.result import (
    EXIT_ERROR,
    EXIT_OK,
    EXIT_SIGINT,
    EXIT_SIGTERM,
    Abort,
    FlightLimits,
    FlightOutcome,
    FlightResult,
    VehicleEnd,
)
from apf_mav.flight.sequence import Flight, FlightSnapshot, VehicleSnapshot
from apf_mav.flight.watchdog import Watchdog

__all__ = [
    "EXIT_ERROR",
    "EXIT_OK",
    "EXIT_SIGINT",
    "EXIT_SIGTERM",
    "Abort",
    "Flight",
    "FlightLimits",
    "FlightOutcome",
    "FlightResult",
    "FlightSnapshot",
    "Sample",
    "VehicleEnd",
    "VehicleLink",
    "VehicleSnapshot",
    "VehicleState",
    "Watchdog",
    "check_realtime",
    "fly",
]
