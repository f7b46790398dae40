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

__all__ = [
    "SLOT_FULL_WITHIN",
    "SLOT_MARGIN_RHO0",
    "SLOT_SCALES",
    "SLOT_SEPARATION",
    "SLOT_SEPARATION_MARGIN",
    "clear_scales",
    "floor_scales",
    "narrowed",
]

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
#: ``narrow_together``: two slots of a narrowed formation (or a slot and its leader) stay
#: the flight's ``min_separation`` plus this apart (m), as the separation barrier holds
#: vehicles off each other by more than ``min_separation``; SLOT_SEPARATION without one.
SLOT_SEPARATION_MARGIN = 0.5
SLOT_SEPARATION = 2.0


def floor_scales(
    offsets: FloatArray, leader_of: IntArray, is_follower: np.ndarray, separation: FloatArray
) -> FloatArray:
    """(n,) per leader (its row; 1 elsewhere) the narrowest of :data:`SLOT_SCALES` at which
    every two of its formation's slots, the leader's own included, are at least
    ``separation`` (its row's) apart, or as far apart as at full scale where that is less.
    The horizontal parts scale, the heights stay: a distance only shrinks with the share."""
    out = np.ones(len(offsets))
    for lead in np.unique(leader_of[is_follower]):
        members = np.flatnonzero((leader_of == lead) & is_follower)
        rows = np.vstack([np.zeros((1, 3)), offsets[members]])  # the leader's slot first
        full = np.linalg.norm(rows[:, None] - rows[None], axis=2)
        need = np.minimum(full, float(separation[lead])) - 1e-9
        for s in sorted(SLOT_SCALES):
            scaled = rows.copy()
            scaled[:, :2] *= s
            if (np.linalg.norm(scaled[:, None] - scaled[None], axis=2) >= need).all():
                out[lead] = s
                break
    return out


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
    relieved: np.ndarray | None = None,
) -> FloatArray:
    """(F,) for each follower (its leader's position, its offset) the widest of
    :data:`SLOT_SCALES` whose way from the leader is clear (a lower bound of the true
    clearance: the paper distance, capped above the top, over the slant). A way keeps the
    margin, or as much as its leader has where that is less; ``relieved`` (F,) False: the
    whole margin (a point the leader is not at yet, which may lie inside an obstacle).

    Only the samples that can come within the margin of an obstacle are evaluated: a
    sample farther across from an obstacle's axis than its widest radius along the way plus
    the margin (× its slant) keeps the margin (the paper distance is at least the horizontal
    gap to that radius, capped or not), so each (way, obstacle) pair keeps the run of its
    samples inside that circle, and most of a flight, in the open, evaluates none."""
    f = len(leaders)
    out = np.full(f, SLOT_SCALES[0])
    if f == 0 or len(obstacles) == 0:
        return out
    comfort = SLOT_MARGIN_RHO0 * rho_0
    fi, fj = _near_ways(leaders, offsets, comfort * slant_max, index, groups)
    if len(fi) == 0:
        return out
    k = len(SLOT_SCALES)
    cand = np.stack([narrowed(offsets, np.full(f, s)) for s in SLOT_SCALES], axis=1)  # (F, k, 3)
    length = np.maximum(np.linalg.norm(cand, axis=2), 1e-12)  # (F, k)
    # every (follower, obstacle) pair once per share: the way of share s is the segment from
    # the leader to the leader + cand[f, s]; the circle its samples must stay out of
    wf, wj = np.repeat(fi, k), np.repeat(fj, k)
    ws = np.tile(np.arange(k), len(fi))
    zlow = leaders[wf, 2] + np.minimum(offsets[wf, 2], 0.0)
    widest = obstacles.rim[wj] + obstacles.slope[wj] * np.minimum(zlow - obstacles.height[wj], 0)
    r = widest + (comfort + SLOT_PAD) * obstacles.slant[wj]
    d = leaders[wf, :2] - obstacles.center[wj]
    c = cand[wf, ws, :2]
    a = np.einsum("ij,ij->i", c, c)
    b = np.einsum("ij,ij->i", d, c)
    e = np.einsum("ij,ij->i", d, d) - r * r
    disc = b * b - a * e
    flat = a < 1e-18  # a straight-up way: every sample at the leader's xy
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.maximum(disc, 0.0))
        t1 = np.where(flat, 0.0, (-b - root) / a)
        t2 = np.where(flat, 1.0, (-b + root) / a)
    inside = np.where(flat, e < 0, disc > 0) & (t2 >= 0.0) & (t1 <= 1.0)
    if not inside.any():
        return out
    wf, wj, ws = wf[inside], wj[inside], ws[inside]
    span = length[wf, ws] / SLOT_SPACING  # the way's samples: t = min(k / span, 1)
    last = np.ceil(span).astype(np.intp)  # the first sample at the slot itself
    k0 = np.clip(np.floor(np.clip(t1[inside], 0.0, 1.0) * span).astype(np.intp) - 1, 0, last)
    k1 = np.clip(np.ceil(np.clip(t2[inside], 0.0, 1.0) * span).astype(np.intp) + 1, 0, last)
    runs = k1 - k0 + 1
    pair = np.repeat(np.arange(len(runs)), runs)
    ks = k0[pair] + np.arange(int(runs.sum())) - np.repeat(np.cumsum(runs) - runs, runs)
    pf, ps, pj = wf[pair], ws[pair], wj[pair]
    # the samples exactly as a whole way's would be: leader + min(k · spacing / |cand|, 1) · cand
    t = np.minimum(ks * SLOT_SPACING / length[pf, ps], 1.0)
    pts = leaders[pf] + t[:, None] * cand[pf, ps]
    every = np.arange(len(pts))
    rho, _ = geometry.paper_distance(pts, obstacles, every, pj, cap=True)
    bound = rho / obstacles.slant[pj]
    way = pf * k + ps
    # the leader's own clearance (sample 0 of every way) where it is less than the margin
    need = np.full(f * k, comfort)
    at_leader = ks == 0
    if relieved is not None:
        at_leader &= relieved[pf]
    np.minimum.at(need, way[at_leader], bound[at_leader])
    lowest = np.full(f * k, np.inf)
    np.minimum.at(lowest, way, bound)
    clear = (lowest >= need - 1e-9).reshape(f, k)
    found = clear.any(axis=1)
    out[:] = SLOT_SCALES[-1]
    out[found] = np.asarray(SLOT_SCALES)[np.argmax(clear, axis=1)[found]]
    return out


#: The run of a way's samples paired with an obstacle reaches this much (m, × the slant)
#: beyond the margin, and one sample beyond at each end: slack against rounding only.
SLOT_PAD = 0.25
#: The ways are found near obstacles from points this far apart (m) along each follower's
#: widest way (the narrower ones lie on it, horizontally).
WAY_PROBE_SPACING = 4.0


def _near_ways(
    leaders: FloatArray, offsets: FloatArray, reach: float, index: PairIndex,
    groups: IntArray | None,
) -> tuple[IntArray, IntArray]:  # fmt: skip
    """(follower, obstacle) pairs, each once, whose widest way (the horizontal segment from
    the leader to its whole offset, at its lowest height) may pass within ``reach`` plus
    the pad of the obstacle (a superset: every share's way lies on it)."""
    f, m = len(leaders), len(index.obs)
    if index.dense:
        return geometry.dense_pairs(f, m)
    flat = np.linalg.norm(offsets[:, :2], axis=1)
    probes = np.ceil(flat / WAY_PROBE_SPACING).astype(np.intp) + 1  # ends included
    who = np.repeat(np.arange(f), probes)
    u = (np.arange(int(probes.sum())) - np.repeat(np.cumsum(probes) - probes, probes)) / (
        np.maximum(probes[who] - 1, 1)
    )
    low = leaders[who].copy()
    low[:, :2] += u[:, None] * offsets[who, :2]
    low[:, 2] += np.minimum(offsets[who, 2], 0.0)
    step = flat[who] / np.maximum(probes[who] - 1, 1)  # ≤ WAY_PROBE_SPACING
    qi, qj = index.pairs(
        low, reach + SLOT_PAD * float(index.obs.slant.max()) + 0.5 * float(step.max(initial=0)),
        None if groups is None else groups[who],
    )  # fmt: skip
    key = np.unique(who[qi] * m + qj)
    return key // m, key % m
