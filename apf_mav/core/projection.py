"""The least change to vectors that puts each of them inside a set of half-spaces.

Both last lines of defence use it: the planner's collision guard on its steps and the
flight's velocity barrier on its setpoints. A constraint ``r`` asks of vector ``rows[r]``
that ``v · normals[r] ≥ least[r]``; a violated one is met by adding just enough of its
(unit) normal. Several constraints on one vector (a crevice between two obstacles, a
neighbour beside a wall) are met by cyclic projection onto the half-spaces, pass after
pass, in the order given, until a pass changes nothing or ``passes`` are spent.

A constraint may also act on the difference of two vectors, ``(v[rows[r]] − v[others[r]]) ·
normals[r] ≥ least[r]`` (two vehicles' relative motion): it is met by the least change to
the pair, half of the normal's correction to each.
"""

from __future__ import annotations

import numpy as np

from apf_mav.core.geometry import FloatArray, IntArray
from apf_mav.core.jit import as_kernel_array, kernel

__all__ = ["project_halfspaces"]


def project_halfspaces(
    v: FloatArray,
    rows: IntArray,
    normals: FloatArray,
    least: FloatArray,
    *,
    passes: int,
    tolerance: float,
    others: IntArray | None = None,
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
    others : (c,) for a constraint on a difference, the vector subtracted; −1 (and
        ``None`` for all) where a constraint acts on ``rows[r]`` alone

    Within a sweep each vector's constraints are visited in their order, each against the
    vector as its earlier corrections left it (a Gauss–Seidel sweep); the sweeps stop when
    one starts with every constraint met.
    """
    out = as_kernel_array(v).copy()
    if len(rows) == 0:
        return out
    _sweeps(
        out,
        as_kernel_array(rows, np.intp),
        as_kernel_array(np.full(len(rows), -1) if others is None else others, np.intp),
        as_kernel_array(normals),
        as_kernel_array(least),
        int(passes),
        float(tolerance),
    )
    return out


@kernel("float64(float64[:, ::1], intp, intp, float64[:, ::1], intp, int64)")
def _dot(out: FloatArray, i: int, o: int, normals: FloatArray, r: int, k: int) -> float:
    """Constraint ``r``'s left side: (out[i] − out[o]) · normals[r], or out[i] · normals[r]
    for ``o`` < 0."""
    dot = 0.0
    for j in range(k):
        dot += out[i, j] * normals[r, j]
        if o >= 0:
            dot -= out[o, j] * normals[r, j]
    return dot


@kernel(
    "void(float64[:, ::1], intp[::1], intp[::1], float64[:, ::1], float64[::1], int64, float64)"
)
def _sweeps(
    out: FloatArray, rows: IntArray, others: IntArray, normals: FloatArray,
    least: FloatArray, passes: int, tolerance: float,
) -> None:  # fmt: skip
    """The sweeps of :func:`project_halfspaces`, on ``out`` in place. A sweep visits only
    the constraints of vectors that had one violated at its start, or that a constraint on
    a pair has moved since: the others are met and stay met, since a constraint acts on
    its own vectors only."""
    k = out.shape[1]
    live = np.zeros(out.shape[0], dtype=np.bool_)
    for _ in range(passes):
        live.fill(False)
        violated = False
        for r in range(len(rows)):
            if _dot(out, rows[r], others[r], normals, r, k) < least[r] - tolerance:
                live[rows[r]] = True
                if others[r] >= 0:
                    live[others[r]] = True
                violated = True
        if not violated:
            return
        for r in range(len(rows)):
            i, o = rows[r], others[r]
            if not (live[i] or (o >= 0 and live[o])):
                continue
            short = least[r] - _dot(out, i, o, normals, r, k)
            if short <= tolerance:
                continue
            if o < 0:
                for j in range(k):
                    out[i, j] += short * normals[r, j]
            else:  # the least change to the pair: half each (|(n, −n)|² = 2)
                for j in range(k):
                    out[i, j] += 0.5 * short * normals[r, j]
                    out[o, j] -= 0.5 * short * normals[r, j]
                live[i] = live[o] = True  # the rest of the sweep must see both move
