"""The velocity barrier: the flight's last line of defence, at the level of setpoints.

The planner's collision guard plans steps of ``planner.step`` on ideal kinematics; a
vehicle moves speed/rate_hz per tick and lags its setpoint, so the flight keeps its own
margin: toward an obstacle a vehicle may close at most (clearance − keep) / BARRIER_TIME_S
with keep = vehicle_radius + OBSTACLE_MARGIN, and it moves away where it is closer than
keep; between two vehicles the same with keep = min_separation + SEPARATION_MARGIN, each
vehicle taking half. The approach this allows is first order with time constant
BARRIER_TIME_S, in series with the airframe's own velocity lag τ: it does not overshoot for
BARRIER_TIME_S ≥ 4τ. At 0.5 s, PX4-like lag (τ = 0.35 s, the mock's default airframe) took
followers to 0.17 m of a cylinder.
"""

from __future__ import annotations

import numpy as np

from apf_mav.core import geometry
from apf_mav.core.geometry import FloatArray, Obstacles
from apf_mav.core.projection import project_halfspaces

__all__ = [
    "BARRIER_PASSES",
    "BARRIER_TIME_S",
    "OBSTACLE_MARGIN",
    "SEPARATION_MARGIN",
    "safety_barrier",
]

BARRIER_TIME_S = 1.5
OBSTACLE_MARGIN = 0.3
SEPARATION_MARGIN = 0.3
#: Sweeps of the projection over the barrier's constraints.
BARRIER_PASSES = 4
#: A barrier constraint short by no more than this (m/s) counts as met.
BARRIER_TOLERANCE = 1e-9
#: Obstacles are considered out to keep + this many barrier times of the fleet's top speed;
#: vehicles out to keep + SEPARATION_REACH (m).
BARRIER_REACH_TIMES = 3.0
SEPARATION_REACH = 2.0
#: Two vehicles closer than this (m) have no direction between them: the normal is taken
#: over a distance this long instead.
SAME_POINT = 1e-9


def safety_barrier(
    v: FloatArray,
    positions: FloatArray,
    obstacles: Obstacles,
    vehicle_radius: float,
    min_separation: float,
    active: np.ndarray | None = None,
) -> FloatArray:
    """The least change to ENU velocities (n, 3) that keeps every vehicle's approach to
    obstacles and to the other vehicles within the barrier.

    Constraints ``v_i · n ≥ (keep − gap) / T`` (n the outward normal) are met by
    :func:`~apf_mav.core.projection.project_halfspaces`. ``active`` (n,) marks the vehicles
    commanded; the others are only kept away from (an active vehicle then takes the whole
    separation constraint itself).
    """
    n = len(positions)
    on = np.ones(n, dtype=bool) if active is None else active
    keep_o = vehicle_radius + OBSTACLE_MARGIN
    top_speed = float(np.max(np.linalg.norm(v, axis=1), initial=0.0))
    reach = keep_o + BARRIER_REACH_TIMES * BARRIER_TIME_S * top_speed
    idx: list[np.ndarray] = []  # per constraint: the vehicle, its unit normal, the least v·n
    units: list[FloatArray] = []
    least: list[FloatArray] = []
    if len(obstacles):
        pi, pj = geometry.dense_pairs(n, len(obstacles))
        dist, normal = geometry.clearance(positions, obstacles, pi, pj)
        near = (dist < reach) & on[pi]
        idx.append(pi[near])
        units.append(normal[near])
        least.append((keep_o - dist[near]) / BARRIER_TIME_S)
    keep_s = min_separation + SEPARATION_MARGIN
    if n > 1:
        diff = positions[:, None, :] - positions[None, :, :]
        d = np.linalg.norm(diff, axis=2)
        ii, kk = np.nonzero(np.triu(d < keep_s + SEPARATION_REACH, 1))
        if len(ii):
            u = diff[ii, kk] / np.maximum(d[ii, kk], SAME_POINT)[:, None]
            need = (keep_s - d[ii, kk]) / BARRIER_TIME_S
            share = np.where(on[ii] & on[kk], 0.5, 1.0) * need  # each takes half if both fly
            for a, sign, mask in ((ii, 1.0, on[ii]), (kk, -1.0, on[kk])):
                idx.append(a[mask])
                units.append(sign * u[mask])
                least.append(share[mask])
    if not idx:
        return v
    who = np.concatenate(idx)
    if len(who) == 0:
        return v
    return project_halfspaces(
        v,
        who,
        np.concatenate(units),
        np.concatenate(least),
        passes=BARRIER_PASSES,
        tolerance=BARRIER_TOLERANCE,
    )
