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

import math

import numpy as np

from apf_mav.core import geometry, jit
from apf_mav.core.geometry import FloatArray, IntArray, Obstacles, PairIndex
from apf_mav.core.jit import as_kernel_array, kernel

__all__ = [
    "SLOT_FULL_WITHIN",
    "SLOT_MARGIN_RHO0",
    "SLOT_SCALES",
    "SLOT_SEPARATION",
    "SLOT_SEPARATION_MARGIN",
    "clear_scales",
    "floor_scales",
    "look_ahead",
    "narrowed",
    "shared_scales",
    "together",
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
#: The run of a way's samples paired with an obstacle reaches this much (m, × the slant)
#: beyond the margin, and one sample beyond at each end: slack against rounding only.
SLOT_PAD = 0.25
#: The ways are found near obstacles from points this far apart (m) along each follower's
#: widest way (the narrower ones lie on it, horizontally).
WAY_PROBE_SPACING = 4.0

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


@kernel(
    "void(float64[:, ::1], float64[:, ::1], intp[::1], float64[::1], float64, float64[:, ::1])"
)
def look_ahead(
    positions: FloatArray, previous: FloatArray, lead: IntArray, widest: FloatArray,
    least: float, out: FloatArray,
) -> None:  # fmt: skip
    """Writes into ``out`` (2F, 3) ``narrow_together``'s two points per follower q, whose
    ways are sampled: its leader ``lead[q]`` now (rows 0 … F − 1) and ``widest[q]`` (its
    formation's widest horizontal offset) ahead of it along its last step (rows F …), from
    ``previous`` (nan before its first) to ``positions``; at the leader itself where it
    moved less than ``least`` (at rest, a position's jitter is no heading)."""
    f = len(lead)
    for q in range(f):
        i = lead[q]
        d0, d1, d2 = 0.0, 0.0, 0.0
        if not np.isnan(previous[i, 0]):
            d0 = positions[i, 0] - previous[i, 0]
            d1 = positions[i, 1] - previous[i, 1]
            d2 = positions[i, 2] - previous[i, 2]
        length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        reach = widest[q] / length if length >= max(least, 1e-12) else 0.0
        out[q, 0], out[q, 1], out[q, 2] = positions[i, 0], positions[i, 1], positions[i, 2]
        out[f + q, 0] = positions[i, 0] + d0 * reach
        out[f + q, 1] = positions[i, 1] + d1 * reach
        out[f + q, 2] = positions[i, 2] + d2 * reach


@kernel(
    "Tuple((float64[:, ::1], float64[::1]))(float64[:, ::1], float64[:, ::1], float64[:, ::1],"
    " intp[::1], intp[::1], float64[::1], float64[::1], float64[::1], float64[::1],"
    " float64[::1], float64)"
)
def shared_scales(
    positions: FloatArray, goals: FloatArray, offsets: FloatArray, follower: IntArray,
    lead: IntArray, clear: FloatArray, previous: FloatArray, floor: FloatArray,
    widest: FloatArray, span: FloatArray, step: float,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """``narrow_together``: every drone's offset this step and its share (n,) (1 for
    leaders), from the mission's ``offsets`` (n, 3), for the followers ``follower`` (F,)
    of leaders ``lead`` with ``clear`` (2F,) the shares their ways allow from the leader
    and from ahead of it (:func:`look_ahead`), ``previous`` (n,) the shares of the last
    step, ``floor`` (n,) each leader's least (:func:`floor_scales`), ``widest`` and
    ``span`` (F,) their formation's widest horizontal and longest offsets.

    One share per leader: the least its followers need now and ahead, never under its
    floor, changed by at most ``step`` a tick at its widest slot, in as out (the followers
    can follow it); within SLOT_FULL_WITHIN spans of its goal it only widens."""
    n, f = len(positions), len(follower)
    need = np.ones(n)
    was = np.ones(n)
    for q in range(f):
        i = lead[q]
        need[i] = min(need[i], clear[q], clear[f + q])
        was[i] = min(was[i], previous[follower[q]])
    out = offsets.copy()
    scales = np.ones(n)
    for q in range(f):
        i = lead[q]
        rate = step / widest[q]
        grown = min(was[i] + rate, 1.0)
        share = max(min(max(need[i], was[i] - rate), grown), floor[i])
        g0 = positions[i, 0] - goals[i, 0]
        g1 = positions[i, 1] - goals[i, 1]
        g2 = positions[i, 2] - goals[i, 2]
        home = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2) <= SLOT_FULL_WITHIN * span[q]
        scale = grown if home else share
        w = follower[q]
        scales[w] = scale
        out[w, 0] *= scale
        out[w, 1] *= scale
    return out, scales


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
    comfort = SLOT_MARGIN_RHO0 * rho_0
    fi, fj = _way_pairs(leaders, offsets, comfort, obstacles, index, groups, slant_max)
    if len(fi) == 0:
        return np.full(f, SLOT_SCALES[0])
    return geometry.clear_shares(
        as_kernel_array(leaders), as_kernel_array(offsets), fi, fj, obstacles.center,
        obstacles.rim, obstacles.slope, obstacles.height, obstacles.slant, comfort,
        as_kernel_array(np.ones(f, bool) if relieved is None else relieved, np.bool_),
        _SCALES, SLOT_SPACING, SLOT_PAD,
    )  # fmt: skip


_SCALES = np.asarray(SLOT_SCALES)


def together(
    ways: FloatArray, twice: FloatArray, positions: FloatArray, goals: FloatArray,
    offsets: FloatArray, follower: IntArray, lead: IntArray, previous: FloatArray,
    floor: FloatArray, widest: FloatArray, span: FloatArray, *, step: float, rho_0: float,
    obstacles: Obstacles, index: PairIndex, groups: IntArray | None, slant_max: float,
    relieved: np.ndarray,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """``narrow_together`` in one call: :func:`shared_scales` of the shares found as
    :func:`clear_scales` finds them, for the ways from ``ways`` (:func:`look_ahead`'s
    points) along ``twice``, the followers' offsets twice over (from the leader, from
    ahead)."""
    comfort = SLOT_MARGIN_RHO0 * rho_0
    fi, fj = _way_pairs(ways, twice, comfort, obstacles, index, groups, slant_max)
    out, scales = np.empty(offsets.shape), np.empty(len(offsets))
    _together(
        ways, twice, fi, fj, obstacles.center, obstacles.rim, obstacles.slope,
        obstacles.height, obstacles.slant, comfort, relieved, _SCALES, SLOT_SPACING, SLOT_PAD,
        positions, goals, offsets, follower, lead, previous, floor, widest, span, step, out,
        scales,
    )  # fmt: skip
    return out, scales


@kernel(
    "void(float64[:, ::1], float64[:, ::1], intp[::1], intp[::1], float64[:, ::1],"
    " float64[::1], float64[::1], float64[::1], float64[::1], float64, boolean[::1],"
    " float64[::1], float64, float64, float64[:, ::1], float64[:, ::1], float64[:, ::1],"
    " intp[::1], intp[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64,"
    " float64[:, ::1], float64[::1])"
)
def _together(
    ways: FloatArray, twice: FloatArray, fi: IntArray, fj: IntArray, center: FloatArray,
    rim: FloatArray, slope: FloatArray, height: FloatArray, slant: FloatArray, comfort: float,
    relieved: np.ndarray, scales: FloatArray, spacing: float, pad: float,
    positions: FloatArray, goals: FloatArray, offsets: FloatArray, follower: IntArray,
    lead: IntArray, previous: FloatArray, floor: FloatArray, widest: FloatArray,
    span: FloatArray, step: float, out: FloatArray, shares: FloatArray,
) -> None:  # fmt: skip
    """:func:`together`'s kernel: :func:`shared_scales`' offsets and shares, written into
    ``out`` and ``shares``."""
    clear = geometry.clear_shares(
        ways, twice, fi, fj, center, rim, slope, height, slant, comfort, relieved, scales,
        spacing, pad,
    )  # fmt: skip
    moved, share = shared_scales(
        positions, goals, offsets, follower, lead, clear, previous, floor, widest, span, step
    )
    jit.put_rows(out, moved)
    jit.put_values(shares, share)


def _way_pairs(
    leaders: FloatArray, offsets: FloatArray, comfort: float, obstacles: Obstacles,
    index: PairIndex, groups: IntArray | None, slant_max: float,
) -> tuple[IntArray, IntArray]:  # fmt: skip
    """The (way, obstacle) pairs :func:`~apf_mav.core.geometry.clear_shares` samples, as
    kernel arrays: none without ways or obstacles."""
    if len(leaders) == 0 or len(obstacles) == 0:
        return _NO_PAIRS, _NO_PAIRS
    if index.dense:  # every pair, as kernel arrays already
        return index.all_pairs(len(leaders))
    fi, fj = _near_ways(leaders, offsets, comfort * slant_max, index, groups)
    return as_kernel_array(fi, np.intp), as_kernel_array(fj, np.intp)


_NO_PAIRS = np.zeros(0, dtype=np.intp)


def _near_ways(
    leaders: FloatArray, offsets: FloatArray, reach: float, index: PairIndex,
    groups: IntArray | None,
) -> tuple[IntArray, IntArray]:  # fmt: skip
    """(follower, obstacle) pairs, each once, whose widest way (the horizontal segment from
    the leader to its whole offset, at its lowest height) may pass within ``reach`` plus
    the pad of the obstacle (a superset: every share's way lies on it)."""
    f, m = len(leaders), len(index.obs)
    if index.dense:
        return index.all_pairs(f)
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
