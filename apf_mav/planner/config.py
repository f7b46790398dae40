"""Planner configuration: the paper's Table 1 plus the switches of ``method: robust``.

The defaults are the paper's Table 1. Each robustness fix is a named switch; ``None`` means
"what the method implies" (on for ``robust``, off for ``paper`` and ``traditional``), so a
mission can, for example, run ``robust`` with one fix turned off to see what that fix buys.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, GetCoreSchemaHandler
from pydantic_core import PydanticCustomError, core_schema

Method = Literal["traditional", "paper", "robust"]
METHODS: tuple[Method, ...] = ("traditional", "paper", "robust")

#: The farthest a mission reaches (m): every coordinate (starts, goal, obstacles, the
#: geofence, slot offsets) lies within ±MAX_DISTANCE of the world frame's origin, and every
#: length is at most this. A formation mission is local ENU metres round its origin; 100 km
#: is far beyond any of them and keeps the planner's arithmetic far from overflow.
MAX_DISTANCE = 100_000.0

#: The shortest length (m) the planner is given (``step``, the influence distances, the
#: tolerances, ...): 1 mm. Shorter ones only make runs that never end.
MIN_LENGTH = 0.001

#: The most steps one offline run may be given (``planner.max_steps``, ``plan --max-steps``).
MAX_STEPS = 10_000_000


@dataclass(frozen=True, slots=True)
class Bounds:
    """Annotated metadata: a number at least ``low`` and at most ``high`` (``None``: no
    bound), in ``unit``.

    It is checked after the field's own constraints, so ``gt=0`` still reports a zero as
    ``must be > 0``; the error's message is the problem, the mission loader adds the value.
    """

    low: float | None = None
    high: float | None = None
    unit: str = "m"

    def __get_pydantic_core_schema__(
        self, source: Any, handler: GetCoreSchemaHandler
    ) -> core_schema.CoreSchema:
        return core_schema.no_info_after_validator_function(self._check, handler(source))

    def _check(self, value: float) -> float:
        if self.low is not None and value < self.low:
            raise PydanticCustomError("out_of_range", f"must be at least {self._show(self.low)}")
        if self.high is not None and value > self.high:
            raise PydanticCustomError("out_of_range", f"must be at most {self._show(self.high)}")
        return value

    def _show(self, bound: float) -> str:
        number = str(bound) if isinstance(bound, int) else f"{bound:g}"
        return f"{number} {self.unit}" if self.unit else number

    def describe(self) -> str:
        """The bounds as the mission reference shows them: ``≥ 0.001 m, ≤ 100000 m``."""
        parts = [f"≥ {self._show(self.low)}"] if self.low is not None else []
        if self.high is not None:
            parts.append(f"≤ {self._show(self.high)}")
        return ", ".join(parts)


#: A planner length (m): at least MIN_LENGTH, at most MAX_DISTANCE.
Length = Annotated[float, Bounds(MIN_LENGTH, MAX_DISTANCE)]


class PlannerConfig(BaseModel):
    """The ``planner:`` section of a mission file."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Method = Field(
        default="robust",
        description="classic APF, the paper as written, or the paper with the fixes below",
    )
    k_att: float = Field(default=1.0, gt=0, description="K_att, attractive gain")
    k_obs: float = Field(default=10.0, ge=0, description="K_obs, obstacle repulsive gain")
    k_rep: float = Field(default=5.0, ge=0, description="K_rep, inter-drone repulsive gain")
    rho_0: Length = Field(default=3.0, gt=0, description="rho_0, obstacle influence distance (m)")
    rho_rep0: Length = Field(default=3.0, gt=0, description="rho_rep0, inter-drone influence (m)")
    step: Length = Field(default=0.1, gt=0, description="d, metres per planner step")
    reach_exponent: float = Field(default=0.7, ge=0, description="the paper's exponent ℜ")
    u_min: float = Field(default=0.001, ge=0, description="U_min, |ΔU| local-minimum threshold")
    goal_tolerance: Length = Field(default=0.2, gt=0, description="leader 'reached' radius (m)")
    slot_tolerance: Length = Field(default=0.3, gt=0, description="follower 'in slot' radius (m)")
    vehicle_radius: Length = Field(default=0.2, gt=0, description="collision radius of a drone (m)")
    max_steps: Annotated[int, Bounds(high=MAX_STEPS, unit="")] | None = Field(
        default=None, gt=0, description="default 3·|goal−start|/d + 1500"
    )
    escape_distance: Length = Field(
        default=3.0, gt=0, description="metres flown with an escape active (the paper gives none)"
    )
    trap_window: Length = Field(
        default=4.0, gt=0, description="metres of travel the progress detector looks back over"
    )
    trap_ratio: float = Field(
        default=0.25,
        gt=0,
        lt=1,
        description="net/travelled displacement below which a drone is trapped",
    )

    reach_cap: Length = Field(
        default=5.0,
        gt=0,
        description="ρ_g (m) beyond which bounded_reach keeps the classic repulsion",
    )
    # --- the fixes of method: robust (None = on for robust, off otherwise) ---------------
    goal_line_of_sight: bool | None = Field(
        default=None,
        description=(
            "Goal near an obstacle: with ℜ = 0.7 a goal within ~1 m of an obstacle keeps a "
            "second minimum in front of it. Within 3·rho_0 of its target, a drone held back by "
            "obstacles whose straight way in keeps rho_0/2 from every obstacle (or as much as "
            "the target itself has, never under vehicle_radius) drops the obstacle repulsion "
            "and flies straight in. Followers do so only once the leader has arrived."
        ),
    )
    progress_detector: bool | None = Field(
        default=None,
        description=(
            "Bouncing traps: at fixed step d a trapped drone bounces between two points, so "
            "|ΔU| < U_min almost never fires. Also flag a drone whose net displacement over "
            "the last trap_window metres flown is below trap_ratio of that distance."
        ),
    )
    follower_slot_progress: bool | None = Field(
        default=None,
        description=(
            "False triggers for followers: a follower chasing a moving slot sees ΔU change "
            "with the slot, not with its own progress. A follower is only flagged while its "
            "distance to its slot is not shrinking and an obstacle is within rho_0."
        ),
    )
    follower_still_slot: bool | None = Field(
        default=None,
        description=(
            "Followers keeping pace: a follower flying with its moving slot holds its "
            "distance to it, so |ΔU| < U_min although it is progressing (in a forest, at "
            "every obstacle it passes). A follower's ΔU test only counts while its slot "
            "stands still (moved under d/2 since its last sample); the progress detector "
            "still catches a follower stuck while the leader flies on."
        ),
    )
    tangent_escape: bool | None = Field(
        default=None,
        description=(
            "Narrow Type 2 gaps: the paper's weighting only rescales the repulsion and leaves "
            "the drone in a new trap in front of a gap it cannot pass. The escape (for Type 1 "
            "and Type 2 traps alike) instead follows the obstacles' boundary (horizontal "
            "tangent of the total repulsion, held at rho_0/2, side chosen by the Type 1 rule) "
            "until the drone is closer to its target than where it was trapped and the way "
            "ahead no longer points into the obstacles."
        ),
    )
    cap_repulsion: bool | None = Field(
        default=None,
        description=(
            "Cylinder tops: the paper's rho is infinite above h, so drones skim over tops where "
            "nothing repels. Above h, rho becomes the true distance to the top (cap or apex), "
            "continuous with the side distance at z = h."
        ),
    )
    follower_reach_floor: bool | None = Field(
        default=None,
        description=(
            "Followers' weakened avoidance: a follower's rho_g^ℜ shrinks near its moving slot, "
            "which weakens its avoidance exactly when it passes an obstacle. For followers the "
            "factor uses max(rho_g, rho_0)."
        ),
    )
    narrow_slots: bool | None = Field(
        default=None,
        description=(
            "A formation that stays a formation: every drone steps d, so a follower that "
            "detours round an obstacle its slot was dragged past stays behind (5–9 m on the "
            "shipped formation). Each follower's slot is pulled in along its offset to the "
            "widest of 1, 0.875, … 0.25 (eighths) whose way from the leader keeps rho_0/2 "
            "from every obstacle, and let out at d a step once clear; full slots near the "
            "goal."
        ),
    )
    narrow_together: bool | None = Field(
        default=None,
        description=(
            "A formation that narrows out of shape: narrow_slots pulls each follower's slot "
            "in on its own, so a rear follower's slot may land in front of, or beside, the "
            "one ahead of it, which it then cannot pass (inter-drone repulsion offline, the "
            "separation barrier in flight): it lagged 4–6 m behind that slot. All followers "
            "of a leader share one share of their offsets: the least any of them needs at "
            "the leader's position and one formation length ahead of it, changed by at most "
            "d a tick at the widest slot, in as out (the followers can follow it), and never "
            "so small that two slots (or a slot and the leader) come closer than "
            "min_separation + 0.5 m, or than they are at full scale."
        ),
    )
    follower_catch_up: bool | None = Field(
        default=None,
        description=(
            "Followers that can never catch up: offline every drone steps d, so a follower "
            "that fell behind (a detour, a narrowed slot let out) stays behind until the "
            "leader arrives. Out of its slot a follower steps up to 2 d (from d at "
            "slot_tolerance to 2 d two metres further), as in flight it flies up to max_speed."
        ),
    )
    catch_up_past_obstacles: bool | None = Field(
        default=None,
        description=(
            "Followers that fall behind past every obstacle: with follower_catch_up alone a "
            "follower within rho_0 of an obstacle steps only d, so on the shipped formation "
            "it fell 3–5 m behind a narrowed slot while passing each obstacle group (in "
            "flight it catches up at max_speed there too). It also steps up to 2 d within "
            "rho_0 of a single obstacle, when not escaping and its move brings it nearer "
            "its slot; between two or more obstacles it still steps d."
        ),
    )
    climb_over: bool | None = Field(
        default=None,
        description=(
            "Flying over is an escape too: a trapped drone facing obstacles lower than the "
            "ceiling (the geofence top less 2 m; none offline without a geofence) climbs "
            "straight up until rho_0/2 above the tallest of them within 2 rho_0, when that "
            "is shorter than going round them, or when its last escape round gave up (a "
            "concave pocket); then the planner flies on over the tops (cap_repulsion)."
        ),
    )
    bounded_reach: bool | None = Field(
        default=None,
        description=(
            "Gaps far from the goal: ρ_g^ℜ makes the repulsion 14× the classic one 45 m from "
            "the goal, so gaps traditional APF slides through look closed (in a forest the "
            "leader bounces in front of them, and a follower far behind its slot stalls in "
            "them). The factor becomes (min(ρ_g, reach_cap) / reach_cap)^ℜ: the classic "
            "repulsion beyond reach_cap of the target, fading to 0 at it as the paper's."
        ),
    )
    follower_short_escape: bool | None = Field(
        default=None,
        description=(
            "Escapes that overstay: a follower's slot moves on with the leader, so 'closer "
            "to its target than where it was trapped' may never come, and its boundary "
            "following took it 17–26 m round a cluster of trees while the formation flew "
            "on. A follower's tangent escape ends after one escape distance once its way "
            "ahead is clear (after four without this fix)."
        ),
    )
    collision_guard: bool | None = Field(
        default=None,
        description=(
            "Last line of defence: a step that would end within vehicle_radius (+2 cm) of an "
            "obstacle, or within twice that of another drone, gets just enough of the outward "
            "normal to stay out (repeated projection when several constraints meet)."
        ),
    )

    def for_method(self, method: Method | None) -> PlannerConfig:
        """This configuration planned with ``method`` (itself for ``None`` or its own)."""
        if method is None or method == self.method:
            return self
        return self.model_copy(update={"method": method})

    def switches(self) -> Switches:
        """The effective on/off value of every fix for this configuration's method."""
        default = self.method == "robust"

        def pick(value: bool | None) -> bool:
            return default if value is None else value

        return Switches(
            improved_repulsion=self.method != "traditional",
            escapes=self.method != "traditional",
            goal_line_of_sight=pick(self.goal_line_of_sight),
            progress_detector=pick(self.progress_detector),
            follower_slot_progress=pick(self.follower_slot_progress),
            follower_still_slot=pick(self.follower_still_slot),
            tangent_escape=pick(self.tangent_escape),
            cap_repulsion=pick(self.cap_repulsion),
            follower_reach_floor=pick(self.follower_reach_floor),
            narrow_slots=pick(self.narrow_slots),
            narrow_together=pick(self.narrow_together),
            follower_catch_up=pick(self.follower_catch_up),
            catch_up_past_obstacles=pick(self.catch_up_past_obstacles),
            climb_over=pick(self.climb_over),
            bounded_reach=pick(self.bounded_reach),
            follower_short_escape=pick(self.follower_short_escape),
            collision_guard=pick(self.collision_guard),
        )


FIX_NAMES: tuple[str, ...] = (
    "goal_line_of_sight",
    "progress_detector",
    "follower_slot_progress",
    "follower_still_slot",
    "tangent_escape",
    "cap_repulsion",
    "follower_reach_floor",
    "narrow_slots",
    "narrow_together",
    "follower_catch_up",
    "catch_up_past_obstacles",
    "climb_over",
    "bounded_reach",
    "follower_short_escape",
    "collision_guard",
)
#: Fixes that stay off for every method unless a mission sets them (measured, not yet
#: good enough to be robust's default); the ablation shows robust with each one on.
#: None at present.
OPT_IN_FIXES: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Switches:
    """Resolved behaviour flags, read by the planner on its hot path."""

    improved_repulsion: bool
    escapes: bool
    goal_line_of_sight: bool
    progress_detector: bool
    follower_slot_progress: bool
    follower_still_slot: bool
    tangent_escape: bool
    cap_repulsion: bool
    follower_reach_floor: bool
    narrow_slots: bool
    narrow_together: bool
    follower_catch_up: bool
    catch_up_past_obstacles: bool
    climb_over: bool
    bounded_reach: bool
    follower_short_escape: bool
    collision_guard: bool
