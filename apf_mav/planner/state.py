"""What the planner reads, remembers and returns: :class:`FleetState` in, :class:`Commands`
out, its memory a :class:`PlannerState`; :class:`Tick` is what one step computed on the
way, handed to the detectors, escapes and guards.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from apf_mav.core import minima
from apf_mav.core.geometry import FloatArray, IntArray

__all__ = [
    "ESCAPE_FIELDS",
    "BoolArray",
    "Commands",
    "Event",
    "EventKind",
    "FleetState",
    "PlannerState",
    "Tick",
]

BoolArray = NDArray[np.bool_]

#: What the planner reports: a trap detected, an escape started, an escape ended.
EventKind = Literal["trapped", "escape_start", "escape_end"]


@dataclass(slots=True)
class FleetState:
    """What the planner sees at one tick. Treat as immutable (not frozen: a frozen
    dataclass takes ~1 µs more to make, a tenth of a small fleet's step).

    Attributes
    ----------
    positions : (n, 3) positions, world ENU
    fresh : (n,) True where the sample is new since the last tick; detectors and distance
        counters only use fresh samples (``None``: all fresh, as offline)
    targets : (n, 3) optional explicit targets replacing goal and slots (form-up, return);
        every drone is then planned independently with ``goal_tolerance``
    """

    positions: FloatArray
    fresh: BoolArray | None = None
    targets: FloatArray | None = None


@dataclass(frozen=True, slots=True)
class Event:
    """Something the planner decided: a trap detected, an escape started or ended."""

    step: int
    drone: int
    kind: EventKind
    detail: str


ESCAPE_FIELDS = (
    "escape",
    "escape_flown",
    "escape_obstacle",
    "escape_sign",
    "escape_goal_distance",
    "escape_gave_up",
    "escape_top",
)


@dataclass(slots=True)
class PlannerState:
    """The planner's memory. Treat as immutable: :meth:`Planner.step` returns a new one."""

    step: int
    potential: FloatArray  # (n,) U_all at the last fresh sample (inf before the first)
    positions: FloatArray  # (n, 3) last fresh positions (nan before the first)
    goal_distance: FloatArray  # (n,) ρ_g at the last fresh sample
    targets: FloatArray  # (n, 3) the target (goal or slot) at the last fresh sample
    slot_scale: FloatArray  # (n,) each follower's share of its horizontal offset (narrow_slots)
    travelled: FloatArray  # (n,) metres flown (fresh samples)
    crumbs: minima.Breadcrumbs
    escape: NDArray[np.intp]  # (n,) minima.NONE / TYPE1 / TYPE2 / TANGENT
    escape_flown: FloatArray  # (n,) metres flown in the current escape
    escape_obstacle: NDArray[np.intp]  # (n,) the Type 1 obstacle
    escape_sign: FloatArray  # (n,) ±1, the side
    escape_goal_distance: FloatArray  # (n,) ρ_g where the drone was trapped
    escape_gave_up: BoolArray  # (n,) last tangent escape hit its limit: flip side next time
    escape_top: FloatArray  # (n,) the height a climb-over escape ends at
    # Copy-on-write bookkeeping of :meth:`successor`: the arrays this state may write.
    _owned: set[str] = field(default_factory=set, repr=False, compare=False)

    @classmethod
    def initial(cls, n: int) -> PlannerState:
        return cls(
            step=0,
            potential=np.full(n, np.inf),  # |ΔU| = ∞ on the first sample
            positions=np.full((n, 3), np.nan),
            goal_distance=np.full(n, np.inf),
            targets=np.full((n, 3), np.nan),
            slot_scale=np.ones(n),
            travelled=np.zeros(n),
            crumbs=minima.Breadcrumbs(n),
            escape=np.zeros(n, dtype=np.intp),
            escape_flown=np.zeros(n),
            escape_obstacle=np.full(n, -1, dtype=np.intp),
            escape_sign=np.ones(n),
            escape_goal_distance=np.zeros(n),
            escape_gave_up=np.zeros(n, dtype=bool),
            escape_top=np.full(n, np.inf),
        )

    def successor(self) -> PlannerState:
        """A new state sharing this one's arrays; call :meth:`own` before writing one.

        Written out field by field: ~0.25 µs, against ~1 µs for a loop over the fields and
        ten times that for ``dataclasses.replace`` (``tests/planner/test_step.py`` checks
        that it shares every field)."""
        new = object.__new__(PlannerState)
        new.step = self.step
        new.potential = self.potential
        new.positions = self.positions
        new.goal_distance = self.goal_distance
        new.targets = self.targets
        new.slot_scale = self.slot_scale
        new.travelled = self.travelled
        new.crumbs = self.crumbs
        new.escape = self.escape
        new.escape_flown = self.escape_flown
        new.escape_obstacle = self.escape_obstacle
        new.escape_sign = self.escape_sign
        new.escape_goal_distance = self.escape_goal_distance
        new.escape_gave_up = self.escape_gave_up
        new.escape_top = self.escape_top
        new._owned = set()
        return new

    def own(self, *names: str) -> None:
        """Give this state its own copy of the named arrays (once) so it may write them."""
        for name in names:
            if name not in self._owned:
                setattr(self, name, getattr(self, name).copy())
                self._owned.add(name)

    def own_escapes(self) -> None:
        self.own(*ESCAPE_FIELDS, "crumbs")

    def copy(self) -> PlannerState:
        """A deep copy: every array (and the breadcrumbs) copied."""
        arrays = {
            f.name: getattr(self, f.name).copy()
            for f in dataclasses.fields(self)
            if f.name not in ("step", "_owned")
        }
        return replace(self, **arrays, _owned=set())


@dataclass(slots=True)
class Commands:
    """The planner's output for one tick. Treat as immutable (not frozen, as
    :class:`FleetState`).

    Attributes
    ----------
    direction : (n, 3) unit direction of motion, zero where the drone holds; where the
        collision guard added part of an outward normal its length differs from 1 (the step is
        direction × step_length either way)
    step_length : (n,) min(d, ρ_g): the offline step, also the flight's slow-down cue
    force : (n, 3) F_all after escapes
    potential : (n,) U_all
    targets : (n, 3) each drone's target this tick (goal or slot)
    goal_distance : (n,) ρ_g
    escape : (n,) active escape kind per drone (minima.NONE …)
    events : what happened this tick
    """

    direction: FloatArray
    step_length: FloatArray
    force: FloatArray
    potential: FloatArray
    targets: FloatArray
    goal_distance: FloatArray
    escape: NDArray[np.intp]
    events: tuple[Event, ...] = field(default=())

    @property
    def displacement(self) -> FloatArray:
        """The offline step of every drone: direction × step_length, (n, 3)."""
        return self.direction * self.step_length[:, None]




@dataclass(slots=True)
class Tick:
    """The quantities one :meth:`~apf_mav.planner.Planner.step` computed, for its detectors
    (read only; not frozen, as :class:`FleetState`).

    Attributes
    ----------
    positions : (n, 3) X
    targets : (n, 3) T, goal or slot
    rho : (p,) ρ_obs of every (drone, obstacle) pair ``pi``, ``pj``
    active : (p,) the pair is within ρ_0
    n_active : (n,) obstacles within ρ_0 of each drone
    potential : (n,) U_all
    goal_distance : (n,) ρ_g
    fresh : (n,) the sample is new since the last step
    away : (n,) ρ_g above the drone's tolerance
    follower : (n,) flying a slot (False for every drone with explicit targets)
    dropped : (n,) a breadcrumb was dropped this step, ``None`` without the progress detector
    """

    positions: FloatArray
    targets: FloatArray
    rho: FloatArray
    pi: IntArray
    pj: IntArray
    active: BoolArray
    n_active: FloatArray
    potential: FloatArray
    goal_distance: FloatArray
    fresh: BoolArray
    away: BoolArray
    follower: BoolArray
    dropped: BoolArray | None
