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

    Within a sweep the constraints are visited in order, each against the vector as the
    earlier corrections left it (a Gauss–Seidel sweep). A vectorised check first finds the
    constraints that are violated; only those, and the ones whose vector an earlier
    constraint of the same sweep corrected, can need a correction, so only they are visited.
    """
    out: FloatArray = np.array(v, dtype=float, copy=True)
    if len(rows) == 0:
        return out
    for _ in range(passes):
        dots = np.einsum("ij,ij->i", out[rows], normals)
        bad = dots < least - tolerance
        if not bad.any():
            break
        touched = np.zeros(len(out), dtype=bool)
        for r in range(int(np.argmax(bad)), len(rows)):
            i = int(rows[r])
            if not (bad[r] or touched[i]):
                continue
            dot = float(out[i] @ normals[r])
            if dot < least[r] - tolerance:
                out[i] += (least[r] - dot) * normals[r]
                touched[i] = True
    return out
