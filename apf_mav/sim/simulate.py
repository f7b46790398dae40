"""Offline simulator: ideal kinematics at the paper's fixed step d.

Every drone moves ``min(d, ρ_g)`` along its planner direction each step (docs/design.md §4.8).
The run ends with the first of (docs/design.md §4.9):

* ``collided`` — a true 3-D obstacle clearance below ``vehicle_radius``, or two drones
  closer than twice it;
* ``reached`` — the leader within ``goal_tolerance`` of the goal and every follower within
  ``slot_tolerance`` of its slot, at the same step;
* ``trapped`` — a drone away from its target has moved less than 0.5 m over the last 400
  steps;
* ``timeout`` — ``max_steps`` steps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from apf_mav.core import formation, geometry
from apf_mav.core.geometry import FloatArray, Obstacles
from apf_mav.planner import Event, FleetState, Planner
from apf_mav.planner.config import MAX_STEPS, Method

if TYPE_CHECKING:
    from apf_mav.mission import Mission

Outcome = Literal["reached", "trapped", "collided", "timeout"]
OUTCOMES: tuple[Outcome, ...] = ("reached", "trapped", "collided", "timeout")

#: docs/design.md §4.9: "moved less than 0.5 m over the last 400 steps".
TRAP_STEPS = 400
TRAP_DISTANCE = 0.5

#: The trap rule is evaluated over windows of this many steps at once (exactly: the
#: earliest trapped step ends the run; the steps simulated past it are discarded).
TRAP_BATCH = 64

#: Steps of history (positions, goal distances) allocated at first; doubled when full.
HISTORY_ROWS = 1024


@dataclass(frozen=True)
class SimResult:
    """What one offline run produced.

    Attributes
    ----------
    outcome : reached | trapped | collided | timeout
    steps : number of steps taken
    positions : (steps + 1, n, 3) every drone's position at every step
    goal_distance : (steps + 1, n) ρ_g of every drone (to the goal or its slot)
    min_obstacle_clearance : smallest true 3-D clearance of any drone to any obstacle
    clearance_per_drone : (n,) the same per drone
    min_separation : smallest distance between two drones (inf for one drone)
    events : local-minimum detections and escapes
    path_lengths : (n,) metres flown
    formation_error : (n,) final distance of each drone to its target
    method : the planner method used
    detail : one line on why the run ended
    leader : index of the leader among the drones
    formation_stats : the followers' distance to the slots they fly (the mission's, or
        narrowed past obstacles by ``narrow_slots``) over every step of the run, pooled:
        (mean, p95, max), or None without followers
    mission_slot_stats : the same to the mission's own slots (leader + offset): the
        narrowing counts as error here
    """

    outcome: Outcome
    steps: int
    positions: FloatArray
    goal_distance: FloatArray
    min_obstacle_clearance: float
    clearance_per_drone: FloatArray
    min_separation: float
    events: tuple[Event, ...]
    path_lengths: FloatArray
    formation_error: FloatArray
    method: Method
    detail: str
    leader: int = 0
    formation_stats: tuple[float, float, float] | None = None
    mission_slot_stats: tuple[float, float, float] | None = None

    @property
    def max_formation_error(self) -> float:
        """Largest final distance of a follower to its slot (0 without followers)."""
        followers = np.delete(self.formation_error, self.leader)
        return float(followers.max()) if len(followers) else 0.0


def default_max_steps(mission: Mission) -> int:
    """3·|goal − start|/d + 1500 (docs/design.md §3), at most
    :data:`~apf_mav.planner.config.MAX_STEPS`."""
    span = float(np.linalg.norm(mission.goal_array - mission.starts[mission.leader_index]))
    return min(int(3.0 * span / mission.planner.step) + 1500, MAX_STEPS)


def simulate(
    mission: Mission, method: Method | None = None, max_steps: int | None = None
) -> SimResult:
    """Fly ``mission`` offline with the planner; see the module docs for the outcomes."""
    return simulate_batch([mission], method, max_steps)[0]


def simulate_batch(
    missions: Sequence[Mission], method: Method | None = None, max_steps: int | None = None
) -> list[SimResult]:
    """Fly several independent missions in lockstep, one planner step for all of them.

    Each mission is its own group: its drones see only its obstacles and its drones, and it
    ends on its own outcome while the others go on. The result of each mission equals that
    of :func:`simulate` up to floating-point summation order. The planner configuration is
    the first mission's (all missions of one evaluation row share it).
    """
    if not missions:
        return []
    planner = (
        Planner.from_mission(missions[0], method)
        if len(missions) == 1
        else Planner.batch(missions, method)
    )
    cfg = planner.config
    sizes = np.array([len(m.vehicles) for m in missions])
    base = np.concatenate(([0], np.cumsum(sizes)))
    obs_base = np.concatenate(([0], np.cumsum([len(m.obstacles) for m in missions])))
    group = np.repeat(np.arange(len(missions)), sizes)
    groups = planner.drone_group  # None for a single mission
    limits = np.array(
        [max_steps or cfg.max_steps or default_max_steps(m) for m in missions], dtype=np.intp
    )
    horizon = int(limits.max())
    X = np.concatenate([m.starts for m in missions]).astype(float)
    n = len(X)
    obs, index, radius = planner.obstacles, planner.index, cfg.vehicle_radius
    # The history grows as the run goes: most runs end long before the horizon.
    rows = min(horizon + 1, HISTORY_ROWS)
    positions = np.empty((rows, n, 3))
    goal_distance = np.empty((rows, n))
    positions[0] = X
    state = planner.initial_state()
    n_groups = len(missions)
    running = np.ones(n_groups, dtype=bool)
    end_step = np.zeros(n_groups, dtype=np.intp)
    outcomes: list[Outcome] = ["timeout"] * n_groups
    details = [""] * n_groups
    events: list[list[Event]] = [[] for _ in missions]
    step = 0
    budget = 0.0  # a lower bound of every clearance and half-separation since the last check
    trap_checked = TRAP_STEPS - 1  # the trap rule has been evaluated up to this step
    tol = planner.tolerance
    single = n_groups == 1

    def end(g: int, at: int, outcome: Outcome, detail: str) -> None:
        running[g] = False
        end_step[g] = at
        outcomes[g], details[g] = outcome, detail

    def check_traps(upto: int) -> None:
        """Apply the trap rule to steps trap_checked+1 … upto at once (vectorised over the
        window; exact: a group ends at its earliest trapped step)."""
        nonlocal trap_checked
        lo = trap_checked + 1
        trap_checked = max(trap_checked, upto)
        if upto < lo or upto < TRAP_STEPS:
            return
        lo = max(lo, TRAP_STEPS)
        diff = positions[lo : upto + 1] - positions[lo - TRAP_STEPS : upto + 1 - TRAP_STEPS]
        moved = np.sqrt(np.einsum("kij,kij->ki", diff, diff))
        stuck = (moved < TRAP_DISTANCE) & (goal_distance[lo : upto + 1] > tol)
        if not stuck.any():
            return
        for k, i in zip(*np.nonzero(stuck), strict=True):
            g = int(group[i])
            if running[g]:
                at = lo + int(k)
                end(
                    g,
                    at,
                    "trapped",
                    f"{missions[g].ids[i - base[g]]} moved {moved[k, i]:.2f} m in "
                    f"{TRAP_STEPS} steps, {goal_distance[at, i]:.2f} m from its target",
                )

    while True:
        commands, state = planner.step(FleetState(X), state)
        goal_distance[step] = commands.goal_distance
        for e in commands.events:
            g = int(group[e.drone])
            if running[g]:
                events[g].append(Event(e.step, e.drone - int(base[g]), e.kind, e.detail))
        # Clearances change by at most the distance flown: re-check only when the bound
        # from the last exact check could have fallen below the collision radius.
        if budget <= radius:
            hits, budget = _collisions(X, obs, index, radius, groups)
        else:
            hits = {}
        away = commands.goal_distance > tol
        arrived = np.array([not away.any()]) if single else np.bincount(group, away, n_groups) == 0
        # Collided and reached take precedence over a trap at the same step, but not over
        # a trap at an earlier one: settle the pending trap window first.
        ending = arrived | (step >= limits)
        for g in hits:
            ending[g] = True
        if (ending & running).any() or step - trap_checked >= TRAP_BATCH:
            check_traps(step - 1)
            for g in map(int, np.flatnonzero(running & ending)):
                hit = hits.get(g)
                if hit:
                    end(g, step, "collided", _local(hit, missions[g], int(base[g]), obs_base[g]))
                elif arrived[g]:
                    end(g, step, "reached", f"formation at goal after {step} steps")
            check_traps(step)
            for g in map(int, np.flatnonzero(running & (step >= limits))):
                end(g, step, "timeout", f"max_steps {limits[g]} reached")
        if not running.any():
            break
        disp = commands.displacement
        if not single:
            disp[~running[group]] = 0.0
        X = X + disp
        budget -= float(np.sqrt(np.einsum("ij,ij->i", disp, disp).max()))
        step += 1
        if step == len(positions):
            positions = _grown(positions, horizon + 1)
            goal_distance = _grown(goal_distance, horizon + 1)
        positions[step] = X

    results = []
    for g, m in enumerate(missions):
        sl = slice(int(base[g]), int(base[g + 1]))
        last = int(end_step[g])
        pos = positions[: last + 1, sl].copy()
        gd = goal_distance[: last + 1, sl].copy()
        obs_g = obs.subset(int(obs_base[g]), int(obs_base[g + 1]))
        per_drone = _trajectory_clearance(pos, obs_g)
        seg = np.linalg.norm(np.diff(pos, axis=0), axis=2)
        kept = tuple(e for e in events[g] if e.step - 1 <= last)
        results.append(
            SimResult(
                outcome=outcomes[g],
                steps=last,
                positions=pos,
                goal_distance=gd,
                min_obstacle_clearance=float(per_drone.min()),
                clearance_per_drone=per_drone,
                min_separation=_min_separation(pos),
                events=kept,
                path_lengths=seg.sum(axis=0),
                formation_error=gd[-1].copy(),
                method=cfg.method,
                detail=details[g],
                leader=m.leader_index,
                formation_stats=formation.error_stats(np.delete(gd, m.leader_index, axis=1)),
                mission_slot_stats=mission_slot_stats(pos, m.slot_offsets, m.leader_index),
            )
        )
    return results


def _grown(history: FloatArray, cap: int) -> FloatArray:
    """``history`` with room for twice as many steps (at most ``cap``), its rows kept."""
    out = np.empty((min(2 * len(history), cap), *history.shape[1:]))
    out[: len(history)] = history
    return out


def mission_slot_stats(
    positions: FloatArray, offsets: FloatArray, leader: int
) -> tuple[float, float, float] | None:
    """(mean, p95, max) of the followers' distances to their slots (leader + offset) over
    positions (steps, n, 3), pooled; None without followers."""
    if positions.shape[1] < 2:
        return None
    err = np.delete(formation.formation_errors(positions, offsets, leader), leader, axis=1)
    return formation.error_stats(err)


def _local(
    hit: tuple[str, int, int | None, float], mission: Mission, base: int, obs_base: int
) -> str:
    """A batch collision in the mission's own terms: vehicle ids, its obstacle numbers."""
    kind, a, b, value = hit
    ids = mission.ids
    assert b is not None
    if kind == "obstacle":
        return f"{ids[a - base]} hit obstacle {b - obs_base} (clearance {value:.3f} m)"
    return f"{ids[a - base]} and {ids[b - base]} collided (separation {value:.3f} m)"


#: How far beyond the collision radius an exact check looks; it sets how many steps may
#: pass before the next check.
CHECK_REACH = 2.0


def _collisions(
    X: FloatArray,
    obs: Obstacles,
    index: geometry.PairIndex,
    radius: float,
    groups: NDArray[np.intp] | None,
) -> tuple[dict[int, tuple[str, int, int | None, float]], float]:
    """First collision of each group at positions X: group -> (kind, drone, other, value),
    and a lower bound on every obstacle clearance and half drone separation (capped at
    ``radius + CHECK_REACH``).

    For an obstacle hit, ``other`` is the obstacle index within the batch's obstacle set.
    """
    found: dict[int, tuple[str, int, int | None, float]] = {}
    reach = radius + CHECK_REACH
    bound = reach

    def group_of(i: int) -> int:
        return 0 if groups is None else int(groups[i])

    if len(obs):
        pi, pj = index.pairs(X, reach, groups)
        near = geometry.near_pairs(X, obs, pi, pj, reach)
        if near.any():
            pi, pj = pi[near], pj[near]
            dist, _ = geometry.clearance(X, obs, pi, pj)
            bound = min(bound, float(dist.min()))
            for p in np.flatnonzero(dist < radius):
                found.setdefault(
                    group_of(int(pi[p])), ("obstacle", int(pi[p]), int(pj[p]), float(dist[p]))
                )
    di, dk = geometry.drone_pairs(X, 2.0 * reach, groups)
    if len(di):
        sep = np.linalg.norm(X[di] - X[dk], axis=1)
        bound = min(bound, 0.5 * float(sep.min()) if len(sep) else bound)
        for p in np.flatnonzero(sep < 2.0 * radius):
            found.setdefault(
                group_of(int(di[p])), ("drones", int(di[p]), int(dk[p]), float(sep[p]))
            )
    return found, bound


#: The trajectory's clearance is computed exactly at every this many steps first; a step
#: in between is computed only where that bound leaves it able to lower the drone's minimum.
CLEARANCE_STRIDE = 8


def _trajectory_clearance(positions: FloatArray, obs: geometry.Obstacles) -> FloatArray:
    """Per-drone minimum true clearance over a whole trajectory (steps, n, 3).

    Exact: the clearance changes by at most the distance moved (it is a signed distance),
    so at a step between two computed ones it is at least either one less the straight-line
    distance from there. Steps whose bound is no lower than the drone's least computed
    clearance cannot lower it and are skipped.
    """
    steps, n, _ = positions.shape
    if not len(obs):
        return np.full(n, np.inf)
    if steps <= 2 * CLEARANCE_STRIDE:  # too short for strides to pay
        every = geometry.min_clearance(positions.reshape(-1, 3), obs)
        per_drone: FloatArray = every.reshape(steps, n).min(axis=0)
        return per_drone
    coarse = np.unique(np.append(np.arange(0, steps, CLEARANCE_STRIDE), steps - 1))
    known = geometry.min_clearance(positions[coarse].reshape(-1, 3), obs).reshape(-1, n)
    best: FloatArray = known.min(axis=0)
    # Each step's computed neighbours: coarse[j] <= t <= coarse[j + 1].
    t = np.arange(steps)
    j = np.minimum(np.searchsorted(coarse, t, side="right") - 1, len(coarse) - 2)
    before = known[j] - np.linalg.norm(positions - positions[coarse[j]], axis=2)
    after = known[j + 1] - np.linalg.norm(positions - positions[coarse[j + 1]], axis=2)
    todo = np.maximum(before, after) < best
    todo[coarse] = False
    if todo.any():
        ts, drones = np.nonzero(todo)
        found = geometry.min_clearance(positions[ts, drones], obs)
        np.minimum.at(best, drones, found)
    return best


def _min_separation(positions: FloatArray) -> float:
    """The least distance between two drones over a whole trajectory (steps, n, 3)."""
    return float(geometry.min_separations(positions).min(initial=np.inf))
