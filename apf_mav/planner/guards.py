"""Two fixes of ``method: robust`` that look ahead of a step: the line of sight to a target
near an obstacle (``goal_line_of_sight``) and the collision guard (``collision_guard``).
"""

from __future__ import annotations

import math

import numpy as np

from apf_mav.core import fields, geometry
from apf_mav.core.geometry import FloatArray, IntArray, Obstacles, PairIndex
from apf_mav.core.jit import kernel
from apf_mav.core.projection import project_halfspaces
from apf_mav.planner.config import PlannerConfig
from apf_mav.planner.state import BoolArray

__all__ = [
    "CLEARANCE_MARGIN",
    "GUARD_PASSES",
    "LOS_COMFORT_RHO0",
    "LOS_RANGE_RHO0",
    "LOS_SPACING",
    "collision_guard",
    "line_of_sight",
    "los_samples",
]

#: The line-of-sight fix looks this many ρ_0 around the target.
LOS_RANGE_RHO0 = 3.0

#: A line of sight is clear at this many rho_0 from every obstacle (or as close as its
#: target is).
LOS_COMFORT_RHO0 = 0.5

#: Sample spacing along a line of sight (m) and the clearance a sample may hide between two:
#: between two samples a straight segment passing a convex surface of radius R dips by at
#: most spacing² / (8 R), so LOS_SPACING_DIP covers R ≥ 0.5 m.
LOS_SPACING = 0.5
LOS_SPACING_DIP = LOS_SPACING**2 / 4.0

#: Rounds of projections the collision guard makes to meet several constraints at once.
GUARD_PASSES = 8

#: Safety margin over ``vehicle_radius`` kept by the collision guard and required along a
#: line of sight (metres).
CLEARANCE_MARGIN = 0.02

#: A constraint of the guard short by no more than this (in D·n) counts as met.
GUARD_TOLERANCE = 1e-12

#: Steps shorter than this are treated as this long by the guard (no division by zero).
STEP_EPS = 1e-12


def los_samples(rho_0: float) -> FloatArray:
    """Fractions 0 … 1 along a line of sight of LOS_RANGE_RHO0 · ρ_0, LOS_SPACING apart."""
    reach = LOS_RANGE_RHO0 * rho_0
    return np.linspace(0.0, 1.0, int(np.ceil(reach / LOS_SPACING)) + 1)


def line_of_sight(
    X: FloatArray,
    T: FloatArray,
    near: BoolArray,
    *,
    config: PlannerConfig,
    obstacles: Obstacles,
    index: PairIndex,
    drone_group: IntArray | None,
    samples: FloatArray,
    slant_max: float,
) -> BoolArray | None:
    """The drones of ``near`` whose straight way in to their target is clear
    (goal_line_of_sight): those within LOS_RANGE_RHO0 · ρ_0 of their target with an
    obstacle within ρ_0 that holds them back, as the planner's step finds them.

    The segment is sampled at ``samples`` (see :func:`los_samples`). A sample's clearance
    is bounded from below by its paper distance (capped above the top) divided by the
    obstacle's slant; the way is clear when every sample's bound is at least
    LOS_COMFORT_RHO0 · rho_0, or the target's own bound if that is smaller (a target may lie
    closer to an obstacle than that, never inside ``vehicle_radius``).
    """
    cfg = config
    if not near.any():
        return None
    idx = np.flatnonzero(near)
    s = samples
    count = len(s)
    pts = (X[idx, None, :] + s[None, :, None] * (T[idx] - X[idx])[:, None, :]).reshape(-1, 3)
    reach = cfg.vehicle_radius + CLEARANCE_MARGIN + LOS_SPACING_DIP
    comfort = max(reach, LOS_COMFORT_RHO0 * cfg.rho_0)
    groups = None if drone_group is None else np.repeat(drone_group[idx], count)
    # Every obstacle that could bring a sample under `comfort` must be seen, whichever
    # pair index (dense or k-d tree) is in use.
    qi, qj = index.pairs(pts, comfort * slant_max + LOS_SPACING_DIP, groups)
    out = np.zeros(len(X), dtype=bool)
    if len(qi) == 0:
        out[idx] = True
        return out
    rho, _ = geometry.paper_distance(pts, obstacles, qi, qj, cap=True)
    scaled = rho / obstacles.slant[qj]
    if index.dense:
        bound = scaled.reshape(len(idx), count, len(obstacles)).min(axis=2)
    else:
        lowest = np.full(len(pts), np.inf)
        np.minimum.at(lowest, qi, scaled)
        bound = lowest.reshape(len(idx), count)
    # The shortcut may come as close to an obstacle as the target itself is, and no closer
    # than LOS_COMFORT_RHO0 · rho_0 otherwise: followers flying past obstacles next to
    # their slots keep their avoidance.
    # A target inside or against an obstacle (a slot the leader dragged into one) has no
    # line of sight at all.
    at_target = bound[:, -1]
    need = np.minimum(comfort, at_target)
    out[idx] = (at_target >= cfg.vehicle_radius) & (bound >= need[:, None]).all(axis=1)
    return out if out.any() else None


def collision_guard(
    X: FloatArray,
    direction: FloatArray,
    step_length: FloatArray,
    rho: FloatArray,
    pi: IntArray,
    pj: IntArray,
    sep: FloatArray,
    di: IntArray,
    dk: IntArray,
    *,
    config: PlannerConfig,
    obstacles: Obstacles,
    capped: bool,
) -> FloatArray:
    """Make the least change to each step that keeps it out of the keep-out zones.

    A step of length s along D changes the clearance c to about c + s (D·n); where that
    would fall below ``vehicle_radius`` + CLEARANCE_MARGIN, D gets just enough of the
    outward normal n to stay there. The same holds between drones, against twice
    ``vehicle_radius`` (each drone keeping half). Several constraints at once (a crevice
    between two obstacles, a neighbour beside a wall) are met by
    :func:`~apf_mav.core.projection.project_halfspaces`.

    ``sep`` is the dense (n, n) separation matrix, or 0 × 0 with the drone pairs ``di``,
    ``dk`` of a pruned search; ``capped``: ρ is finite above the tops
    (``cap_repulsion``), else pairs above a top are checked directly.
    """
    cfg = config
    keep = cfg.vehicle_radius + CLEARANCE_MARGIN
    keep2 = 2.0 * cfg.vehicle_radius + CLEARANCE_MARGIN
    n = len(sep)
    cand = np.empty(len(rho), np.bool_)
    ii = np.empty(n * (n - 1) // 2 if n else len(di), np.intp)
    kk = np.empty_like(ii)
    reach, close, any_cand = _candidates(
        X, step_length, rho, pj, obstacles.slant, sep, di, dk, cfg.step, keep, keep2, capped,
        cand, ii, kk,
    )  # fmt: skip
    if not any_cand:
        return direction
    rows: list[int] = []
    units: list[FloatArray] = []
    gaps: list[float] = []
    keeps: list[float] = []
    if cand.any():
        ci, cj = pi[cand], pj[cand]
        dist, normal = geometry.clearance(X, obstacles, ci, cj)
        for p in np.flatnonzero(dist < reach):
            rows.append(int(ci[p]))
            units.append(normal[p])
            gaps.append(float(dist[p]))
            keeps.append(keep)
    for i, k in zip(ii[:close].tolist(), kk[:close].tolist(), strict=True):
        d = X[i] - X[k]
        dist_ik = geometry.vector_length(d)
        u = d / max(dist_ik, fields.RHO_FLOOR)
        # Each drone keeps half of the margin: both may move in one step.
        rows += [int(i), int(k)]
        units += [u, -u]
        gaps += [0.5 * dist_ik, 0.5 * dist_ik]
        keeps += [0.5 * keep2, 0.5 * keep2]
    if not rows:
        return direction
    who = np.array(rows, dtype=np.intp)
    length = np.maximum(step_length[who], STEP_EPS)
    # The least D·n that ends the step at its keep distance.
    least = (np.array(keeps) - np.array(gaps)) / length
    return project_halfspaces(
        direction, who, np.array(units), least, passes=GUARD_PASSES, tolerance=GUARD_TOLERANCE
    )


@kernel(
    "Tuple((float64, intp, boolean))(float64[:, ::1], float64[::1], float64[::1], intp[::1],"
    " float64[::1], float64[:, ::1], intp[::1], intp[::1], float64, float64, float64, boolean,"
    " boolean[::1], intp[::1], intp[::1])"
)
def _candidates(
    X: FloatArray, step_length: FloatArray, rho: FloatArray, pj: IntArray, slant: FloatArray,
    sep: FloatArray, di: IntArray, dk: IntArray, step: float, keep: float, keep2: float,
    capped: bool, cand: np.ndarray, ii: IntArray, kk: IntArray,
) -> tuple[float, int, bool]:  # fmt: skip
    """:func:`collision_guard`'s candidates: writes ``cand``, the (drone, obstacle) pairs
    whose ρ / slant (a lower bound of the true clearance) is within the reach, ``keep`` plus
    the tick's longest step (a follower catching up steps more than ``step``), or, not
    ``capped``, infinite (above a top), and into the first ``close`` of ``ii``, ``kk`` the
    drone pairs (i < k) within ``keep2`` plus twice that step (of every pair by the dense
    (n, n) separations ``sep``, else, ``sep`` 0 × 0, of ``di``, ``dk``: as many as there are
    pairs). Returns the reach, ``close`` and whether there is any candidate."""
    longest = step
    for i in range(len(step_length)):
        longest = max(longest, step_length[i])
    reach = keep + longest
    found = False
    for p in range(len(rho)):
        cand[p] = rho[p] < reach * slant[pj[p]] or (not capped and math.isinf(rho[p]))
        found = found or cand[p]
    limit = keep2 + 2.0 * longest
    close = 0
    if len(sep):
        for i in range(len(sep)):
            for k in range(i + 1, len(sep)):
                if sep[i, k] < limit:
                    ii[close], kk[close] = i, k
                    close += 1
    else:
        for q in range(len(di)):
            i, k = di[q], dk[q]
            d0 = X[i, 0] - X[k, 0]
            d1 = X[i, 1] - X[k, 1]
            d2 = X[i, 2] - X[k, 2]
            if d0 * d0 + d1 * d1 + d2 * d2 < limit * limit:
                ii[close], kk[close] = i, k
                close += 1
    return reach, close, found or close > 0
