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
from apf_mav.core.jit import kernel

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
    vector as its earlier corrections left it (a Gauss–Seidel sweep); the sweeps stop when
    one starts with every constraint met.
    """
    out = np.array(v, dtype=np.float64, order="C", copy=True)
    if len(rows) == 0:
        return out
    _sweeps(
        out,
        np.ascontiguousarray(rows, dtype=np.intp),
        np.ascontiguousarray(normals, dtype=np.float64),
        np.ascontiguousarray(least, dtype=np.float64),
        int(passes),
        float(tolerance),
    )
    return out


@kernel("void(float64[:, ::1], intp[::1], float64[:, ::1], float64[::1], int64, float64)")
def _sweeps(
    out: FloatArray, rows: IntArray, normals: FloatArray, least: FloatArray, passes: int,
    tolerance: float,
) -> None:  # fmt: skip
    """The sweeps of :func:`project_halfspaces`, on ``out`` in place. A sweep visits only
    the vectors with a constraint violated at its start: the others cannot change, since
    a constraint acts on its own vector only."""
    k = out.shape[1]
    live = np.zeros(out.shape[0], dtype=np.bool_)
    for _ in range(passes):
        live[:] = False
        violated = False
        for r in range(len(rows)):
            i = rows[r]
            dot = 0.0
            for j in range(k):
                dot += out[i, j] * normals[r, j]
            if dot < least[r] - tolerance:
                live[i] = True
                violated = True
        if not violated:
            return
        for r in range(len(rows)):
            i = rows[r]
            if not live[i]:
                continue
            dot = 0.0
            for j in range(k):
                dot += out[i, j] * normals[r, j]
            short = least[r] - dot
            if short > tolerance:
                for j in range(k):
                    out[i, j] += short * normals[r, j]
