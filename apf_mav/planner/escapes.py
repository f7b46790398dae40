"""Local minima: detecting a trapped drone, starting, steering and ending its escape.

The paper's detection is |ΔU| < U_min between fresh samples (docs/design.md §4.10); the
``progress_detector`` fix adds the breadcrumb test, ``follower_slot_progress`` keeps
followers chasing a moving slot from tripping it. The escapes are the paper's Type 1
rotation (one obstacle within ρ_0) and Type 2 weighting (several), or, with
``tangent_escape``, boundary following for both (docs/design.md §4.6, §4.7).
"""

from __future__ import annotations

import math

import numpy as np

from apf_mav.core import geometry, minima
from apf_mav.core.geometry import FloatArray, IntArray, Obstacles
from apf_mav.core.jit import kernel
from apf_mav.planner.config import PlannerConfig, Switches
from apf_mav.planner.state import BoolArray, Event, PlannerState, Tick

__all__ = [
    "FOLLOWER_ESCAPE_SPAN",
    "TANGENT_LIMIT",
    "apply_pair_escapes",
    "detect",
    "end_escapes",
    "nearest_obstacle",
    "stop_escapes",
]

#: A follower's tangent escape may end on a clear way alone after this many escape
#: distances (its target moves, so "closer than where it was trapped" may never come);
#: after one with ``follower_short_escape``.
FOLLOWER_ESCAPE_SPAN = 4.0

#: A tangent escape gives up after this many escape distances (and the next one flips side).
TANGENT_LIMIT = 25.0


def detect(
    new: PlannerState,
    old: PlannerState,
    tick: Tick,
    config: PlannerConfig,
    switches: Switches,
    obstacles: Obstacles,
    events: list[Event],
    ceiling: FloatArray | None = None,
    walls: IntArray | None = None,
) -> bool:
    """Start an escape for every free drone the detectors call trapped (writes ``new``);
    ``ceiling`` (n,): how high a climb-over escape may take each drone (∞: no limit);
    ``walls`` (m,): each obstacle's wall (:func:`apf_mav.core.geometry.walls`). Returns
    whether it started one."""
    cfg, sw = config, switches
    follower, n_active = tick.follower, tick.n_active
    dropped = tick.dropped is not None
    only = tick.fresh if tick.dropped is None else tick.dropped  # read only if dropped
    crumbs = new.crumbs
    trig = np.empty(len(tick.potential), np.bool_)
    any_trig = _triggered(
        tick.potential, old.potential, tick.goal_distance, old.goal_distance, tick.targets,
        old.targets, tick.positions, new.travelled, tick.away, tick.fresh, new.escape,
        follower, n_active, only, dropped, crumbs.pos,
        crumbs.dist, crumbs.head, crumbs.count, cfg.u_min, 0.5 * cfg.step, cfg.trap_window,
        cfg.trap_ratio, sw.follower_slot_progress, sw.follower_still_slot, trig,
    )  # fmt: skip
    if not any_trig:
        return False
    started = False
    idx = np.flatnonzero(trig)
    new.own_escapes()
    new.crumbs.reset(trig)
    X, T = tick.positions, tick.targets
    nearest = nearest_obstacle(tick.rho, tick.pi, tick.pj, tick.active, len(X))
    for i in idx:
        count = int(n_active[i])
        if count == 0:
            # |ΔU| < U_min away from every obstacle (a follower cruising in its slot, a
            # drone held by its neighbours): nothing to escape from, nothing to report.
            continue
        kind = minima.TYPE1 if count == 1 else minima.TYPE2
        if sw.tangent_escape:
            kind = minima.TANGENT
        k = int(i)
        top = climb_top(k, tick, obstacles, cfg.rho_0) if sw.climb_over else None
        if (
            top is not None
            and (ceiling is None or top <= ceiling[k])
            and (
                new.escape_gave_up[k]
                or climb_cost(k, tick, top) < round_cost(k, tick, obstacles, cfg.rho_0, walls)
            )
        ):
            kind = minima.CLIMB
            new.escape_top[i] = top
        j = int(nearest[i])
        sign = float(minima.side_sign(X[i : i + 1], T[i : i + 1], obstacles.center[j : j + 1])[0])
        if new.escape_gave_up[i]:
            sign = -new.escape_sign[i]
        new.escape[i] = kind
        new.escape_flown[i] = 0.0
        new.escape_obstacle[i] = j
        new.escape_sign[i] = sign
        new.escape_goal_distance[i] = tick.goal_distance[i]
        new.escape_gave_up[i] = False
        started = True
        events.append(Event(new.step, int(i), "trapped", f"{count} obstacle(s) within rho_0"))
        how = (
            f"to z = {new.escape_top[i]:.1f} m"
            if kind == minima.CLIMB
            else f"obstacle {j} side {'+' if sign > 0 else '-'}"
        )
        events.append(Event(new.step, int(i), "escape_start", f"{minima.ESCAPE_NAMES[kind]} {how}"))
    return started


#: A climb-over escape ends this many ρ_0 above the tallest obstacle it climbs over.
CLIMB_MARGIN_RHO0 = 0.5


def _around(i: int, tick: Tick) -> IntArray:
    """The obstacles within ρ_0 of drone ``i`` (its active pairs)."""
    near: IntArray = tick.pj[(tick.pi == i) & tick.active]
    return near


def climb_top(i: int, tick: Tick, obstacles: Obstacles, rho_0: float) -> float | None:
    """The height a climb over the obstacles within ρ_0 of drone ``i`` ends at (None: none
    of them)."""
    near = _around(i, tick)
    if len(near) == 0:
        return None
    return float(obstacles.height[near].max()) + CLIMB_MARGIN_RHO0 * rho_0


def climb_cost(i: int, tick: Tick, top: float) -> float:
    """Metres of climb to ``top`` and back down to the target's height."""
    z, zt = float(tick.positions[i, 2]), float(tick.targets[i, 2])
    return max(top - z, 0.0) + max(top - zt, 0.0)


def round_cost(
    i: int, tick: Tick, obstacles: Obstacles, rho_0: float, walls: IntArray | None = None
) -> float:
    """Metres of detour round what blocks drone ``i``: the obstacles within ρ_0 of it and,
    with ``walls`` (each obstacle's wall: obstacles joined by gaps no drone passes), every
    obstacle of their walls between it and its target; out to the nearer side of the widest
    of them across the line to its target (ρ_0/2 off their surfaces at the ground) and
    back."""
    near = _around(i, tick)
    X, T = tick.positions[i, :2], tick.targets[i, :2]
    way = T - X
    length = float(np.hypot(*way))
    if len(near) == 0 or length < minima.DIR_EPS:
        return 0.0
    if walls is not None:
        joined = np.flatnonzero(np.isin(walls, walls[near]))
        along = (obstacles.center[joined] - X) @ (way / length)
        ahead = (along >= -rho_0) & (along <= length)
        near = np.union1d(near, joined[ahead])
    left = np.array([-way[1], way[0]]) / length
    across = (obstacles.center[near] - X) @ left
    reach = obstacles.radius[near] + CLIMB_MARGIN_RHO0 * rho_0
    out_left = max(float((across + reach).max()), 0.0)
    out_right = max(float((reach - across).max()), 0.0)
    return 2.0 * min(out_left, out_right)


def end_escapes(
    new: PlannerState,
    tick: Tick,
    f_obs: FloatArray,
    config: PlannerConfig,
    switches: Switches,
    events: list[Event],
) -> None:
    """End the escapes that are over: target reached, escape distance flown (Type 1 / 2),
    or, for a tangent escape, gained on the trap with a clear way ahead (writes ``new``)."""
    cfg = config
    span = 1.0 if switches.follower_short_escape else FOLLOWER_ESCAPE_SPAN
    n = len(new.escape)
    done, gave_up = np.empty(n, np.bool_), np.empty(n, np.bool_)
    any_done, any_gave_up = _ended(
        new.escape, new.escape_flown, new.escape_goal_distance, new.escape_top,
        tick.positions, tick.targets, f_obs, tick.n_active, tick.goal_distance, tick.away,
        tick.follower, cfg.escape_distance, cfg.step, span, done, gave_up,
    )  # fmt: skip
    if any_gave_up:
        new.escape_gave_up = new.escape_gave_up | gave_up
    if not any_done:
        return
    stop_escapes(new, done, "escape complete", events)


def stop_escapes(new: PlannerState, mask: BoolArray, why: str, events: list[Event]) -> None:
    """End the escapes of ``mask`` now, saying ``why`` (writes ``new``)."""
    stop = mask & (new.escape != minima.NONE)
    if not stop.any():
        return
    new.own_escapes()
    for i in np.flatnonzero(stop):
        kind = minima.ESCAPE_NAMES[int(new.escape[i])]
        events.append(Event(new.step, int(i), "escape_end", f"{kind}: {why}"))
    new.escape[stop] = minima.NONE
    new.crumbs.reset(stop)


def apply_pair_escapes(
    new: PlannerState, tick: Tick, force: FloatArray, obstacles: Obstacles
) -> FloatArray | None:
    """F_obs (n, 3) with the Type 1 rotation and Type 2 weighting applied to the per-pair
    forces ``force`` (P, 3); ``None`` when no drone escapes that way (F_obs is unchanged)."""
    f_obs = np.empty((len(new.escape), 3))
    changed = _pair_escapes(
        force, tick.rho, tick.pi, tick.pj, tick.active, tick.positions, new.escape,
        new.escape_obstacle, new.escape_sign, obstacles.rim, obstacles.slope,
        obstacles.height, f_obs,
    )  # fmt: skip
    return f_obs if changed else None


def nearest_obstacle(
    rho: FloatArray, pi: IntArray, pj: IntArray, active: BoolArray, n: int
) -> IntArray:
    """(n,) each drone's nearest active obstacle (−1 without one)."""
    nearest = np.full(n, -1, dtype=np.intp)
    order = np.lexsort((np.where(active, rho, np.inf), pi))  # by drone, then rho
    first = np.ones(len(order), dtype=bool)
    first[1:] = pi[order][1:] != pi[order][:-1]
    rows = order[first]
    nearest[pi[rows]] = np.where(active[rows], pj[rows], -1)
    return nearest


@kernel(
    "boolean(float64[::1], float64[::1], float64[::1], float64[::1], float64[:, ::1],"
    " float64[:, ::1], float64[:, ::1], float64[::1], boolean[::1], boolean[::1], intp[::1],"
    " boolean[::1], float64[::1], boolean[::1], boolean, float64[:, :, ::1], float64[:, ::1],"
    " intp[::1], intp[::1], float64, float64, float64, float64, boolean, boolean,"
    " boolean[::1])"
)
def _triggered(
    potential: FloatArray, old_potential: FloatArray, goal_distance: FloatArray,
    old_goal_distance: FloatArray, targets: FloatArray, old_targets: FloatArray,
    positions: FloatArray, travelled: FloatArray, away: BoolArray, fresh: BoolArray,
    escape: IntArray, follower: BoolArray, n_active: FloatArray, dropped: BoolArray,
    progress: bool, crumb_pos: FloatArray, crumb_dist: FloatArray, crumb_head: IntArray,
    crumb_count: IntArray, u_min: float, still: float, window: float, ratio: float,
    slot_progress: bool, still_slot: bool, trig: BoolArray,
) -> bool:  # fmt: skip
    """:func:`detect`'s test: writes ``trig``, the free drones (away from their target,
    fresh, not escaping) the detectors call trapped, and returns whether there is one.

    |ΔU| < ``u_min`` (∞ on the first sample: never), for a follower only while it is not
    closing in (``slot_progress``) and its slot moved no more than ``still``
    (``still_slot``); or, where a crumb was ``dropped`` (``progress``), the breadcrumb test;
    with ``slot_progress`` a follower only with an obstacle within ρ_0."""
    n = len(potential)
    free = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        free[i] = away[i] and fresh[i] and escape[i] == minima.NONE
    trig.fill(False)
    if not free.any():
        return False
    stuck = np.zeros(n, dtype=np.bool_)
    if progress:
        stuck = minima._trapped(
            crumb_pos, crumb_dist, crumb_head, crumb_count, positions, travelled,
            dropped & free, window, ratio,
        )  # fmt: skip
    hit = False
    for i in range(n):
        t = abs(potential[i] - old_potential[i]) < u_min
        if slot_progress and follower[i] and goal_distance[i] < old_goal_distance[i]:
            t = False
        if still_slot and follower[i]:
            d0 = targets[i, 0] - old_targets[i, 0]
            d1 = targets[i, 1] - old_targets[i, 1]
            d2 = targets[i, 2] - old_targets[i, 2]
            if math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) > still:
                t = False
        t = t or stuck[i]
        if slot_progress and follower[i] and not n_active[i] >= 1:
            t = False
        trig[i] = t and free[i]
        hit = hit or trig[i]
    return hit


@kernel(
    "UniTuple(boolean, 2)(intp[::1], float64[::1], float64[::1], float64[::1],"
    " float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], float64[::1],"
    " boolean[::1], boolean[::1], float64, float64, float64, boolean[::1], boolean[::1])"
)
def _ended(
    escape: IntArray, flown: FloatArray, trapped_at: FloatArray, top: FloatArray,
    positions: FloatArray, targets: FloatArray, f_obs: FloatArray, n_active: FloatArray,
    goal_distance: FloatArray, away: BoolArray, follower: BoolArray, escape_distance: float,
    step: float, span: float, done: BoolArray, gave_up: BoolArray,
) -> tuple[bool, bool]:  # fmt: skip
    """:func:`end_escapes`' test: writes the escapes that are over (``done``) and the
    tangent ones that gave up (over too, ``gave_up``), and returns whether there is any of
    each. ``span``: the escape distances after which a follower's tangent escape may end on
    a clear way alone."""
    n = len(escape)
    done.fill(False)
    gave_up.fill(False)
    any_done = any_gave_up = False
    for i in range(n):
        kind = escape[i]
        if kind == minima.NONE:
            continue
        over = flown[i] >= escape_distance
        limit = flown[i] >= TANGENT_LIMIT * escape_distance
        end = not away[i]
        if kind == minima.TYPE1 or kind == minima.TYPE2:
            end = end or over
        elif kind == minima.CLIMB:
            end = end or positions[i, 2] >= top[i] - 1e-9 or limit
        elif kind == minima.TANGENT:
            into = (
                f_obs[i, 0] * (targets[i, 0] - positions[i, 0])
                + f_obs[i, 1] * (targets[i, 1] - positions[i, 1])
            ) < 0
            clear_way = n_active[i] == 0 or not into
            closer = goal_distance[i] < trapped_at[i] - step
            closer = closer or (follower[i] and flown[i] >= span * escape_distance)
            end = end or (over and closer and clear_way) or n_active[i] == 0 or limit
            gave_up[i] = limit
            any_gave_up = any_gave_up or limit
        done[i] = end
        any_done = any_done or end
    return any_done, any_gave_up


@kernel(
    "boolean(float64[:, ::1], float64[::1], intp[::1], intp[::1], boolean[::1],"
    " float64[:, ::1], intp[::1], intp[::1], float64[::1], float64[::1], float64[::1],"
    " float64[::1], float64[:, ::1])"
)
def _pair_escapes(
    force: FloatArray, rho: FloatArray, pi: IntArray, pj: IntArray, active: BoolArray,
    positions: FloatArray, escape: IntArray, obstacle: IntArray, sign: FloatArray,
    rim: FloatArray, slope: FloatArray, height: FloatArray, f_obs: FloatArray,
) -> bool:  # fmt: skip
    """:func:`apply_pair_escapes`: returns whether any drone escapes by Type 1 or Type 2
    and, if so, writes each drone's F_obs into ``f_obs``: its pairs' forces with the Type 1
    rotation (its escape obstacle's force turned by ± arcsin(r_eff / ρ_axis) about the
    vertical) and the Type 2 weights ρ_j / Σ_k ρ_k over its active pairs (ρ floored at
    RHO_FLOOR)."""
    n = len(escape)
    changed = False
    for i in range(n):
        changed = changed or escape[i] == minima.TYPE1 or escape[i] == minima.TYPE2
    if not changed:
        return False
    f_obs.fill(0.0)
    weighted = np.zeros(len(pi), dtype=np.bool_)
    for p in range(len(pi)):
        weighted[p] = active[p] and escape[pi[p]] == minima.TYPE2
    weight = minima._type2_weights(rho, pi, n, weighted)
    for p in range(len(pi)):
        i, j = pi[p], pj[p]
        f0, f1, f2 = force[p, 0], force[p, 1], force[p, 2]
        if escape[i] == minima.TYPE1 and j == obstacle[i] and active[p]:
            r_eff = geometry.radius_at(rim[j], slope[j], height[j], positions[i, 2])
            theta = minima.type1_angle_at(rho[p] + r_eff, r_eff)
            f0, f1 = minima.rotate_z_at(f0, f1, sign[i] * theta)
        elif escape[i] == minima.TYPE2:
            f0, f1, f2 = f0 * weight[p], f1 * weight[p], f2 * weight[p]
        f_obs[i, 0] += f0
        f_obs[i, 1] += f1
        f_obs[i, 2] += f2
    return True
