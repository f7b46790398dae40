"""The least change to vectors that puts each of them inside a set of half-spaces.

Both last lines of defence use it: the planner's collision guard on its steps and the
flight's velocity barrier on its setpoints. A constraint ``r`` asks of vector ``rows[r]``
that ``v · normals[r] ≥ least[r]``; a violated one is met by adding just enough of its
(unit) normal. Several constraints on one vector (a crevice between two obstacles, a
neighbour beside a wall) are met by cyclic projection onto the half-spaces, pass after
pass, in the order given, until a pass changes nothing or ``passes`` are spent.
"""

from __future__ import annotations

import numpy as np

from apf_mav.core.geometry import FloatArray, IntArray

__all__ = ["project_halfspaces"]


def project_halfspaces(
    v: FloatArray,
    rows: IntArray,
    normals: FloatArray,
    least: FloatArray,
    *,
    passes: int,
    tolerance: float,
) -> FloatArray:
    """``v`` (n, k) corrected so that ``v[rows[r]] · normals[r] ≥ least[r] − tolerance``.

    Parameters
    ----------
    v : (n, k) the vectors (not modified)
    rows : (c,) the vector each constraint acts on
    normals : (c, k) unit normals, pointing into the allowed half-space
    least : (c,) the least dot product each constraint allows
    passes : at most this many sweeps over the constraints
    tolerance : a constraint short by no more than this counts as met

    Within a sweep each vector's constraints are visited in their order, each against the
    vector as its earlier corrections left it (a Gauss–Seidel sweep). A constraint acts on
    one vector only, so the vectors are independent: the sweep runs over all vectors at
    once, the j-th constraint of every vector in one step, and only over the vectors with
    a violated constraint at the start of the sweep (the others cannot change).
    """
    out: FloatArray = np.array(v, dtype=float, copy=True)
    if len(rows) == 0:
        return out
    slack = np.einsum("ij,ij->i", out[rows], normals) - least
    worst = float(-slack.min())
    if worst <= tolerance:
        return out  # nothing violated: the first sweep would stop at once
    # Screening, exact: a constraint with slack s is never violated while its vector has
    # moved less than s (unit normals), and one never violated is never applied and never
    # makes its vector live. So sweep the constraints within SCREEN × the worst shortfall
    # first; if no vector moved (path length) as far as its nearest one left out, that is
    # the whole sweep's result, else sweep them all.
    near = slack <= SCREEN * worst
    if near.all():
        return _sweep(out, rows, normals, least, passes, tolerance)[0]
    got, path = _sweep(out.copy(), rows[near], normals[near], least[near], passes, tolerance)
    nearest_out = np.full(len(out), np.inf)
    np.minimum.at(nearest_out, rows[~near], slack[~near])
    if (path + SCREEN_SLACK < nearest_out).all():
        return got
    return _sweep(out, rows, normals, least, passes, tolerance)[0]


#: Constraints with a slack within this many times the worst shortfall are swept first.
SCREEN = 4.0
#: Rounding room (in the units of ``least``) kept between a vector's path and the slack of
#: the constraints left out.
SCREEN_SLACK = 1e-9


def _sweep(
    out: FloatArray, rows: IntArray, normals: FloatArray, least: FloatArray, passes: int,
    tolerance: float,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The sweeps of :func:`project_halfspaces` on ``out`` in place; also each vector's
    path length (the sum of its corrections' lengths)."""
    path = np.zeros(len(out))
    # rank[r]: the place of constraint r among its vector's (0 for its first)
    order = np.argsort(rows, kind="stable")
    by_row = rows[order]
    rank = np.empty(len(rows), dtype=np.intp)
    rank[order] = np.arange(len(rows)) - np.searchsorted(by_row, by_row, side="left")
    for _ in range(passes):
        dots = np.einsum("ij,ij->i", out[rows], normals)
        bad = dots < least - tolerance
        if not bad.any():
            break
        live = np.zeros(len(out), dtype=bool)
        live[rows[bad]] = True
        mine = np.flatnonzero(live[rows])  # the constraints of vectors with a violated one
        by_rank = mine[np.argsort(rank[mine], kind="stable")]
        counts = np.bincount(rank[mine])
        start = 0
        for count in counts:  # the j-th constraint of each live vector: distinct vectors
            r = by_rank[start : start + count]
            start += count
            i = rows[r]
            short = least[r] - np.einsum("ij,ij->i", out[i], normals[r])
            fix = short > tolerance
            if fix.any():
                out[i[fix]] += short[fix, None] * normals[r[fix]]
                path[i[fix]] += short[fix]  # distinct vectors: no repeats
    return out, path
