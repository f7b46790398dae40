"""One planner step for the whole fleet, shared by the offline simulator and the flight.

``Planner.step(fleet, state) -> (Commands, state')`` is pure: positions in, motion
directions out, with the planner's memory (previous potentials, breadcrumbs, escapes) an
explicit :class:`PlannerState` that is copied, never mutated, so a step is reproducible and
replayable. Everything is in the world frame (ENU metres).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from apf_mav.core import fields, formation, geometry, jit, minima
from apf_mav.core.geometry import FloatArray, ObstacleLike, Obstacles, PairIndex
from apf_mav.core.jit import as_kernel_array, kernel
from apf_mav.planner import escapes, guards, slots
from apf_mav.planner.config import Method, PlannerConfig, Switches
from apf_mav.planner.state import Commands, Event, FleetState, PlannerState, Tick

__all__ = ["FORCE_EPS", "Planner", "PlanningProblem"]

#: Forces shorter than this give no direction (the drone holds).
FORCE_EPS = 1e-12
#: ``follower_catch_up``: a follower's step grows from d at ``slot_tolerance`` from its slot
#: to CATCH_UP_MAX × d, CATCH_UP_SPAN metres further out.
CATCH_UP_MAX = 2.0
CATCH_UP_SPAN = 2.0


_NO_PAIRS = np.zeros(0, dtype=np.intp)
_NO_SEPARATIONS = np.zeros((0, 0))


class PlanningProblem(Protocol):
    """What the planner needs of a mission (:class:`apf_mav.mission.Mission` is one)."""

    @property
    def planner(self) -> PlannerConfig: ...
    @property
    def obstacles(self) -> Sequence[ObstacleLike]: ...
    @property
    def goal_array(self) -> FloatArray: ...
    @property
    def slot_offsets(self) -> FloatArray: ...
    @property
    def leader_index(self) -> int: ...


#: A climb-over escape stays this far below the geofence top (m).
CEILING_MARGIN = 2.0


def ceiling_of(mission: PlanningProblem) -> float:
    """How high the mission's drones may climb to escape: the geofence top less
    :data:`CEILING_MARGIN`, ∞ without a geofence (an offline mission in open air)."""
    flight = getattr(mission, "flight", None)
    fence = getattr(flight, "geofence", None)
    return math.inf if fence is None else float(fence.max[2]) - CEILING_MARGIN


def slot_separation_of(mission: PlanningProblem) -> float:
    """How close two slots of the mission's narrowed formation may come: its
    ``flight.min_separation`` plus :data:`~apf_mav.planner.slots.SLOT_SEPARATION_MARGIN`
    (:data:`~apf_mav.planner.slots.SLOT_SEPARATION` without a flight section)."""
    flight = getattr(mission, "flight", None)
    sep = getattr(flight, "min_separation", None)
    return slots.SLOT_SEPARATION if sep is None else float(sep) + slots.SLOT_SEPARATION_MARGIN


class Planner:
    """The improved-APF leader–follower planner.

    Parameters
    ----------
    config : the ``planner:`` section (method, gains, switches)
    obstacles : the obstacle set
    goal : (3,) the leader's goal
    offsets : (n, 3) slot offsets X_g − X_0 (the leader's row ignored)
    leader : index of the leader

    :meth:`batch` plans several independent formations (one per mission) in one step, each
    drone seeing only its own formation's obstacles and drones: the evaluation runs its
    trials that way.
    """

    def __init__(
        self,
        config: PlannerConfig,
        obstacles: Obstacles,
        goal: Sequence[float] | FloatArray,
        offsets: FloatArray,
        leader: int = 0,
    ) -> None:
        offsets = geometry.check_points(offsets, "offsets")
        n = len(offsets)
        if not 0 <= leader < n:
            raise ValueError(f"leader index {leader} out of range for {n} drones")
        goals = np.broadcast_to(np.asarray(goal, dtype=float).reshape(1, 3), (n, 3))
        self._setup(config, obstacles, goals, offsets, np.full(n, leader, dtype=np.intp))

    def _setup(
        self,
        config: PlannerConfig,
        obstacles: Obstacles,
        goals: FloatArray,
        offsets: FloatArray,
        leader_of: NDArray[np.intp],
        drone_group: NDArray[np.intp] | None = None,
        obstacle_group: NDArray[np.intp] | None = None,
    ) -> None:
        self.config = config
        self.switches: Switches = config.switches()
        self.obstacles = obstacles
        self.drone_group = drone_group
        self.index = PairIndex(obstacles, obstacle_group)
        self.n = len(offsets)
        self.leader_of = leader_of
        self.is_follower = leader_of != np.arange(self.n)
        self.goals = as_kernel_array(np.array(goals, dtype=float))
        self.offsets = as_kernel_array(np.where(self.is_follower[:, None], offsets, 0.0))
        self.tolerance = np.where(self.is_follower, config.slot_tolerance, config.goal_tolerance)
        # narrow_slots, per follower: its leader, its formation's widest horizontal offset and
        # longest offset; the ways narrow_together samples (from the leader, from ahead).
        self._followers = np.flatnonzero(self.is_follower).astype(np.intp)
        self._follower_lead = as_kernel_array(leader_of[self._followers], np.intp)
        own = self.offsets[self._followers]
        widest = np.full(self.n, FORCE_EPS)
        np.maximum.at(widest, self._follower_lead, np.linalg.norm(own[:, :2], axis=1))
        span = np.zeros(self.n)
        np.maximum.at(span, self._follower_lead, np.linalg.norm(own, axis=1))
        self._widest_of = widest[self._follower_lead]
        self._span_of = span[self._follower_lead]
        self._offsets_twice = np.concatenate((own, own))
        self._groups_twice = (
            None if drone_group is None else np.tile(drone_group[self._followers], 2)
        )
        self._relieved = np.arange(2 * len(own)) < len(own)  # ahead: the whole margin
        self._reach_floor = np.where(self.is_follower, config.rho_0, 0.0)
        self._dense_drones = self.n <= 64 and drone_group is None
        self._all_fresh = np.ones(self.n, dtype=bool)
        self._no_floor = np.zeros(self.n)
        self._los_range = guards.LOS_RANGE_RHO0 * config.rho_0
        # The pairs: every obstacle within rho_0 (repulsion) and, for the collision guard,
        # within the keep-out distance plus the tick's longest step (catching up: more than
        # d); every two drones two such steps could bring within the guard's keep-out.
        longest = config.step * (CATCH_UP_MAX if self.switches.follower_catch_up else 1.0)
        guard = config.vehicle_radius + guards.CLEARANCE_MARGIN + longest
        self._pair_reach = max(config.rho_0, guard if self.switches.collision_guard else 0.0)
        self._drone_reach = max(
            config.rho_rep0,
            2.0 * config.vehicle_radius + guards.CLEARANCE_MARGIN + 2.0 * longest,
        )
        self._los_samples = guards.los_samples(config.rho_0)
        self._slant_max = float(obstacles.slant.max()) if len(obstacles) else 1.0
        # How high a climb-over escape may go: ∞ unless from_mission / batch set it.
        self.ceiling = np.full(self.n, np.inf)
        # narrow_together: per leader, the least share its formation may narrow to.
        self.set_slot_separation(np.full(self.n, slots.SLOT_SEPARATION))
        # Walls: obstacles joined by gaps narrower than a drone with rho_0/2 either side.
        self._walls = (
            geometry.walls(obstacles, 2.0 * config.vehicle_radius + config.rho_0, obstacle_group)
            if self.switches.climb_over
            else None
        )

    @classmethod
    def from_mission(cls, mission: PlanningProblem, method: Method | None = None) -> Planner:
        """The planner of a mission, planned with ``method`` if given."""
        planner = cls(
            mission.planner.for_method(method),
            Obstacles.from_specs(mission.obstacles),
            mission.goal_array,
            mission.slot_offsets,
            mission.leader_index,
        )
        planner.ceiling[:] = ceiling_of(mission)
        planner.set_slot_separation(np.full(planner.n, slot_separation_of(mission)))
        return planner

    @classmethod
    def batch(cls, missions: Sequence[PlanningProblem], method: Method | None = None) -> Planner:
        """One planner for several independent missions sharing one planner configuration.

        Drones are numbered mission after mission; :attr:`drone_group` gives each drone's
        mission. The configuration is the first mission's (with ``method``).
        """
        if not missions:
            raise ValueError("batch needs at least one mission")
        config = missions[0].planner.for_method(method)
        goals: list[FloatArray] = []
        offsets: list[FloatArray] = []
        leader_of: list[NDArray[np.intp]] = []
        dgroup: list[NDArray[np.intp]] = []
        ogroup: list[NDArray[np.intp]] = []
        specs: list[Any] = []
        base = 0
        for g, m in enumerate(missions):
            k = len(m.slot_offsets)
            goals.append(np.broadcast_to(m.goal_array, (k, 3)))
            offsets.append(m.slot_offsets)
            leader_of.append(np.full(k, base + m.leader_index, dtype=np.intp))
            dgroup.append(np.full(k, g, dtype=np.intp))
            specs.extend(m.obstacles)
            ogroup.append(np.full(len(m.obstacles), g, dtype=np.intp))
            base += k
        planner = cls.__new__(cls)
        ceilings = np.concatenate([np.full(len(m.slot_offsets), ceiling_of(m)) for m in missions])
        planner._setup(
            config,
            Obstacles.from_specs(specs),
            np.concatenate(goals),
            np.concatenate(offsets),
            np.concatenate(leader_of),
            np.concatenate(dgroup),
            np.concatenate(ogroup),
        )
        planner.ceiling = ceilings
        planner.set_slot_separation(
            np.concatenate(
                [np.full(len(m.slot_offsets), slot_separation_of(m)) for m in missions]
            )
        )
        return planner

    def set_slot_separation(self, separation: FloatArray) -> None:
        """How close (m, per drone: its formation's) two slots of a narrowed formation may
        come (``narrow_together``); sets each leader's least share."""
        if self.switches.narrow_slots and self.switches.narrow_together:
            self._slot_floor = slots.floor_scales(
                self.offsets, self.leader_of, self.is_follower, separation
            )
        else:
            self._slot_floor = np.ones(self.n)

    def initial_state(self) -> PlannerState:
        return PlannerState.initial(self.n)

    def targets_for(self, positions: FloatArray) -> FloatArray:
        """Goal for leaders, leader + offset for every follower. (n, 3)."""
        return formation.targets(positions, self.goals, self.offsets, self.leader_of)

    # ------------------------------------------------------------------------------------
    def step(self, fleet: FleetState, state: PlannerState) -> tuple[Commands, PlannerState]:
        cfg, sw = self.config, self.switches
        X = as_kernel_array(fleet.positions)
        n = self.n
        if X.shape != (n, 3):
            raise ValueError(f"positions must have shape ({n}, 3), got {X.shape}")
        explicit = fleet.targets is not None
        slot_scale: FloatArray | None = None
        offsets = self.offsets
        if fleet.targets is not None:
            T = as_kernel_array(geometry.check_points(fleet.targets, "targets"))
            if T.shape != (n, 3):
                raise ValueError(f"targets must have shape ({n}, 3), got {T.shape}")
            follower = np.zeros(n, dtype=bool)
            tol = np.full(n, cfg.goal_tolerance)
        else:
            T = np.empty((n, 3))  # _fields makes the targets from the offsets
            follower = self.is_follower
            tol = self.tolerance
            if sw.narrow_slots:
                offsets, slot_scale = self._slot_offsets(X, state)
        fresh = self._all_fresh if fleet.fresh is None else as_kernel_array(fleet.fresh, np.bool_)
        if fresh.shape != (n,):
            raise ValueError(f"fresh must have shape ({n},), got {fresh.shape}")
        events: list[Event] = []

        # --- the fields: attraction, obstacle repulsion per (drone, obstacle) pair, and
        # inter-drone repulsion (every pair of a small fleet, else the pruned pairs) --------
        obs = self.obstacles
        pi, pj = self.index.pairs(X, self._pair_reach, self.drone_group)
        di = dk = _NO_PAIRS
        if not self._dense_drones:
            di, dk = geometry.drone_pairs(X, self._drone_reach, self.drone_group)
        floor = self._reach_floor if sw.follower_reach_floor and not explicit else self._no_floor
        # The kernels write into arrays given them (see apf_mav.core.jit).
        pairs = len(pi)
        rho_g, u_all, n_active = np.empty(n), np.empty(n), np.empty(n)
        f_att, f_obs_plain, f_rep = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
        rho, active, f_pair0 = np.empty(pairs), np.empty(pairs, np.bool_), np.empty((pairs, 3))
        dist = np.empty((n, n)) if self._dense_drones else _NO_SEPARATIONS
        near = _fields(
            X, explicit, self.goals, offsets, self.leader_of,
            obs.center, obs.rim, obs.slope, obs.height,
            pi, pj, di, dk, floor,
            cfg.k_att, cfg.k_obs, cfg.rho_0, cfg.reach_exponent, sw.improved_repulsion,
            sw.cap_repulsion, cfg.reach_cap if sw.bounded_reach else -1.0, cfg.k_rep,
            cfg.rho_rep0, self._dense_drones,
            T, rho_g, f_att, rho, f_pair0, active, f_obs_plain, n_active, f_rep, dist, u_all,
        )  # fmt: skip

        # --- memory: distance flown on fresh samples --------------------------------------
        new = state.successor()
        new.step = state.step + 1
        progress = sw.progress_detector
        new.travelled, flown, due = np.empty(n), np.empty(n), np.empty(n, np.bool_)
        escaping, any_due = _flown(
            X, state.positions, fresh, state.travelled, state.escape, state.escape_flown,
            state.crumbs.due, state.step == 0, progress, new.travelled, flown, due,
        )  # fmt: skip
        if escaping:
            new.escape_flown = flown
            new._owned.add("escape_flown")
        # With no obstacle within rho_0 of any drone (and no escape under way) the step is
        # attraction and inter-drone repulsion only: no detector, escape or line of sight.
        # An escape under way is always carried on (and ended) here, even with no pair left.
        has_pairs = near or escaping
        dropped = None
        if progress and any_due:
            spacing = cfg.trap_window / (minima.Breadcrumbs.SLOTS - 1)
            new.crumbs = state.crumbs.dropped(X, new.travelled, due, spacing)
            new._owned.add("crumbs")
            dropped = due

        f_obs: FloatArray | None = None
        if sw.escapes and has_pairs:
            tick = Tick(
                positions=X,
                targets=T,
                rho=rho,
                pi=pi,
                pj=pj,
                active=active,
                n_active=n_active,
                potential=u_all,
                goal_distance=rho_g,
                fresh=fresh,
                away=rho_g > tol,
                follower=follower,
                dropped=dropped,
            )
            # With no escape under way none ends, and with none started either no pair's
            # force is rotated or weighted.
            if escaping:
                escapes.end_escapes(new, tick, f_obs_plain, cfg, sw, events)
            started = escapes.detect(
                new, state, tick, cfg, sw, obs, events, self.ceiling, self._walls
            )
            if escaping or started:
                f_obs = escapes.apply_pair_escapes(new, tick, f_pair0, obs)
        if f_obs is None:
            f_obs = f_obs_plain
        # Climbing: straight up, at least as fast as the obstacles push it sideways. Along a
        # boundary (tangent): its tangent, as fast as the attraction pulls it horizontally.
        # Where the obstacles hold a drone back from its target near it (and, for a
        # follower, its leader has arrived: its slot moves with the leader and may skim an
        # obstacle the leader passes), its line of sight is worth a look.
        look = sw.goal_line_of_sight and has_pairs
        # Then each drone's direction and step length (:func:`_directions`): out of its
        # slot, in the open (follower_catch_up) and past one obstacle
        # (catch_up_past_obstacles), a follower steps up to CATCH_UP_MAX × d, as in flight
        # it flies up to max_speed (2 × cruise_speed by default) to catch up.
        f_all, near_target = np.empty((n, 3)), np.empty(n, np.bool_)
        direction, step_length = np.empty((n, 3)), np.empty(n)
        catch_up = sw.follower_catch_up and not explicit
        sighted = _total(
            f_att, f_obs, f_rep, f_obs_plain, new.escape, new.escape_sign, rho, pi, active,
            0.5 * cfg.rho_0, rho_g, n_active, follower, self.leader_of, cfg.goal_tolerance,
            self._los_range if look else -1.0, cfg.step, cfg.slot_tolerance, catch_up,
            sw.catch_up_past_obstacles, f_all, near_target, direction, step_length,
        )  # fmt: skip
        if sighted:
            clear = guards.line_of_sight(
                X,
                T,
                near_target,
                config=cfg,
                obstacles=obs,
                index=self.index,
                drone_group=self.drone_group,
                samples=self._los_samples,
                slant_max=self._slant_max,
            )
            if clear is not None:
                f_all[clear] = f_att[clear] + f_rep[clear]
                escapes.stop_escapes(new, clear, "line of sight to target", events)
                _directions(
                    f_all, f_att, rho_g, n_active, follower, new.escape, cfg.step,
                    cfg.slot_tolerance, catch_up, sw.catch_up_past_obstacles, direction,
                    step_length,
                )  # fmt: skip
        if sw.collision_guard:
            direction = guards.collision_guard(
                X,
                direction,
                step_length,
                rho,
                pi,
                pj,
                dist,
                di,
                dk,
                config=cfg,
                obstacles=obs,
                capped=sw.cap_repulsion,
            )

        if fleet.fresh is None:
            # Copies: the commands must not share memory with the planner's state.
            new.potential, new.positions, new.goal_distance = u_all.copy(), X.copy(), rho_g.copy()
            new.targets = T.copy()
        else:
            new.potential = np.where(fresh, u_all, state.potential)
            new.positions = np.where(fresh[:, None], X, state.positions)
            new.goal_distance = np.where(fresh, rho_g, state.goal_distance)
            new.targets = np.where(fresh[:, None], T, state.targets)
        commands = Commands(
            direction=direction,
            step_length=step_length,
            force=f_all,
            potential=u_all,
            targets=T,
            goal_distance=rho_g,
            escape=new.escape.copy(),
            events=tuple(events),
        )
        if slot_scale is not None:
            new.slot_scale = slot_scale
        new._owned.clear()
        return commands, new

    def slot_offsets(self, X: FloatArray, state: PlannerState) -> FloatArray:
        """Each drone's slot offset the next :meth:`step` from ``state`` at positions ``X``
        will use (only the leaders' positions matter): the mission's, or narrowed
        (``narrow_slots``)."""
        if not self.switches.narrow_slots:
            return self.offsets
        return self._slot_offsets(as_kernel_array(geometry.check_points(X)), state)[0]

    def _slot_offsets(self, X: FloatArray, state: PlannerState) -> tuple[FloatArray, FloatArray]:
        """``narrow_slots``: each follower's offset this step, its horizontal part pulled in
        as far as the way to it needs (``narrow_together``: the share its formation shares,
        see :class:`~apf_mav.planner.config.PlannerConfig`), and that share of it (the next
        state's ``slot_scale``; 1 for leaders)."""
        cfg, idx, lead = self.config, self._followers, self._follower_lead
        if not len(idx):
            return self.offsets.copy(), np.ones(self.n)
        if self.switches.narrow_together:
            # The ways from the leader now and one formation length ahead, in one call.
            ways = np.empty((2 * len(idx), 3))
            slots.look_ahead(X, as_kernel_array(state.positions), lead, self._widest_of,
                             0.5 * cfg.step, ways)  # fmt: skip
            return slots.together(
                ways, self._offsets_twice, X, self.goals, self.offsets, idx, lead,
                as_kernel_array(state.slot_scale),
                self._slot_floor, self._widest_of, self._span_of, step=cfg.step,
                rho_0=cfg.rho_0, obstacles=self.obstacles, index=self.index,
                groups=self._groups_twice, slant_max=self._slant_max, relieved=self._relieved,
            )  # fmt: skip
        offsets = self.offsets[idx]
        clear = slots.clear_scales(
            X[lead],
            offsets,
            rho_0=cfg.rho_0,
            obstacles=self.obstacles,
            index=self.index,
            groups=None if self.drone_group is None else self.drone_group[idx],
            slant_max=self._slant_max,
        )
        # Pulled in at once, let out by one planner step a tick; in full near the goal.
        length = np.maximum(np.linalg.norm(offsets[:, :2], axis=1), FORCE_EPS)
        widest = np.minimum(state.slot_scale[idx] + cfg.step / length, 1.0)
        home = np.linalg.norm(X[lead] - self.goals[lead], axis=1) <= (
            slots.SLOT_FULL_WITHIN * self._span_of
        )
        scale = np.where(home, widest, np.minimum(clear, widest))
        scales = np.ones(self.n)
        scales[idx] = scale
        out = self.offsets.copy()
        out[idx] = slots.narrowed(offsets, scale)
        return out, scales


@kernel(
    "void(float64[:, ::1], float64[:, ::1], float64[::1], float64[::1], boolean[::1],"
    " intp[::1], float64, float64, boolean, boolean, float64[:, ::1], float64[::1])"
)
def _directions(
    force: FloatArray, f_att: FloatArray, rho_g: FloatArray, n_active: FloatArray,
    follower: NDArray[np.bool_], escape: NDArray[np.intp], step: float,
    slot_tolerance: float, catch_up: bool, past_obstacles: bool, direction: FloatArray,
    length: FloatArray,
) -> None:  # fmt: skip
    """Writes each drone's unit ``direction`` (n, 3) along its force (0 where the force is
    shorter than FORCE_EPS: it holds) and its step ``length``: d, less at the target, and
    for a follower out of its slot up to CATCH_UP_MAX × d (``catch_up``) with no obstacle
    within ρ_0, or one (``past_obstacles``) when not escaping (``escape``) and the move
    brings it nearer its slot; between two or more (a gap, a trap) it keeps to d."""
    for i in range(len(force)):
        f0, f1, f2 = force[i, 0], force[i, 1], force[i, 2]
        norm = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        direction[i, 0] = direction[i, 1] = direction[i, 2] = 0.0
        if norm > FORCE_EPS:
            direction[i, 0], direction[i, 1], direction[i, 2] = f0 / norm, f1 / norm, f2 / norm
        length[i] = min(step, rho_g[i])
        if not (catch_up and follower[i]):
            continue
        catch = n_active[i] == 0
        if past_obstacles and not catch and n_active[i] == 1 and escape[i] == minima.NONE:
            catch = f0 * f_att[i, 0] + f1 * f_att[i, 1] + f2 * f_att[i, 2] > 0
        if catch:
            behind = min(max(1.0 + (rho_g[i] - slot_tolerance) / CATCH_UP_SPAN, 1.0), CATCH_UP_MAX)
            length[i] = min(step * behind, rho_g[i])


@kernel(
    "boolean(float64[:, ::1], boolean, float64[:, ::1], float64[:, ::1], intp[::1],"
    " float64[:, ::1], float64[::1], float64[::1], float64[::1], intp[::1], intp[::1],"
    " intp[::1], intp[::1], float64[::1], float64, float64, float64, float64, boolean,"
    " boolean, float64, float64, float64, boolean, float64[:, ::1], float64[::1],"
    " float64[:, ::1], float64[::1], float64[:, ::1], boolean[::1], float64[:, ::1],"
    " float64[::1], float64[:, ::1], float64[:, ::1], float64[::1])"
)
def _fields(
    X: FloatArray, explicit: bool, goals: FloatArray, offsets: FloatArray,
    leader_of: NDArray[np.intp], center: FloatArray, rim: FloatArray, slope: FloatArray,
    height: FloatArray, pi: NDArray[np.intp], pj: NDArray[np.intp], di: NDArray[np.intp],
    dk: NDArray[np.intp], floor: FloatArray, k_att: float, k_obs: float, rho_0: float,
    reach_exponent: float, improved: bool, cap: bool, reach_cap: float, k_rep: float,
    rho_rep0: float, dense_drones: bool, T: FloatArray, rho_g: FloatArray, f_att: FloatArray,
    rho: FloatArray, force: FloatArray, active: NDArray[np.bool_], f_obs: FloatArray,
    count: FloatArray, f_rep: FloatArray, dist: FloatArray, u_all: FloatArray,
) -> bool:  # fmt: skip
    """One step's fields in one call, written into the arrays given: the targets ``T``
    (read where ``explicit``, else written: goals for leaders and leader + offset for
    followers); ρ_g and F_att; ρ_obs, the per-pair force and activity of the (drone ``pi``,
    obstacle ``pj``) pairs and per drone their summed force and active ``count``
    (:func:`~apf_mav.core.fields.obstacle_repulsion`, ``floor`` its reach floor, 0 binds
    nowhere; ``reach_cap`` < 0: none); F_rep over every drone pair (``dense_drones``,
    with their distances ``dist`` (n, n), inf on the diagonal; else 0 × 0) or over ``di``,
    ``dk``; U_all. Returns whether any pair is within ρ_0."""
    if not explicit:
        jit.put_rows(T, formation._targets(X, goals, offsets, leader_of))
    goal_distance, grad_g, u_att, attraction = fields._goal_fields(X, T, k_att)
    jit.put_values(rho_g, goal_distance)
    jit.put_rows(f_att, attraction)
    rho_obs, grad = geometry._paper_pairs(X, center, rim, slope, height, pi, pj, cap)
    jit.put_values(rho, rho_obs)
    _, pair_force, within, u_obs, summed, within_count = fields._repulsion(
        rho_obs, grad, pi, goal_distance, grad_g, floor, k_obs, rho_0, reach_exponent,
        improved, reach_cap,
    )  # fmt: skip
    jit.put_rows(force, pair_force)
    jit.put_flags(active, within)
    jit.put_rows(f_obs, summed)
    jit.put_values(count, within_count)
    if dense_drones:
        u_rep, repulsion, separation = fields._drone_repulsion_dense(X, k_rep, rho_rep0)
        jit.put_rows(dist, separation)
    else:
        u_rep, repulsion = fields._drone_repulsion_pairs(X, di, dk, k_rep, rho_rep0)
    jit.put_rows(f_rep, repulsion)
    for i in range(len(u_all)):
        u_all[i] = u_att[i] + u_obs[i] + u_rep[i]
    return bool(within.any())


@kernel(
    "boolean(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], intp[::1],"
    " float64[::1], float64[::1], intp[::1], boolean[::1], float64, float64[::1],"
    " float64[::1], boolean[::1], intp[::1], float64, float64, float64, float64, boolean,"
    " boolean, float64[:, ::1], boolean[::1], float64[:, ::1], float64[::1])"
)
def _total(
    f_att: FloatArray, f_obs: FloatArray, f_rep: FloatArray, f_plain: FloatArray,
    escape: NDArray[np.intp], sign: FloatArray, rho: FloatArray, pi: NDArray[np.intp],
    active: NDArray[np.bool_], keep: float, rho_g: FloatArray, n_active: FloatArray,
    follower: NDArray[np.bool_], leader_of: NDArray[np.intp], goal_tolerance: float,
    los_range: float, step: float, slot_tolerance: float, catch_up: bool,
    past_obstacles: bool, f_all: FloatArray, near: NDArray[np.bool_], direction: FloatArray,
    length: FloatArray,
) -> bool:  # fmt: skip
    """Writes ``f_all``: F_all = F_att + F_obs + F_rep (F_obs after the pair escapes), but
    for a climbing drone (its plain obstacle force ``f_plain`` sideways, up by |F_att| +
    that) and one following a boundary (:func:`~apf_mav.core.minima.tangent_at` held
    ``keep`` off its nearest active obstacle, × |F_att| horizontally, F_att's vertical part
    kept); then into ``near`` the drones whose line of sight to their target is worth a
    look (:func:`~apf_mav.planner.guards.line_of_sight`): within ``los_range`` (< 0: none)
    of it, with an obstacle within ρ_0, held back by the obstacles (F_obs · F_att < 0) and,
    a follower, with its leader arrived. Returns whether there is one. Last, each drone's
    ``direction`` and step ``length`` along F_all (:func:`_directions`, one call less a
    step: the step calls it again only where a line of sight changed F_all)."""
    n = len(f_att)
    gap = np.full(n, np.inf)
    for p in range(len(pi)):
        if active[p]:
            gap[pi[p]] = min(gap[pi[p]], rho[p])
    for i in range(n):
        for c in range(3):
            f_all[i, c] = f_att[i, c] + f_obs[i, c] + f_rep[i, c]
        if escape[i] == minima.CLIMB:
            s0, s1 = f_plain[i, 0], f_plain[i, 1]
            a0, a1, a2 = f_att[i, 0], f_att[i, 1], f_att[i, 2]
            lift = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2) + math.sqrt(s0 * s0 + s1 * s1)
            f_all[i, 0], f_all[i, 1] = s0 + f_rep[i, 0], s1 + f_rep[i, 1]
            f_all[i, 2] = lift + f_rep[i, 2]
        elif escape[i] == minima.TANGENT:
            t0, t1 = minima.tangent_at(f_plain[i, 0], f_plain[i, 1], sign[i], gap[i], keep)
            a0, a1 = f_att[i, 0], f_att[i, 1]
            mag = math.sqrt(a0 * a0 + a1 * a1)
            f_all[i, 0] = mag * t0 + f_rep[i, 0]
            f_all[i, 1] = mag * t1 + f_rep[i, 1]
            f_all[i, 2] = f_rep[i, 2] + f_att[i, 2]
    _directions(
        f_all, f_att, rho_g, n_active, follower, escape, step, slot_tolerance, catch_up,
        past_obstacles, direction, length,
    )  # fmt: skip
    near.fill(False)
    sighted = False
    if los_range < 0.0:
        return False
    for i in range(n):
        push = f_obs[i, 0] * f_att[i, 0] + f_obs[i, 1] * f_att[i, 1] + f_obs[i, 2] * f_att[i, 2]
        held = push < 0 and (not follower[i] or rho_g[leader_of[i]] <= goal_tolerance)
        near[i] = held and rho_g[i] <= los_range and n_active[i] > 0
        sighted = sighted or near[i]
    return sighted


@kernel(
    "UniTuple(boolean, 2)(float64[:, ::1], float64[:, ::1], boolean[::1], float64[::1],"
    " intp[::1], float64[::1], float64[::1], boolean, boolean, float64[::1], float64[::1],"
    " boolean[::1])"
)
def _flown(
    X: FloatArray, previous: FloatArray, fresh: NDArray[np.bool_], travelled: FloatArray,
    escape: NDArray[np.intp], escape_flown: FloatArray, crumb_due: FloatArray, first: bool,
    progress: bool, out: FloatArray, flown: FloatArray, due: NDArray[np.bool_],
) -> tuple[bool, bool]:  # fmt: skip
    """The memory's distances, written into ``out`` and ``flown``: each drone's metres
    flown (``travelled``) and metres flown in its escape (``escape_flown``), with this
    step's move (a fresh sample's distance from the last one; nothing on the ``first`` step
    or for a drone not seen yet, whose ``previous`` is nan); and (``progress``) the fresh
    drones ``due`` a breadcrumb. Returns whether any drone escapes and whether any is due."""
    jit.put_values(out, travelled)
    jit.put_values(flown, escape_flown)
    due.fill(False)
    escaping = any_due = False
    for i in range(len(X)):
        moved = 0.0
        if not first and fresh[i] and not np.isnan(previous[i, 0]):
            d0 = X[i, 0] - previous[i, 0]
            d1 = X[i, 1] - previous[i, 1]
            d2 = X[i, 2] - previous[i, 2]
            moved = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        out[i] += moved
        if escape[i] != minima.NONE:
            escaping = True
            flown[i] += moved
        if progress and fresh[i] and out[i] >= crumb_due[i]:
            due[i] = True
            any_due = True
    return escaping, any_due
