"""apf_mav: leader–follower drone formations through 3-D obstacles with an improved
artificial potential field, planned offline or flown over MAVLink (MAVSDK 4).

The public Python API (the CLI is ``apf-mav``)::

    from apf_mav import Mission, simulate
    mission = Mission.from_yaml("missions/paper_formation.yaml")
    result = simulate(mission, method="robust")
    result.outcome, result.steps, result.min_obstacle_clearance

The planner itself is pure numpy: :class:`Planner` turns positions (:class:`FleetState`)
into motion directions (:class:`Commands`), its memory an explicit :class:`PlannerState`.
"""

from apf_mav.config import METHODS, Method, PlannerConfig
from apf_mav.errors import ApfMavError, FlightError, MissionError, PreflightError, TelemetryError
from apf_mav.geometry import Obstacles
from apf_mav.mission import Mission
from apf_mav.planner import Commands, Event, FleetState, Planner, PlannerState
from apf_mav.simulate import SimResult, simulate, simulate_batch

__version__ = "0.1.0"

__all__ = [
    "METHODS",
    "ApfMavError",
    "Commands",
    "Event",
    "FleetState",
    "FlightError",
    "Method",
    "Mission",
    "MissionError",
    "Obstacles",
    "Planner",
    "PlannerConfig",
    "PlannerState",
    "PreflightError",
    "SimResult",
    "TelemetryError",
    "__version__",
    "simulate",
    "simulate_batch",
]
