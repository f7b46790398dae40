"""What a flight gives back (:class:`FlightResult`), the limits it flies within
(:class:`FlightLimits`), and the signal its failsafes raise (:class:`Abort`)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from apf_mav.core.geometry import FloatArray
from apf_mav.mission import Policy

__all__ = [
    "EXIT_ERROR",
    "EXIT_OK",
    "EXIT_SIGINT",
    "EXIT_SIGTERM",
    "TICK_STAGES",
    "Abort",
    "FlightLimits",
    "FlightOutcome",
    "FlightResult",
    "Laps",
    "VehicleEnd",
]

#: Exit codes: done, an error (an aborted flight included), SIGINT, SIGTERM.
EXIT_OK, EXIT_ERROR, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 130, 143

#: How a flight ended: the formation arrived, a failsafe aborted it, a signal interrupted it.
FlightOutcome = Literal["arrived", "aborted", "interrupted"]


#: Where a tick's time goes, in order (:class:`Laps`): the positions read and converted to
#: ENU, the failsafes, the planner, the setpoint law (the velocity barrier in it), the
#: setpoints handed to MAVSDK, the statistics, the .tlog's controller records (setpoints,
#: diagnostics) and the telemetry received since the last tick re-encoded into the .tlog.
TICK_STAGES = (
    "positions", "failsafes", "planner", "setpoint law", "setpoints out", "statistics",
    "tlog records", "tlog telemetry",
)  # fmt: skip


class Laps:
    """Seconds spent in each of ``names``, summed: :meth:`start`, then :meth:`lap` at the
    end of each stage (two ``perf_counter`` calls a stage, ~0.1 µs each)."""

    def __init__(self, names: Sequence[str] = TICK_STAGES) -> None:
        self.total = dict.fromkeys(names, 0.0)
        self._t = 0.0

    def start(self) -> None:
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        t = time.perf_counter()
        self.total[name] += t - self._t
        self._t = t


@dataclass(frozen=True)
class FlightLimits:
    """Timeouts (s) of the phases; tests shorten them. ``ready``: ``None`` is the mission's
    ``flight.ready_timeout_s``."""

    ready: float | None = None
    takeoff: float = 40.0
    form_up: float = 60.0
    mission: float = 600.0
    return_leg: float = 300.0
    landing: float = 90.0


class VehicleEnd(NamedTuple):
    """Where a vehicle was left: its mode as last reported, armed, in the air, and what it
    is doing in words ("landed, disarmed", "holding" …) — PX4 reports the user's intended
    mode again once a failsafe clears (OFFBOARD, disarmed, after a landing), so the mode
    alone says little."""

    mode: str
    armed: bool
    in_air: bool
    doing: str


@dataclass
class FlightResult:
    """What a flight did: outcome, figures, the log."""

    outcome: FlightOutcome
    detail: str
    exit_code: int
    duration_s: float
    ids: tuple[str, ...]
    path_lengths: FloatArray
    min_clearance: float
    min_separation: float
    max_formation_error: float  # the largest follower distance to its mission slot
    # the followers' distance to the slots they fly (the mission's, narrowed past obstacles)
    # at every mission tick, pooled: mean, p95, max
    formation_stats: tuple[float, float, float] | None
    arrival_errors: FloatArray | None
    tlog: Path | None
    final_states: list[VehicleEnd]
    events: list[str] = field(default_factory=list)
    held: dict[str, str] = field(default_factory=dict)  # vehicle id -> why left hovering
    ticks: int = 0
    tick_jitter: FloatArray = field(default_factory=lambda: np.zeros(0))
    tick_to_sent: FloatArray = field(default_factory=lambda: np.zeros(0))
    position_age: FloatArray = field(default_factory=lambda: np.zeros(0))
    setpoints: FloatArray = field(default_factory=lambda: np.zeros(0))
    # seconds spent in each of TICK_STAGES over all ticks, and in the links' telemetry
    # callbacks (MAVSDK's threads) over the whole flight
    stage_s: dict[str, float] = field(default_factory=dict)
    telemetry_s: float = 0.0
    # the same to the mission's own slots (leader + offset): narrowing counts as error
    mission_slot_stats: tuple[float, float, float] | None = None


class Abort(Exception):  # noqa: N818 - a control-flow signal, not an error
    """A failsafe fired: why, who is lost, and the policy (``None``: the mission's
    ``on_abort``).

    ``lost`` vehicles are no longer commanded; of them, ``abandoned`` ones left the commanded
    mode by themselves (a pilot, an autopilot failsafe) and get no command at all; ``code``
    is the exit code (a signal's, or 1).
    """

    def __init__(
        self,
        reason: str,
        lost: Sequence[int] = (),
        policy: Policy | None = None,
        code: int = EXIT_ERROR,
        abandoned: Sequence[int] = (),
    ) -> None:
        super().__init__(reason)
        self.reason = reason
        self.lost = tuple(lost)
        self.abandoned = tuple(abandoned)
        self.policy: Policy | None = policy
        self.code = code
