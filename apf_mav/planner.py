"""One planner step for the whole fleet, shared by the offline simulator and the flight.

``Planner.step(fleet, state) -> (Commands, state')`` is pure: positions in, motion
directions out, with the planner's memory (previous potentials, breadcrumbs, escapes) an
explicit :class:`PlannerState` that is copied, never mutated, so a step is reproducible and
replayable. Everything is in the world frame (ENU metres).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from apf_mav import fields, formation, geometry, minima
from apf_mav.config import Method, PlannerConfig, Switches
from apf_mav.geometry import FloatArray, Obstacles, PairIndex

if TYPE_CHECKING:
    from apf_mav.mission import Mission

BoolArray = NDArray[np.bool_]

#: Forces shorter than this give no direction (the drone holds).
FORCE_EPS = 1e-12

#: The line-of-sight fix looks this many ρ_0 around the target.
LOS_RANGE_RHO0 = 3.0

#: A line of sight is clear at this many rho_0 from every obstacle (or as close as its
#: target is).
LOS_COMFORT_RHO0 = 0.5

#: Sample spacing along a line of sight (m) and the clearance a sample may hide between two.
LOS_SPACING = 0.5
LOS_SPACING_DIP = LOS_SPACING**2 / 4.0

#: Rounds of projections the collision guard makes to meet several constraints at once.
GUARD_PASSES = 8

#: Safety margin over ``vehicle_radius`` kept by the collision guard and required along a
#: line of sight (metres).
CLEARANCE_MARGIN = 0.02

#: A follower's tangent escape may end on a clear way alone after this many escape
#: distances (its target moves, so "closer than where it was trapped" may never come).
FOLLOWER_ESCAPE_SPAN = 4.0

#: A tangent escape gives up after this many escape distances (and the next one flips side).
TANGENT_LIMIT = 25.0


@dataclass(frozen=True, slots=True)
class FleetState:
    """What the planner sees at one tick.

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
    kind: str  # "trapped" | "escape_start" | "escape_end"
    detail: str


ESCAPE_FIELDS = (
    "escape",
    "escape_flown",
    "escape_obstacle",
    "escape_sign",
    "escape_goal_distance",
    "escape_gave_up",
)


@dataclass(slots=True)
class PlannerState:
    """The planner's memory. Treat as immutable: :meth:`Planner.step` returns a new one."""

    step: int
    potential: FloatArray  # (n,) U_all at the last fresh sample (inf before the first)
    positions: FloatArray  # (n, 3) last fresh positions (nan before the first)
    goal_distance: FloatArray  # (n,) ρ_g at the last fresh sample
    travelled: FloatArray  # (n,) metres flown (fresh samples)
    crumbs: minima.Breadcrumbs
    escape: NDArray[np.intp]  # (n,) minima.NONE / TYPE1 / TYPE2 / TANGENT
    escape_flown: FloatArray  # (n,) metres flown in the current escape
    escape_obstacle: NDArray[np.intp]  # (n,) the Type 1 obstacle
    escape_sign: FloatArray  # (n,) ±1, the side
    escape_goal_distance: FloatArray  # (n,) ρ_g where the drone was trapped
    escape_gave_up: BoolArray  # (n,) last tangent escape hit its limit: flip side next time
    # Copy-on-write bookkeeping of :meth:`successor`: the arrays this state may write.
    _owned: set[str] = field(default_factory=set, repr=False, compare=False)

    @classmethod
    def initial(cls, n: int) -> PlannerState:
        return cls(
            step=0,
            potential=np.full(n, np.inf),  # |ΔU| = ∞ on the first sample
            positions=np.full((n, 3), np.nan),
            goal_distance=np.full(n, np.inf),
            travelled=np.zeros(n),
            crumbs=minima.Breadcrumbs(n),
            escape=np.zeros(n, dtype=np.intp),
            escape_flown=np.zeros(n),
            escape_obstacle=np.full(n, -1, dtype=np.intp),
            escape_sign=np.ones(n),
            escape_goal_distance=np.zeros(n),
            escape_gave_up=np.zeros(n, dtype=bool),
        )

    def successor(self) -> PlannerState:
        """A new state sharing this one's arrays; call :meth:`own` before writing one."""
        return replace(self, _owned=set())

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


@dataclass(frozen=True, slots=True)
class Commands:
    """The planner's output for one tick.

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
        self.goals = np.array(goals, dtype=float)
        self.offsets = np.where(self.is_follower[:, None], offsets, 0.0)
        self.tolerance = np.where(self.is_follower, config.slot_tolerance, config.goal_tolerance)
        self._reach_floor = np.where(self.is_follower, config.rho_0, 0.0)
        self._dense_drones = self.n <= 64 and drone_group is None
        self._all_fresh = np.ones(self.n, dtype=bool)
        self._no_repulsion = fields.Repulsion(np.zeros(0), np.zeros((0, 3)), np.zeros(0, bool))
        self._los_range = LOS_RANGE_RHO0 * config.rho_0
        self._los_samples = np.linspace(0.0, 1.0, int(np.ceil(self._los_range / LOS_SPACING)) + 1)
        self._slant_max = float(obstacles.slant.max()) if len(obstacles) else 1.0

    @classmethod
    def from_mission(cls, mission: Mission, method: Method | None = None) -> Planner:
        return cls(
            _config(mission, method),
            Obstacles.from_specs(mission.obstacles),
            mission.goal_array,
            mission.slot_offsets,
            mission.leader_index,
        )

    @classmethod
    def batch(cls, missions: Sequence[Mission], method: Method | None = None) -> Planner:
        """One planner for several independent missions sharing one planner configuration.

        Drones are numbered mission after mission; :attr:`drone_group` gives each drone's
        mission. The configuration is the first mission's (with ``method``).
        """
        if not missions:
            raise ValueError("batch needs at least one mission")
        config = _config(missions[0], method)
        goals: list[FloatArray] = []
        offsets: list[FloatArray] = []
        leader_of: list[NDArray[np.intp]] = []
        dgroup: list[NDArray[np.intp]] = []
        ogroup: list[NDArray[np.intp]] = []
        specs: list[Any] = []
        base = 0
        for g, m in enumerate(missions):
            k = len(m.vehicles)
            goals.append(np.broadcast_to(m.goal_array, (k, 3)))
            offsets.append(m.slot_offsets)
            leader_of.append(np.full(k, base + m.leader_index, dtype=np.intp))
            dgroup.append(np.full(k, g, dtype=np.intp))
            specs.extend(m.obstacles)
            ogroup.append(np.full(len(m.obstacles), g, dtype=np.intp))
            base += k
        planner = cls.__new__(cls)
        planner._setup(
            config,
            Obstacles.from_specs(specs),
            np.concatenate(goals),
            np.concatenate(offsets),
            np.concatenate(leader_of),
            np.concatenate(dgroup),
            np.concatenate(ogroup),
        )
        return planner

    def initial_state(self) -> PlannerState:
        return PlannerState.initial(self.n)

    def targets_for(self, positions: FloatArray) -> FloatArray:
        """Goal for leaders, leader + offset for every follower. (n, 3)."""
        return formation.targets(positions, self.goals, self.offsets, self.leader_of)

    # ------------------------------------------------------------------------------------
    def step(self, fleet: FleetState, state: PlannerState) -> tuple[Commands, PlannerState]:
        cfg, sw = self.config, self.switches
        X = fleet.positions
        n = self.n
        if X.shape != (n, 3):
            raise ValueError(f"positions must have shape ({n}, 3), got {X.shape}")
        explicit = fleet.targets is not None
        if fleet.targets is not None:
            T = geometry.check_points(fleet.targets, "targets")
            follower = np.zeros(n, dtype=bool)
            tol = np.full(n, cfg.goal_tolerance)
        else:
            T = self.targets_for(X)
            follower = self.is_follower
            tol = self.tolerance
        fresh = self._all_fresh if fleet.fresh is None else fleet.fresh
        events: list[Event] = []

        rho_g, grad_g = fields.goal_terms(X, T)
        u_att, f_att = fields.attraction(X, T, cfg.k_att)

        # --- obstacle repulsion, per (drone, obstacle) pair ------------------------------
        obs = self.obstacles
        pi, pj = self.index.pairs(X, cfg.rho_0, self.drone_group)
        rho, grad = geometry.paper_distance(X, obs, pi, pj, cap=sw.cap_repulsion)
        # With no obstacle within rho_0 of any drone (and no escape under way) the step is
        # attraction and inter-drone repulsion only: skip the obstacle machinery.
        # An escape under way is always carried on (and ended) here, even with no pair left.
        has_pairs = bool((state.escape != minima.NONE).any()) or (
            len(pi) > 0 and float(rho.min()) <= cfg.rho_0
        )
        dense_m = len(obs) if self.index.dense and has_pairs else None
        floor = self._reach_floor if sw.follower_reach_floor and not explicit else None
        rep = (
            self._no_repulsion
            if not has_pairs
            else fields.obstacle_repulsion(
                rho,
                grad,
                pi,
                rho_g,
                grad_g,
                k_obs=cfg.k_obs,
                rho_0=cfg.rho_0,
                reach_exponent=cfg.reach_exponent,
                improved=sw.improved_repulsion,
                rho_g_floor=floor,
            )
        )
        if has_pairs:
            u_obs = fields.sum_pairs(rep.potential, pi, n, dense_m)
            n_active = fields.sum_pairs(rep.active.astype(float), pi, n, dense_m)
            f_obs_plain = fields.sum_pairs(rep.force, pi, n, dense_m)
        else:
            u_obs, n_active, f_obs_plain = np.zeros(n), np.zeros(n), np.zeros((n, 3))

        # --- inter-drone repulsion --------------------------------------------------------
        sep: FloatArray | None = None
        di = dk = np.zeros(0, dtype=np.intp)
        if self._dense_drones:
            u_rep, f_rep, sep = fields.drone_repulsion_dense(
                X, k_rep=cfg.k_rep, rho_rep0=cfg.rho_rep0
            )
        else:
            reach = max(cfg.rho_rep0, 2.0 * cfg.vehicle_radius + 2.0 * cfg.step)
            di, dk = geometry.drone_pairs(X, reach, self.drone_group)
            u_rep, f_rep = fields.drone_repulsion(X, di, dk, k_rep=cfg.k_rep, rho_rep0=cfg.rho_rep0)
        u_all = u_att + u_obs + u_rep

        # --- memory: distance flown on fresh samples --------------------------------------
        new = state.successor()
        new.step = state.step + 1
        if state.step == 0:
            moved = np.zeros(n)
        else:
            # A drone not seen yet has nan positions: it has flown nothing so far.
            unseen = np.isnan(state.positions[:, 0])
            if unseen.any():
                prev = np.where(unseen[:, None], X, state.positions)
            else:
                prev = state.positions
            step_len = np.sqrt(np.einsum("ij,ij->i", X - prev, X - prev))
            moved = step_len if fleet.fresh is None else np.where(fresh, step_len, 0.0)
        new.travelled = state.travelled + moved
        escaping = new.escape != minima.NONE
        if escaping.any():
            new.escape_flown = new.escape_flown + np.where(escaping, moved, 0.0)
            new._owned.add("escape_flown")
        dropped = None
        if sw.progress_detector:
            due = fresh & (new.travelled >= new.crumbs.due)
            if due.any():
                new.own("crumbs")
                spacing = cfg.trap_window / (minima.Breadcrumbs.SLOTS - 1)
                dropped = new.crumbs.drop(X, new.travelled, due, spacing)
        away = rho_g > tol

        f_pair = rep.force
        if sw.escapes and has_pairs:
            self._end_escapes(new, X, T, rho_g, f_obs_plain, n_active, away, follower, events)
            self._detect(
                new,
                state,
                X,
                T,
                rho,
                pi,
                pj,
                rep.active,
                n_active,
                u_all,
                rho_g,
                fresh,
                away,
                follower,
                dropped,
                events,
            )
            f_pair = self._apply_pair_escapes(new, X, rho, pi, pj, rep)
        changed = f_pair is not rep.force
        f_obs = fields.sum_pairs(f_pair, pi, n, dense_m) if changed else f_obs_plain
        f_all = f_att + f_obs + f_rep

        tangent = new.escape == minima.TANGENT
        if tangent.any():
            idx = np.flatnonzero(tangent)
            gap = self._nearest_gap(rho, pi, rep.active, n)[idx]
            along = minima.tangent_direction(
                f_obs_plain[idx], new.escape_sign[idx], gap, 0.5 * cfg.rho_0
            )
            mag = np.linalg.norm(f_att[idx, :2], axis=1)
            f_all[idx] = mag[:, None] * along + f_rep[idx]
            f_all[idx, 2] += f_att[idx, 2]

        if sw.goal_line_of_sight and has_pairs and rho_g.min() <= self._los_range:
            # Only where the obstacles hold the drone back from its target.
            held = np.einsum("ij,ij->i", f_obs, f_att) < 0
            if follower.any():
                # A follower's slot moves with its leader and may skim an obstacle the leader
                # passes: its way in is only taken once the leader has arrived.
                arrived = rho_g[self.leader_of] <= cfg.goal_tolerance
                held &= ~follower | arrived
            clear = self._line_of_sight(X, T, rho_g, n_active, held)
            if clear is not None:
                f_all[clear] = f_att[clear] + f_rep[clear]
                self._stop_escapes(new, clear, "line of sight to target", events)

        norm = np.sqrt(np.einsum("ij,ij->i", f_all, f_all))
        moving = norm > FORCE_EPS
        direction = f_all / np.where(moving, norm, 1.0)[:, None]
        direction[~moving] = 0.0
        step_length = np.minimum(cfg.step, rho_g)
        if sw.collision_guard:
            direction = self._guard(X, direction, step_length, rho, pi, pj, sep, di, dk)

        if fleet.fresh is None:
            # Copies: the commands must not share memory with the planner's state.
            new.potential, new.positions, new.goal_distance = u_all.copy(), X.copy(), rho_g.copy()
        else:
            new.potential = np.where(fresh, u_all, state.potential)
            new.positions = np.where(fresh[:, None], X, state.positions)
            new.goal_distance = np.where(fresh, rho_g, state.goal_distance)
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
        new._owned.clear()
        return commands, new

    # --- local minima ----------------------------------------------------------------------
    def _detect(
        self,
        new: PlannerState,
        old: PlannerState,
        X: FloatArray,
        T: FloatArray,
        rho: FloatArray,
        pi: NDArray[np.intp],
        pj: NDArray[np.intp],
        active: BoolArray,
        n_active: FloatArray,
        u_all: FloatArray,
        rho_g: FloatArray,
        fresh: BoolArray,
        away: BoolArray,
        follower: BoolArray,
        dropped: BoolArray | None,
        events: list[Event],
    ) -> None:
        cfg, sw = self.config, self.switches
        free = away & fresh & (new.escape == minima.NONE)
        if not free.any():
            return
        trig = np.abs(u_all - old.potential) < cfg.u_min  # ∞ on the first sample → False
        if sw.follower_slot_progress:
            # A follower's ΔU moves with its slot: only trust it while it is not closing in.
            closing = rho_g < old.goal_distance
            trig &= ~follower | ~closing
        if dropped is not None:
            # The progress test only changes when a crumb drops (every trap_window / 16).
            trig |= new.crumbs.trapped(
                X, new.travelled, cfg.trap_window, cfg.trap_ratio, only=dropped & free
            )
        if sw.follower_slot_progress:
            trig &= ~follower | (n_active >= 1)
        trig &= free
        if not trig.any():
            return
        idx = np.flatnonzero(trig)
        new.own_escapes()
        new.crumbs.reset(trig)
        nearest = self._nearest_obstacle(rho, pi, pj, active, len(X))
        for i in idx:
            count = int(n_active[i])
            if count == 0:
                # |ΔU| < U_min away from every obstacle (a follower cruising in its slot, a
                # drone held by its neighbours): nothing to escape from, nothing to report.
                continue
            kind = minima.TYPE1 if count == 1 else minima.TYPE2
            if sw.tangent_escape:
                kind = minima.TANGENT
            j = int(nearest[i])
            sign = float(
                minima.side_sign(X[i : i + 1], T[i : i + 1], self.obstacles.center[j : j + 1])[0]
            )
            if new.escape_gave_up[i]:
                sign = -new.escape_sign[i]
            new.escape[i] = kind
            new.escape_flown[i] = 0.0
            new.escape_obstacle[i] = j
            new.escape_sign[i] = sign
            new.escape_goal_distance[i] = rho_g[i]
            new.escape_gave_up[i] = False
            events.append(Event(new.step, int(i), "trapped", f"{count} obstacle(s) within rho_0"))
            events.append(
                Event(
                    new.step,
                    int(i),
                    "escape_start",
                    f"{minima.ESCAPE_NAMES[kind]} obstacle {j} side {'+' if sign > 0 else '-'}",
                )
            )

    def _end_escapes(
        self,
        new: PlannerState,
        X: FloatArray,
        T: FloatArray,
        rho_g: FloatArray,
        f_obs: FloatArray,
        n_active: FloatArray,
        away: BoolArray,
        follower: BoolArray,
        events: list[Event],
    ) -> None:
        cfg = self.config
        esc = new.escape != minima.NONE
        if not esc.any():
            return
        done = esc & ~away
        flown = new.escape_flown >= cfg.escape_distance
        timed = esc & (new.escape != minima.TANGENT) & flown
        done |= timed
        tan = esc & (new.escape == minima.TANGENT)
        if tan.any():
            to_goal = T[:, :2] - X[:, :2]
            into = np.einsum("ij,ij->i", f_obs[:, :2], to_goal) < 0
            clear_way = (n_active == 0) | ~into
            # A drone must also have gained on where it was trapped. A follower's target
            # moves with the leader, so after FOLLOWER_ESCAPE_SPAN escape distances a clear
            # way is enough for it.
            closer = rho_g < new.escape_goal_distance - cfg.step
            long_enough = new.escape_flown >= FOLLOWER_ESCAPE_SPAN * cfg.escape_distance
            closer |= follower & long_enough
            done |= tan & flown & closer & clear_way
            # With no obstacle within rho_0 there is no boundary to follow: the escape is over
            # (it would otherwise stand still, its tangent undefined).
            done |= tan & (n_active == 0)
            gave_up = tan & (new.escape_flown >= TANGENT_LIMIT * cfg.escape_distance)
            new.escape_gave_up = new.escape_gave_up | gave_up
            done |= gave_up
        self._stop_escapes(new, done, "escape complete", events)

    @staticmethod
    def _stop_escapes(new: PlannerState, mask: BoolArray, why: str, events: list[Event]) -> None:
        stop = mask & (new.escape != minima.NONE)
        if not stop.any():
            return
        new.own_escapes()
        for i in np.flatnonzero(stop):
            kind = minima.ESCAPE_NAMES[int(new.escape[i])]
            events.append(Event(new.step, int(i), "escape_end", f"{kind}: {why}"))
        new.escape[stop] = minima.NONE
        new.crumbs.reset(stop)

    def _apply_pair_escapes(
        self,
        new: PlannerState,
        X: FloatArray,
        rho: FloatArray,
        pi: NDArray[np.intp],
        pj: NDArray[np.intp],
        rep: fields.Repulsion,
    ) -> FloatArray:
        """Type 1 rotation and Type 2 weighting act on the per-pair forces."""
        mode = new.escape[pi]
        if not (mode == minima.TYPE1).any() and not (mode == minima.TYPE2).any():
            return rep.force
        f = rep.force.copy()
        t1 = (mode == minima.TYPE1) & (pj == new.escape_obstacle[pi]) & rep.active
        if t1.any():
            r_eff = self.obstacles.effective_radius(X[pi[t1], 2], pj[t1])
            rho_axis = rho[t1] + r_eff
            theta = minima.type1_angle(rho_axis, r_eff)
            f[t1] = minima.rotate_z(f[t1], new.escape_sign[pi[t1]] * theta)
        t2 = mode == minima.TYPE2
        if t2.any():
            w = minima.type2_weights(rho, pi, self.n, rep.active & t2)
            f[t2] *= w[t2, None]
        return f

    @staticmethod
    def _nearest_gap(
        rho: FloatArray, pi: NDArray[np.intp], active: BoolArray, n: int
    ) -> FloatArray:
        gap = np.full(n, np.inf)
        np.minimum.at(gap, pi[active], rho[active])
        return gap

    def _nearest_obstacle(
        self,
        rho: FloatArray,
        pi: NDArray[np.intp],
        pj: NDArray[np.intp],
        active: BoolArray,
        n: int,
    ) -> NDArray[np.intp]:
        nearest = np.full(n, -1, dtype=np.intp)
        order = np.lexsort((np.where(active, rho, np.inf), pi))  # by drone, then rho
        first = np.ones(len(order), dtype=bool)
        first[1:] = pi[order][1:] != pi[order][:-1]
        rows = order[first]
        nearest[pi[rows]] = np.where(active[rows], pj[rows], -1)
        return nearest

    # --- robust fixes ----------------------------------------------------------------------
    def _line_of_sight(
        self,
        X: FloatArray,
        T: FloatArray,
        rho_g: FloatArray,
        n_active: FloatArray,
        held: BoolArray,
    ) -> BoolArray | None:
        """Drones near their target whose straight way in is clear (goal_line_of_sight).

        The segment is sampled every LOS_SPACING. A sample's clearance is bounded from
        below by its paper distance (capped above the top) divided by the obstacle's slant;
        the way is clear when every sample's bound is at least LOS_COMFORT_RHO0 · rho_0, or
        the target's own bound if that is smaller (a target may lie closer to an obstacle
        than that, never inside ``vehicle_radius``).
        """
        cfg = self.config
        near = (rho_g <= LOS_RANGE_RHO0 * cfg.rho_0) & (n_active > 0) & held
        if not near.any():
            return None
        idx = np.flatnonzero(near)
        # Between two samples a straight segment passing a convex surface of radius R dips
        # by at most spacing² / (8 R): LOS_SPACING_DIP covers R ≥ 0.5 m.
        s = self._los_samples
        samples = len(s)
        pts = (X[idx, None, :] + s[None, :, None] * (T[idx] - X[idx])[:, None, :]).reshape(-1, 3)
        reach = cfg.vehicle_radius + CLEARANCE_MARGIN + LOS_SPACING_DIP
        comfort = max(reach, LOS_COMFORT_RHO0 * cfg.rho_0)
        groups = None if self.drone_group is None else np.repeat(self.drone_group[idx], samples)
        # Every obstacle that could bring a sample under `comfort` must be seen, whichever
        # pair index (dense or k-d tree) is in use.
        qi, qj = self.index.pairs(pts, comfort * self._slant_max + LOS_SPACING_DIP, groups)
        out = np.zeros(len(X), dtype=bool)
        if len(qi) == 0:
            out[idx] = True
            return out
        rho, _ = geometry.paper_distance(pts, self.obstacles, qi, qj, cap=True)
        scaled = rho / self.obstacles.slant[qj]
        if self.index.dense:
            bound = scaled.reshape(len(idx), samples, len(self.obstacles)).min(axis=2)
        else:
            lowest = np.full(len(pts), np.inf)
            np.minimum.at(lowest, qi, scaled)
            bound = lowest.reshape(len(idx), samples)
        # The shortcut may come as close to an obstacle as the target itself is, and no closer
        # than LOS_COMFORT_RHO0 · rho_0 otherwise: followers flying past obstacles next to
        # their slots keep their avoidance.
        # A target inside or against an obstacle (a slot the leader dragged into one) has no
        # line of sight at all.
        at_target = bound[:, -1]
        need = np.minimum(comfort, at_target)
        out[idx] = (at_target >= cfg.vehicle_radius) & (bound >= need[:, None]).all(axis=1)
        return out if out.any() else None

    def _guard(
        self,
        X: FloatArray,
        direction: FloatArray,
        step_length: FloatArray,
        rho: FloatArray,
        pi: NDArray[np.intp],
        pj: NDArray[np.intp],
        sep: FloatArray | None,
        di: NDArray[np.intp],
        dk: NDArray[np.intp],
    ) -> FloatArray:
        """Make the least change to each step that keeps it out of the keep-out zones.

        A step of length s along D changes the clearance c to about c + s (D·n); where that
        would fall below ``vehicle_radius`` + CLEARANCE_MARGIN, D gets just enough of the
        outward normal n to stay there (collision_guard). The same holds between drones,
        against twice ``vehicle_radius`` (each drone keeping half). Several constraints at
        once (a crevice between two obstacles, a neighbour beside a wall) are met by
        repeating the projections (alternating projections onto half-spaces).
        """
        cfg = self.config
        keep = cfg.vehicle_radius + CLEARANCE_MARGIN
        reach = keep + cfg.step
        constraints: list[tuple[int, FloatArray, float, float]] = []  # drone, n, dist, keep
        capped = self.switches.cap_repulsion  # then rho is finite above the tops too
        if len(pi) and (
            rho.min() < reach * self._slant_max or (not capped and np.isinf(rho).any())
        ):
            # rho / slant bounds the true clearance from below (rho is capped above the top
            # with cap_repulsion; without it, pairs above a top are checked directly).
            cand = (rho < reach * self.obstacles.slant[pj]) | np.isinf(rho)
            if cand.any():
                ci, cj = pi[cand], pj[cand]
                dist, normal = geometry.clearance(X, self.obstacles, ci, cj)
                for p in np.flatnonzero(dist < reach):
                    constraints.append((int(ci[p]), normal[p], float(dist[p]), keep))
        keep2 = 2.0 * cfg.vehicle_radius + CLEARANCE_MARGIN
        limit = keep2 + 2.0 * cfg.step
        if sep is not None:
            if sep.min() < limit:
                ii, kk = np.nonzero(sep < limit)
                upper = ii < kk
                ii, kk = ii[upper], kk[upper]
            else:
                ii = kk = np.zeros(0, dtype=np.intp)
        else:
            diff = X[di] - X[dk]
            near = np.einsum("ij,ij->i", diff, diff) < limit * limit
            ii, kk = di[near], dk[near]
        for i, k in zip(ii.tolist(), kk.tolist(), strict=True):
            d = X[i] - X[k]
            dist_ik = float(np.linalg.norm(d))
            u = d / max(dist_ik, fields.RHO_FLOOR)
            # Each drone keeps half of the margin: both may move in one step.
            constraints.append((int(i), u, 0.5 * dist_ik, 0.5 * keep2))
            constraints.append((int(k), -u, 0.5 * dist_ik, 0.5 * keep2))
        if not constraints:
            return direction
        out = direction.copy()
        for _ in range(GUARD_PASSES):
            moved = False
            for drone, unit, gap, kp in constraints:
                length = max(float(step_length[drone]), FORCE_EPS)
                required = (kp - gap) / length  # the least D·n that ends the step at `kp`
                dot = float(out[drone] @ unit)
                if dot < required - 1e-12:
                    out[drone] += (required - dot) * unit
                    moved = True
            if not moved:
                break
        return out


def _config(mission: Mission, method: Method | None) -> PlannerConfig:
    if method is None:
        return mission.planner
    return mission.planner.model_copy(update={"method": method})


__all__ = [
    "Commands",
    "Event",
    "FleetState",
    "Planner",
    "PlannerState",
]
