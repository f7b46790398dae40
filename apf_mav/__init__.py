"""apf_mav: leader–follower drone formations through 3-D obstacles with an improved
artificial potential field, planned offline or flown over MAVLink (MAVSDK 4).

The public Python API (the command line is ``apf-mav``)::

    from apf_mav import Mission, simulate
    mission = Mission.from_yaml("missions/paper_formation.yaml")
    result = simulate(mission, method="robust")
    result.outcome, result.steps, result.min_obstacle_clearance

Offline: :class:`Mission`, :func:`simulate`, :func:`simulate_batch`, :func:`evaluate`, the
:class:`Planner` itself (pure numpy: :class:`FleetState` in, :class:`Commands` out, its
memory a :class:`PlannerState`). Flying: :func:`check_flyable`, :func:`fly`. Logs:
:func:`read_log`. Errors: :class:`ApfMavError` and its family.

Names are loaded on first use, so ``import apf_mav`` (or a pure floor such as
``apf_mav.planner``) does not pull in the flight's dependencies (MAVSDK, asyncio, rich).
The floors and what each may import are in ``docs/architecture.md``.
"""

from __future__ import annotations

import importlib
from importlib.metadata import version
from typing import TYPE_CHECKING, Any

__version__ = version("apf_mav")  # pyproject.toml's, the one place it is written

#: Public name -> the module that defines it.
_EXPORTS: dict[str, str] = {
    "ApfMavError": "apf_mav.errors",
    "CommandError": "apf_mav.errors",
    "FlightError": "apf_mav.errors",
    "FlightTimeoutError": "apf_mav.errors",
    "MissionError": "apf_mav.errors",
    "NotReadyError": "apf_mav.errors",
    "PreflightError": "apf_mav.errors",
    "SweepError": "apf_mav.errors",
    "TelemetryError": "apf_mav.errors",
    "UsageError": "apf_mav.errors",
    "Obstacles": "apf_mav.core.geometry",
    "METHODS": "apf_mav.planner.config",
    "Method": "apf_mav.planner.config",
    "PlannerConfig": "apf_mav.planner.config",
    "Commands": "apf_mav.planner.state",
    "Event": "apf_mav.planner.state",
    "FleetState": "apf_mav.planner.state",
    "PlannerState": "apf_mav.planner.state",
    "Planner": "apf_mav.planner.step",
    "Mission": "apf_mav.mission.schema",
    "check_flyable": "apf_mav.mission.checks",
    "SimResult": "apf_mav.sim.simulate",
    "simulate": "apf_mav.sim.simulate",
    "simulate_batch": "apf_mav.sim.simulate",
    "evaluate": "apf_mav.sim.evaluate",
    "FlightResult": "apf_mav.flight.result",
    "fly": "apf_mav.flight.fly",
    "read_log": "apf_mav.logs.reader",
}

__all__ = ["__version__", *sorted(_EXPORTS)]

if TYPE_CHECKING:
    from apf_mav.core.geometry import (
        Obstacles as Obstacles,
    )
    from apf_mav.errors import ApfMavError as ApfMavError
    from apf_mav.errors import CommandError as CommandError
    from apf_mav.errors import FlightError as FlightError
    from apf_mav.errors import FlightTimeoutError as FlightTimeoutError
    from apf_mav.errors import MissionError as MissionError
    from apf_mav.errors import NotReadyError as NotReadyError
    from apf_mav.errors import PreflightError as PreflightError
    from apf_mav.errors import SweepError as SweepError
    from apf_mav.errors import TelemetryError as TelemetryError
    from apf_mav.errors import UsageError as UsageError
    from apf_mav.flight.fly import (
        fly as fly,
    )
    from apf_mav.flight.result import (
        FlightResult as FlightResult,
    )
    from apf_mav.logs.reader import (
        read_log as read_log,
    )
    from apf_mav.mission.checks import (
        check_flyable as check_flyable,
    )
    from apf_mav.mission.schema import (
        Mission as Mission,
    )
    from apf_mav.planner.config import METHODS as METHODS
    from apf_mav.planner.config import Method as Method
    from apf_mav.planner.config import PlannerConfig as PlannerConfig
    from apf_mav.planner.state import Commands as Commands
    from apf_mav.planner.state import Event as Event
    from apf_mav.planner.state import FleetState as FleetState
    from apf_mav.planner.state import PlannerState as PlannerState
    from apf_mav.planner.step import (
        Planner as Planner,
    )
    from apf_mav.sim.evaluate import (
        evaluate as evaluate,
    )
    from apf_mav.sim.simulate import SimResult as SimResult
    from apf_mav.sim.simulate import simulate as simulate
    from apf_mav.sim.simulate import simulate_batch as simulate_batch


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'apf_mav' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next access is a plain lookup
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
