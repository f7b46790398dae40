"""``narrow_slots``: a formation that narrows past obstacles and widens again after.

Every drone steps d, so a follower that detours round an obstacle its slot was dragged
past falls behind: on the shipped formation the rear followers fly 5–9 m out of their
slots for most of the flight, and in a forest up to 30 m. Instead each follower's slot is
pulled in toward its leader, ``leader + (s · offset_xy, offset_z)`` with ``s`` the widest of
:data:`SLOT_SCALES` whose whole way from the leader keeps clear of the obstacles (the
follower then flies close to the leader's own, clear, corridor; heights are kept, so a
stacked column stays apart), and let out again at one planner step a tick once the way is
clear. Near the goal the slots are the formation's own: arriving means arriving in
formation.
"""

from __future__ import annotations

import numpy as np

from apf_mav.core import geometry
from apf_mav.core.geometry import FloatArray, IntArray, Obstacles, PairIndex

__all__ = ["SLOT_FULL_WITHIN", "SLOT_MARGIN_RHO0", "SLOT_SCALES", "clear_scales", "narrowed"]

#: The shares of its horizontal offset a slot may keep, widest first (the last one when
#: nothing is clear).
SLOT_SCALES = (1.0, 0.875, 0.75, 0.625, 0.5, 0.375, 0.25)
#: The way from the leader to a slot is clear when it keeps this many ρ_0 from every
#: obstacle (or as much as the leader itself has, if that is less).
SLOT_MARGIN_RHO0 = 0.5
#: Within this many formation spans (the longest offset) of its goal a leader's followers
#: have their own slots.
SLOT_FULL_WITHIN = 2.0
#: Sample spacing along the way from the leader to a slot (m).
SLOT_SPACING = 0.5


def narrowed(offsets: FloatArray, scale: FloatArray) -> FloatArray:
    """(F, 3) the offsets with their horizontal parts scaled by ``scale`` (F,)."""
    out = offsets.copy()
    out[:, :2] *= scale[:, None]
    return out


def clear_scales(
    leaders: FloatArray,
    offsets: FloatArray,
    *,
    rho_0: float,
    obstacles: Obstacles,
    index: PairIndex,
    groups: IntArray | None,
    slant_max: float,
) -> FloatArray:
    """(F,) for each follower (its leader's position, its offset) the widest of
    :data:`SLOT_SCALES` whose way from the leader is clear (a lower bound of the true
    clearance: the paper distance, capped above the top, over the slant)."""
    f = len(leaders)
    out = np.full(f, SLOT_SCALES[0])
    if f == 0 or len(obstacles) == 0:
        return out
    # A way lies within |offset_xy| across from its leader and no lower than the offset's
    # height, where an obstacle (a cone widens downwards) is widest: the cheap lower bound
    # of near_pairs from the leader lowered there, with the offset added to the reach,
    # finds every obstacle a way could come within the margin of. Only those followers'
    # ways are sampled (most of a flight is in the open).
    comfort = SLOT_MARGIN_RHO0 * rho_0
    flat = np.linalg.norm(offsets[:, :2], axis=1)
    low = leaders - np.column_stack((np.zeros(f), np.zeros(f), np.maximum(-offsets[:, 2], 0.0)))
    pi, pj = index.pairs(low, (float(flat.max()) + comfort) * slant_max, groups)
    if len(pi) == 0:
        return out
    hit = geometry.near_pairs(low, obstacles, pi, pj, flat[pi] + comfort)
    if not hit.any():
        return out
    near = np.zeros(f, dtype=bool)
    near[pi[hit]] = True
    fi, fj = (np.cumsum(near) - 1)[pi[hit]], pj[hit]  # (follower among the near, obstacle)
    pts, count = _ways(leaders[near], offsets[near])
    per = len(pts) // int(near.sum())  # samples per follower, follower-major
    if len(fi) <= DIRECT_PAIRS_PER_SAMPLE * int(near.sum()):
        # each sample with its follower's near obstacles: every pair that can matter
        qi = (fi[:, None] * per + np.arange(per)[None, :]).ravel()
        qj = np.repeat(fj, per)
    else:  # a wide formation in a dense field: the samples' own search finds fewer
        g = None if groups is None else np.repeat(groups[near], per)
        qi, qj = index.pairs(pts, comfort * slant_max, g)
        if len(qi) == 0:
            return out
    out[near] = _widest_clear(pts, count, qi, qj, obstacles, comfort)
    return out


#: A way's samples are paired with their follower's near obstacles directly while that
#: makes at most this many pairs a sample; beyond (a wide formation in a dense field) a
#: neighbour search over the samples finds fewer. Pairs either way adds or leaves out
#: beyond the other's are farther than the margin: the same scales.
DIRECT_PAIRS_PER_SAMPLE = 8


def _ways(leaders: FloatArray, offsets: FloatArray) -> tuple[FloatArray, int]:
    """The samples along each follower's ways to its slot at every share of
    :data:`SLOT_SCALES`, ``count`` a way, SLOT_SPACING apart (the end repeated to pad), as
    (F · k · count, 3) follower-major, and ``count``. Each way has its own samples: a
    follower's scale does not depend on the other formations planned in the same batch."""
    f = len(leaders)
    cand = np.stack([narrowed(offsets, np.full(f, s)) for s in SLOT_SCALES], axis=1)
    length = np.linalg.norm(cand, axis=2)  # (F, k)
    count = max(2, int(np.ceil(float(length.max(initial=0.0)) / SLOT_SPACING)) + 1)
    along = np.arange(count) * SLOT_SPACING
    t = np.minimum(along[None, None, :] / np.maximum(length, 1e-12)[:, :, None], 1.0)
    way = leaders[:, None, None, :] + t[..., None] * cand[:, :, None, :]
    return way.reshape(-1, 3), count


def _widest_clear(
    pts: FloatArray, count: int, qi: IntArray, qj: IntArray, obstacles: Obstacles, comfort: float
) -> FloatArray:
    """(F,) the widest share whose way's samples (:func:`_ways`) all keep ``comfort`` (or
    the leader's own clearance, if less) by the pairs (sample, obstacle) ``qi``, ``qj``."""
    k = len(SLOT_SCALES)
    rho, _ = geometry.paper_distance(pts, obstacles, qi, qj, cap=True)
    lowest = np.full(len(pts), np.inf)
    np.minimum.at(lowest, qi, rho / obstacles.slant[qj])
    bound = lowest.reshape(-1, k, count)
    need = np.minimum(comfort, bound[:, :, :1])  # the leader's own, if less
    clear = (bound >= need - 1e-9).all(axis=2)  # (F, k)
    out = np.full(len(bound), SLOT_SCALES[-1])
    found = clear.any(axis=1)
    out[found] = np.asarray(SLOT_SCALES)[np.argmax(clear, axis=1)[found]]
    return out
