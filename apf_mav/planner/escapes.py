"""Local minima: detecting a trapped drone, starting, steering and ending its escape.

The paper's detection is |ΔU| < U_min between fresh samples (docs/design.md §4.10); the
``progress_detector`` fix adds the breadcrumb test, ``follower_slot_progress`` keeps
followers chasing a moving slot from tripping it. The escapes are the paper's Type 1
rotation (one obstacle within ρ_0) and Type 2 weighting (several), or, with
``tangent_escape``, boundary following for both (docs/design.md §4.6, §4.7).
"""

from __future__ import annotations

import numpy as np

from apf_mav.core import minima
from apf_mav.core.geometry import FloatArray, IntArray, Obstacles
from apf_mav.planner.config import PlannerConfig, Switches
from apf_mav.planner.state import BoolArray, Event, PlannerState, Tick

__all__ = [
    "FOLLOWER_ESCAPE_SPAN",
    "TANGENT_LIMIT",
    "apply_pair_escapes",
    "detect",
    "end_escapes",
    "nearest_gap",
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
) -> None:
    """Start an escape for every free drone the detectors call trapped (writes ``new``);
    ``ceiling`` (n,): how high a climb-over escape may take each drone (∞: no limit);
    ``walls`` (m,): each obstacle's wall (:func:`apf_mav.core.geometry.walls`)."""
    cfg, sw = config, switches
    free = tick.away & tick.fresh & (new.escape == minima.NONE)
    if not free.any():
        return
    follower, n_active = tick.follower, tick.n_active
    trig = np.abs(tick.potential - old.potential) < cfg.u_min  # ∞ on the first sample → False
    if sw.follower_slot_progress:
        # A follower's ΔU moves with its slot: only trust it while it is not closing in.
        closing = tick.goal_distance < old.goal_distance
        trig &= ~follower | ~closing
    if sw.follower_still_slot:
        # A follower keeping pace with a moving slot holds its distance, and ΔU ≈ 0: that
        # is progress. Its ΔU test counts only while the slot stands still.
        slot_moved = np.linalg.norm(tick.targets - old.targets, axis=1) > 0.5 * cfg.step
        trig &= ~follower | ~slot_moved
    if tick.dropped is not None:
        # The progress test only changes when a crumb drops (every trap_window / 16).
        trig |= new.crumbs.trapped(
            tick.positions,
            new.travelled,
            cfg.trap_window,
            cfg.trap_ratio,
            only=tick.dropped & free,
        )
    if sw.follower_slot_progress:
        trig &= ~follower | (n_active >= 1)
    trig &= free
    if not trig.any():
        return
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
        events.append(Event(new.step, int(i), "trapped", f"{count} obstacle(s) within rho_0"))
        how = (
            f"to z = {new.escape_top[i]:.1f} m"
            if kind == minima.CLIMB
            else f"obstacle {j} side {'+' if sign > 0 else '-'}"
        )
        events.append(Event(new.step, int(i), "escape_start", f"{minima.ESCAPE_NAMES[kind]} {how}"))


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
    esc = new.escape != minima.NONE
    if not esc.any():
        return
    done = esc & ~tick.away
    flown = new.escape_flown >= cfg.escape_distance
    timed = ((new.escape == minima.TYPE1) | (new.escape == minima.TYPE2)) & flown
    done |= timed
    climb = esc & (new.escape == minima.CLIMB)
    if climb.any():
        over = tick.positions[:, 2] >= new.escape_top - 1e-9
        done |= climb & (over | (new.escape_flown >= TANGENT_LIMIT * cfg.escape_distance))
    tan = esc & (new.escape == minima.TANGENT)
    if tan.any():
        X, T, n_active = tick.positions, tick.targets, tick.n_active
        to_goal = T[:, :2] - X[:, :2]
        into = np.einsum("ij,ij->i", f_obs[:, :2], to_goal) < 0
        clear_way = (n_active == 0) | ~into
        # A drone must also have gained on where it was trapped. A follower's target
        # moves with the leader, so after FOLLOWER_ESCAPE_SPAN escape distances (one with
        # follower_short_escape) a clear way is enough for it.
        closer = tick.goal_distance < new.escape_goal_distance - cfg.step
        span = 1.0 if switches.follower_short_escape else FOLLOWER_ESCAPE_SPAN
        long_enough = new.escape_flown >= span * cfg.escape_distance
        closer |= tick.follower & long_enough
        done |= tan & flown & closer & clear_way
        # With no obstacle within rho_0 there is no boundary to follow: the escape is over
        # (it would otherwise stand still, its tangent undefined).
        done |= tan & (n_active == 0)
        gave_up = tan & (new.escape_flown >= TANGENT_LIMIT * cfg.escape_distance)
        new.escape_gave_up = new.escape_gave_up | gave_up
        done |= gave_up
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
) -> FloatArray:
    """Type 1 rotation and Type 2 weighting act on the per-pair forces ``force`` (P, 3):
    ``force`` itself when no drone escapes that way, else a changed copy."""
    pi, pj, rho = tick.pi, tick.pj, tick.rho
    if not ((new.escape == minima.TYPE1) | (new.escape == minima.TYPE2)).any():
        return force
    mode = new.escape[pi]
    f = force.copy()
    t1 = (mode == minima.TYPE1) & (pj == new.escape_obstacle[pi]) & tick.active
    if t1.any():
        r_eff = obstacles.effective_radius(tick.positions[pi[t1], 2], pj[t1])
        rho_axis = rho[t1] + r_eff
        theta = minima.type1_angle(rho_axis, r_eff)
        f[t1] = minima.rotate_z(f[t1], new.escape_sign[pi[t1]] * theta)
    t2 = mode == minima.TYPE2
    if t2.any():
        w = minima.type2_weights(rho, pi, len(tick.positions), tick.active & t2)
        f[t2] *= w[t2, None]
    return f


def nearest_gap(rho: FloatArray, pi: IntArray, active: BoolArray, n: int) -> FloatArray:
    """(n,) each drone's smallest ρ_obs among its active pairs (∞ without one)."""
    gap = np.full(n, np.inf)
    np.minimum.at(gap, pi[active], rho[active])
    return gap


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
