"""Local minima: detection and the escapes.

Detection
    The paper's test is |U_all(t+1) − U_all(t)| < U_min. At a fixed step d a trapped drone
    bounces between two points and ΔU alternates without getting small, so ``robust`` adds a
    *progress detector*: a drone whose net displacement over the last ``trap_window`` metres
    flown is below ``trap_ratio`` of that distance is trapped. Both are distance-based and
    evaluated on fresh samples only, so offline and in flight they mean the same
    (docs/design.md §4.10).

Type 1 (one obstacle within ρ_0)
    The obstacle's repulsive force is rotated about the vertical by ±θ, θ = arcsin(r_j/ρ),
    keeping its magnitude; ρ is read as the distance to the axis (the tangent half-angle,
    docs/design.md §4.5). Side rule: the drone passes the obstacle on the side away from the
    obstacle's axis as seen on the line drone → target, i.e. the rotation sign is the sign of
    cross_z(X_g − X, C − X) (+1, counter-clockwise, when the axis is exactly on the line).
    The paper gives no duration: the escape lasts ``escape_distance`` metres flown.

Type 2 (several obstacles within ρ_0)
    F_obs = Σ_j F_obs^j · ρ_j / Σ_k ρ_k over the obstacles within ρ_0 (ρ = ∞ outside,
    docs/design.md §4.7). NOTE the paper's own contradiction: the text says closer obstacles get
    priority, but weights ρ_j/Σρ favour *farther* ones. ``paper`` implements the formula as
    written.

Tangent escape (``robust``'s ``tangent_escape``)
    Boundary following: the drone flies along the horizontal tangent of the total
    repulsion (side chosen with the same rule as Type 1), held near ρ_0/2 from the nearest
    surface, until it has flown ``escape_distance``, is closer to its target than where it
    was trapped, and the way to the target no longer points into the obstacles.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from apf_mav.core.fields import RHO_FLOOR
from apf_mav.core.geometry import FloatArray
from apf_mav.core.jit import as_kernel_array, kernel

#: Escape kinds recorded in the planner state.
NONE, TYPE1, TYPE2, TANGENT, CLIMB = 0, 1, 2, 3, 4
ESCAPE_NAMES = {NONE: "none", TYPE1: "type1", TYPE2: "type2", TANGENT: "tangent", CLIMB: "climb"}

#: Horizontal vectors shorter than this have no direction.
DIR_EPS = 1e-12


def rotate_z(vectors: FloatArray, angles: FloatArray) -> FloatArray:
    """Rotate (k, 3) vectors about the vertical by (k,) angles (counter-clockwise > 0;
    broadcast)."""
    v = as_kernel_array(vectors)
    return _rotate_z(v, as_kernel_array(np.broadcast_to(angles, (len(v),))))


@kernel("UniTuple(float64, 2)(float64, float64, float64)")
def rotate_z_at(x: float, y: float, angle: float) -> tuple[float, float]:
    """The horizontal part (x, y) of a vector rotated about the vertical by ``angle``."""
    c, s = math.cos(angle), math.sin(angle)
    return c * x - s * y, s * x + c * y


@kernel("float64[:, ::1](float64[:, ::1], float64[::1])")
def _rotate_z(vectors: FloatArray, angles: FloatArray) -> FloatArray:
    out = vectors.copy()
    for k in range(len(vectors)):
        out[k, 0], out[k, 1] = rotate_z_at(vectors[k, 0], vectors[k, 1], angles[k])
    return out


def type1_angle(rho_axis: FloatArray, radius_at_z: FloatArray) -> FloatArray:
    """θ = arcsin(r_j / ρ_axis), ρ_axis the horizontal distance to the axis (≥ r inside: π/2;
    broadcast)."""
    a, r = np.broadcast_arrays(np.asarray(rho_axis, dtype=float), np.asarray(radius_at_z, float))
    out: FloatArray = _type1_angles(as_kernel_array(a.ravel()), as_kernel_array(r.ravel()))
    return out.reshape(a.shape)


@kernel("float64(float64, float64)")
def type1_angle_at(rho_axis: float, radius_at_z: float) -> float:
    """:func:`type1_angle` of one pair (a negative radius, above a cone's apex: 0)."""
    return math.asin(min(max(radius_at_z / max(rho_axis, DIR_EPS), 0.0), 1.0))


@kernel("float64[::1](float64[::1], float64[::1])")
def _type1_angles(rho_axis: FloatArray, radius_at_z: FloatArray) -> FloatArray:
    out = np.empty(len(rho_axis))
    for k in range(len(rho_axis)):
        out[k] = type1_angle_at(rho_axis[k], radius_at_z[k])
    return out


def side_sign(positions: FloatArray, targets: FloatArray, centers: FloatArray) -> FloatArray:
    """±1 per drone: sign of cross_z(X_g − X, C − X), +1 when zero (see module docs)."""
    gx, gy = targets[:, 0] - positions[:, 0], targets[:, 1] - positions[:, 1]
    cx, cy = centers[:, 0] - positions[:, 0], centers[:, 1] - positions[:, 1]
    cross = gx * cy - gy * cx
    return np.where(cross < 0, -1.0, 1.0)


def type2_weights(rho: FloatArray, pi: np.ndarray, n: int, active: np.ndarray) -> FloatArray:
    """The paper's weights ρ_j / Σ_k ρ_k over active pairs of each drone (0 for inactive)."""
    return _type2_weights(
        as_kernel_array(rho), as_kernel_array(pi, np.intp), int(n),
        as_kernel_array(active, np.bool_),
    )  # fmt: skip


@kernel("float64[::1](float64[::1], intp[::1], intp, boolean[::1])")
def _type2_weights(rho: FloatArray, pi: NDArray[np.intp], n: int, active: np.ndarray) -> FloatArray:
    # Floored like the potentials: inside an obstacle (ρ ≤ 0) a weight must not turn negative
    # and flip that obstacle's push inwards.
    total = np.zeros(n)
    for p in range(len(rho)):
        if pi[p] < 0 or pi[p] >= n:
            raise IndexError("type2_weights: a pair's drone index is out of range")
        if active[p]:
            total[pi[p]] += max(rho[p], RHO_FLOOR)
    out = np.zeros(len(rho))
    for p in range(len(rho)):
        if active[p] and total[pi[p]] > 0:
            out[p] = max(rho[p], RHO_FLOOR) / total[pi[p]]
    return out


def tangent_direction(
    repulsion: FloatArray,
    sign: FloatArray,
    nearest_gap: FloatArray,
    keep: float,
) -> FloatArray:
    """Boundary-following direction (k, 3) (horizontal, not normalised).

    Parameters
    ----------
    repulsion : (k, 3) total obstacle repulsion; its horizontal part is the outward normal
    sign : (k,) ±1, the side (+1: normal rotated counter-clockwise by 90°)
    nearest_gap : (k,) paper distance to the nearest active obstacle
    keep : the distance from the surface the escape holds (ρ_0 / 2)
    """
    rep = as_kernel_array(repulsion)
    k = len(rep)
    return _tangents(
        rep, as_kernel_array(np.broadcast_to(sign, (k,))),
        as_kernel_array(np.broadcast_to(nearest_gap, (k,))), float(keep),
    )  # fmt: skip


@kernel("UniTuple(float64, 2)(float64, float64, float64, float64, float64)")
def tangent_at(nx: float, ny: float, sign: float, gap: float, keep: float) -> tuple[float, float]:
    """:func:`tangent_direction` of one drone: (x, y) from its repulsion's ``nx, ny``."""
    norm = math.hypot(nx, ny)
    inv = 1.0 / norm if norm > DIR_EPS else 0.0
    nx, ny = nx * inv, ny * inv
    # Push out when closer than `keep`, pull in when farther: holds the boundary.
    c = min(max((keep - gap) / keep, -1.0), 1.0)
    return -sign * ny + c * nx, sign * nx + c * ny


@kernel("float64[:, ::1](float64[:, ::1], float64[::1], float64[::1], float64)")
def _tangents(
    repulsion: FloatArray, sign: FloatArray, nearest_gap: FloatArray, keep: float
) -> FloatArray:
    out = np.zeros_like(repulsion)
    for k in range(len(repulsion)):
        out[k, 0], out[k, 1] = tangent_at(
            repulsion[k, 0], repulsion[k, 1], sign[k], nearest_gap[k], keep
        )
    return out


class Breadcrumbs:
    """Progress-detector memory: per drone, a ring of positions spaced by distance flown.

    Pure data with copy-on-write helpers; lives inside the planner state.
    """

    SLOTS = 17

    __slots__ = ("count", "dist", "due", "head", "pos")

    def __init__(self, n: int) -> None:
        self.pos = np.zeros((n, self.SLOTS, 3))
        self.dist = np.zeros((n, self.SLOTS))
        self.head = np.zeros(n, dtype=np.intp)  # next slot to write
        self.count = np.zeros(n, dtype=np.intp)
        self.due = np.zeros(n)  # distance flown at which the next crumb drops

    def copy(self) -> Breadcrumbs:
        out = Breadcrumbs.__new__(Breadcrumbs)
        out.pos, out.dist = self.pos.copy(), self.dist.copy()
        out.head, out.count, out.due = self.head.copy(), self.count.copy(), self.due.copy()
        return out

    def dropped(
        self, positions: FloatArray, travelled: FloatArray, due: np.ndarray, spacing: float
    ) -> Breadcrumbs:
        """A copy of the ring with a crumb dropped for each ``due`` drone: one that has
        flown :attr:`due` metres (``travelled``) on a fresh sample, the next one due
        ``spacing`` further on. The arrays are the planner step's, kernel arrays already
        (:func:`~apf_mav.core.jit.as_kernel_array`): not checked."""
        out = self.copy()
        _drop(out.pos, out.dist, out.head, out.count, out.due, positions, travelled, due,
              spacing)  # fmt: skip
        return out

    def trapped(
        self,
        positions: FloatArray,
        travelled: FloatArray,
        window: float,
        ratio: float,
        only: np.ndarray | None = None,
    ) -> np.ndarray:
        """Drones whose net displacement over ≥ ``window`` metres flown is < ratio × flown.

        ``only`` restricts the test to some drones (the others are reported not trapped).
        """
        n = len(positions)
        return _trapped(
            self.pos, self.dist, self.head, self.count, as_kernel_array(positions),
            as_kernel_array(travelled),
            np.ones(n, np.bool_) if only is None else as_kernel_array(only, np.bool_),
            float(window), float(ratio),
        )  # fmt: skip

    def reset(self, mask: np.ndarray) -> None:
        self.count[mask] = 0
        self.due[mask] = 0.0


@kernel(
    "void(float64[:, :, ::1], float64[:, ::1], intp[::1], intp[::1], float64[::1],"
    " float64[:, ::1], float64[::1], boolean[::1], float64)"
)
def _drop(
    pos: FloatArray, dist: FloatArray, head: NDArray[np.intp], count: NDArray[np.intp],
    due: FloatArray, positions: FloatArray, travelled: FloatArray, dropped: np.ndarray,
    spacing: float,
) -> None:  # fmt: skip
    """:meth:`Breadcrumbs.dropped`'s crumbs, dropped into the ring's arrays in place."""
    slots = pos.shape[1]
    for i in range(len(dropped)):
        if not dropped[i]:
            continue
        h = head[i]
        pos[i, h, 0], pos[i, h, 1], pos[i, h, 2] = positions[i, 0], positions[i, 1], positions[i, 2]
        dist[i, h] = travelled[i]
        head[i] = (h + 1) % slots
        count[i] = min(count[i] + 1, slots)
        due[i] = travelled[i] + spacing


@kernel(
    "boolean[::1](float64[:, :, ::1], float64[:, ::1], intp[::1], intp[::1], float64[:, ::1],"
    " float64[::1], boolean[::1], float64, float64)"
)
def _trapped(
    pos: FloatArray, dist: FloatArray, head: NDArray[np.intp], count: NDArray[np.intp],
    positions: FloatArray, travelled: FloatArray, only: np.ndarray, window: float,
    ratio: float,
) -> np.ndarray:  # fmt: skip
    """:meth:`Breadcrumbs.trapped`: the oldest crumb of a full ring is the one written next."""
    n = len(positions)
    stuck = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if not only[i] or count[i] != pos.shape[1]:
            continue
        oldest = head[i]
        span = travelled[i] - dist[i, oldest]
        d0 = positions[i, 0] - pos[i, oldest, 0]
        d1 = positions[i, 1] - pos[i, oldest, 1]
        d2 = positions[i, 2] - pos[i, oldest, 2]
        stuck[i] = span >= window and math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) < ratio * span
    return stuck
