"""Obstacle geometry: the paper's distances, their gradients, and true 3-D clearances.

Obstacles are vertical cylinders and cones standing on the xOy plane (ENU, z up), both
extending downward unchanged (docs/design.md §4.1: below z = 0 the formulas continue):

* cylinder *j*: horizontal distance to the axis ≤ r_j for z ≤ h_j;
* cone *j*: horizontal distance to the axis ≤ r_j (h_j − z)/h_j for z ≤ h_j (apex at h_j).
  The paper's "z > h" domain for the cone is a typo (docs/design.md §4.1).

Two distances are used, deliberately different (docs/design.md §4.2):

* :func:`paper_distance` is the paper's ρ_obs: horizontal distance to the axis minus the
  radius at the drone's height, ∞ above the top. It drives the potentials. With ``cap=True``
  (the ``cap_repulsion`` fix) the distance above the top is the true distance to the top
  instead of ∞, continuous with ρ_obs at z = h.
* :func:`clearance` is the signed true 3-D Euclidean distance to the solid (negative inside).
  Collisions and reported clearances use it.

All functions work on *pairs*: ``pi`` indexes drones, ``pj`` indexes obstacles, so the
same code serves a dense (drones × obstacles) pass and a pruned one (:class:`PairIndex`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from apf_mav.core.jit import as_kernel_array, kernel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def vector_length(v: Sequence[float] | FloatArray) -> float:
    """The length of one vector. Not ``np.linalg.norm``: on one vector that is a BLAS dot,
    which lets go of the GIL, and the flight's thread then waits for whichever thread took
    it, up to ``sys.getswitchinterval()`` (5 ms), in the middle of a tick."""
    return math.hypot(*v)


#: Below this horizontal distance to an axis the horizontal gradient is undefined; it is
#: taken as zero there (a drone exactly on an axis is inside the obstacle anyway).
AXIS_EPS = 1e-12

#: Obstacle counts up to this use a dense drones × obstacles pass; above it a k-d tree
#: prunes pairs. Measured in benchmarks/bench_planner.py: the tree pays off from ~50.
DENSE_MAX_OBSTACLES = 48

#: Drone counts up to this pair every two drones; above it a k-d tree finds the near pairs.
DENSE_MAX_DRONES = 64


class ObstacleLike(Protocol):
    """What :meth:`Obstacles.from_specs` needs of one obstacle (e.g. ``mission.Obstacle``)."""

    @property
    def type(self) -> str: ...

    @property
    def center(self) -> Sequence[float]: ...

    @property
    def radius(self) -> float: ...

    @property
    def height(self) -> float: ...


@dataclass(frozen=True, eq=False)
class Obstacles:
    """A set of *m* obstacles as arrays.

    Attributes
    ----------
    center : (m, 2) axis position (x, y)
    radius : (m,) base radius r
    height : (m,) height h (top of a cylinder, apex of a cone)
    is_cone : (m,) True for cones
    """

    center: FloatArray
    radius: FloatArray
    height: FloatArray
    is_cone: NDArray[np.bool_]
    # Derived, per obstacle: r_eff(z) = rim + slope · (z − h), i.e. the radius at the top
    # (r for cylinders, 0 at a cone's apex) and d r_eff / d z (0 for cylinders, −r/h for cones).
    rim: FloatArray = field(init=False, repr=False)
    slope: FloatArray = field(init=False, repr=False)
    # sqrt(1 + slope²): the true clearance is at least the paper distance / slant below the top.
    slant: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # The kernels take C-contiguous float64 (bool) arrays: hold them so, once.
        for name, dtype in (("center", float), ("radius", float), ("height", float),
                            ("is_cone", bool)):  # fmt: skip
            object.__setattr__(self, name, as_kernel_array(getattr(self, name), dtype))
        m = len(self.radius)
        if self.center.shape != (m, 2) or self.height.shape != (m,) or self.is_cone.shape != (m,):
            raise ValueError(
                f"obstacle arrays disagree: center {self.center.shape}, radius {(m,)}, "
                f"height {self.height.shape}, is_cone {self.is_cone.shape}"
            )
        if m and (np.any(self.radius <= 0) or np.any(self.height <= 0)):
            raise ValueError("obstacle radius and height must be > 0")
        object.__setattr__(self, "rim", np.where(self.is_cone, 0.0, self.radius))
        object.__setattr__(self, "slope", np.where(self.is_cone, -self.radius / self.height, 0.0))
        object.__setattr__(self, "slant", np.sqrt(1.0 + self.slope * self.slope))

    def __len__(self) -> int:
        return len(self.radius)

    @classmethod
    def from_arrays(
        cls,
        center: object,
        radius: object,
        height: object,
        is_cone: object,
    ) -> Obstacles:
        return cls(
            center=np.asarray(center, dtype=float).reshape(-1, 2),
            radius=np.asarray(radius, dtype=float).reshape(-1),
            height=np.asarray(height, dtype=float).reshape(-1),
            is_cone=np.asarray(is_cone, dtype=bool).reshape(-1),
        )

    @classmethod
    def from_specs(cls, specs: Sequence[ObstacleLike]) -> Obstacles:
        """Build from mission obstacles (anything with type, center, radius, height)."""
        return cls.from_arrays(
            [list(s.center) for s in specs] if specs else np.zeros((0, 2)),
            [s.radius for s in specs],
            [s.height for s in specs],
            [s.type == "cone" for s in specs],
        )

    @classmethod
    def empty(cls) -> Obstacles:
        return cls.from_arrays(np.zeros((0, 2)), [], [], [])

    def subset(self, start: int, stop: int) -> Obstacles:
        """Obstacles ``start`` … ``stop − 1`` (one mission's share of a batch)."""
        if start == 0 and stop == len(self):
            return self
        part = slice(start, stop)
        return Obstacles(
            self.center[part], self.radius[part], self.height[part], self.is_cone[part]
        )

    @cached_property
    def axis_tree(self) -> Any:
        """A 2-D k-d tree (``scipy.spatial.cKDTree``) over the axes, built on first use."""
        return cKDTree(self.center)

    def widest_at_or_below(self, z: FloatArray) -> FloatArray:
        """(k,) an upper bound, over every obstacle, of the radius at or below height ``z``.

        A cylinder's radius is r at every height; a cone's is at most r above its base and
        grows by r/h per metre below z = 0, so ``max r + max(r/h) · max(−z, 0)`` bounds it.
        """
        if not len(self):
            return np.zeros(len(z))
        widening = float(np.max(-self.slope))
        return float(np.max(self.radius)) + widening * np.maximum(-z, 0.0)


def check_points(points: object, name: str = "positions") -> FloatArray:
    """Coerce to a float (n, 3) array or raise ``ValueError`` naming the shape."""
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {arr.shape}")
    return arr


def dense_pairs(n: int, m: int) -> tuple[IntArray, IntArray]:
    """All (drone, obstacle) pairs, drone-major: ``pi = [0]*m + [1]*m + …``."""
    return np.repeat(np.arange(n, dtype=np.intp), m), np.tile(np.arange(m, dtype=np.intp), n)


@dataclass(frozen=True, slots=True)
class PairGeometry:
    """Per-pair horizontal geometry, shared by the distance functions.

    ``ux, uy`` is the horizontal unit vector from the axis to the drone (0 on the axis).
    """

    dz: FloatArray  # z − h
    rho_xy: FloatArray  # horizontal distance to the axis
    ux: FloatArray
    uy: FloatArray


def pair_geometry(points: FloatArray, obs: Obstacles, pi: IntArray, pj: IntArray) -> PairGeometry:
    p = points[pi]
    dx = p[:, 0] - obs.center[pj, 0]
    dy = p[:, 1] - obs.center[pj, 1]
    rho_xy = np.hypot(dx, dy)
    # Exactly on the axis dx = dy = 0, so the guarded division gives a zero direction.
    inv = 1.0 / np.maximum(rho_xy, AXIS_EPS)
    return PairGeometry(p[:, 2] - obs.height[pj], rho_xy, dx * inv, dy * inv)


def paper_distance(
    points: FloatArray,
    obs: Obstacles,
    pi: IntArray,
    pj: IntArray,
    *,
    cap: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """The paper's ρ_obs and its gradient ∂ρ_obs/∂X for each pair.

    Parameters
    ----------
    points : (n, 3) drone positions
    pi, pj : (P,) drone and obstacle index of each pair
    cap : above the top, use the true distance to the top (cap or apex) instead of ∞

    Returns
    -------
    rho : (P,) ρ_obs; ``inf`` above the top unless ``cap``
    grad : (P, 3) ∂ρ_obs/∂X (zero where ρ is infinite)
    """
    return _paper_pairs(
        as_kernel_array(points), obs.center, obs.rim, obs.slope, obs.height,
        as_kernel_array(pi, np.intp), as_kernel_array(pj, np.intp), cap,
    )  # fmt: skip


@kernel("float64(float64, float64, float64, float64)")
def radius_at(rim: float, slope: float, height: float, z: float) -> float:
    """An obstacle's radius at height ``z`` (radius at the top ``rim``, d r/d z ``slope``,
    top ``height``): r for a cylinder, r(h − z)/h for a cone, negative above its apex."""
    return rim + slope * (z - height)


@kernel(
    "UniTuple(float64, 4)"
    "(float64, float64, float64, float64, float64, float64, float64, float64, boolean)"
)
def paper_distance_at(
    x: float, y: float, z: float, cx: float, cy: float, rim: float, slope: float,
    height: float, cap: bool,
) -> tuple[float, float, float, float]:  # fmt: skip
    """ρ_obs and its gradient (ρ, ∂x, ∂y, ∂z) of one point to one obstacle (axis ``cx,
    cy``, radius at the top ``rim``, d r_eff/d z ``slope``, top ``height``), as
    :func:`paper_distance`.

    Below the top: ρ = ρ_xy − r_eff(z), ∇ρ = (u_x, u_y, −slope) (−slope: r/h for a cone, 0
    for a cylinder), u the horizontal unit vector from the axis (0 exactly on it). Above it
    with ``cap``: the true distance to the top, straight down onto a cylinder's cap inside
    its rim, else to the rim edge or a cone's apex; without, ∞ and no gradient.
    """
    dx = x - cx
    dy = y - cy
    rho_xy = math.hypot(dx, dy)
    inv = 1.0 / max(rho_xy, AXIS_EPS)
    ux = dx * inv
    uy = dy * inv
    dz = z - height
    if dz <= 0.0:
        return rho_xy - radius_at(rim, slope, height, z), ux, uy, -slope
    if not cap:
        return math.inf, 0.0, 0.0, 0.0
    over = max(rho_xy - rim, 0.0)
    rho = math.hypot(over, dz)
    inv = 1.0 / rho  # dz > 0 so rho > 0
    return rho, over * ux * inv, over * uy * inv, dz * inv


@kernel(
    "Tuple((float64[::1], float64[:, ::1]))(float64[:, ::1], float64[:, ::1], float64[::1],"
    " float64[::1], float64[::1], intp[::1], intp[::1], boolean)"
)
def _paper_pairs(
    points: FloatArray, center: FloatArray, rim: FloatArray, slope: FloatArray,
    height: FloatArray, pi: IntArray, pj: IntArray, cap: bool,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """:func:`paper_distance` over the pairs."""
    n_pairs = len(pi)
    rho = np.empty(n_pairs)
    grad = np.empty((n_pairs, 3))
    for p in range(n_pairs):
        i, j = pi[p], pj[p]
        rho[p], grad[p, 0], grad[p, 1], grad[p, 2] = paper_distance_at(
            points[i, 0], points[i, 1], points[i, 2], center[j, 0], center[j, 1], rim[j],
            slope[j], height[j], cap,
        )  # fmt: skip
    return rho, grad


@kernel(
    "UniTuple(intp, 2)(float64, float64, float64, float64, float64, float64, float64, float64,"
    " float64, float64, float64, float64, float64, float64)"
)
def _sample_run(
    lx: float, ly: float, zlow: float, cx: float, cy: float, length: float, spacing: float,
    ox: float, oy: float, rim: float, slope: float, height: float, slant: float,
    reach: float,
) -> tuple[int, int]:  # fmt: skip
    """:func:`clear_shares`' samples k0 … k1 of the way from (``lx``, ``ly``) along (``cx``,
    ``cy``) (3-D ``length``, samples ``spacing`` apart, lowest at ``zlow``) inside the
    circle about the axis (``ox``, ``oy``) of the obstacle's widest radius along it plus
    ``reach`` × its ``slant``, one more at each end; k0 > k1: none."""
    widest = rim + slope * min(zlow - height, 0.0)
    r = widest + reach * slant
    dx, dy = lx - ox, ly - oy
    e = dx * dx + dy * dy - r * r
    a = cx * cx + cy * cy
    if a < 1e-18:  # a straight-up way: every sample at the leader's xy
        if e >= 0.0:
            return 1, 0
        t1, t2 = 0.0, 1.0
    else:
        b = dx * cx + dy * cy
        disc = b * b - a * e
        if disc <= 0.0:
            return 1, 0
        root = math.sqrt(disc)
        t1, t2 = (-b - root) / a, (-b + root) / a
        if t2 < 0.0 or t1 > 1.0:
            return 1, 0
    span = length / spacing
    last = math.ceil(span)
    k0 = min(max(math.floor(min(max(t1, 0.0), 1.0) * span) - 1, 0), last)
    k1 = min(max(math.ceil(min(max(t2, 0.0), 1.0) * span) + 1, 0), last)
    return k0, k1


@kernel(
    "float64[::1](float64[:, ::1], float64[:, ::1], intp[::1], intp[::1], float64[:, ::1],"
    " float64[::1], float64[::1], float64[::1], float64[::1], float64, boolean[::1],"
    " float64[::1], float64, float64)"
)
def clear_shares(
    leaders: FloatArray, offsets: FloatArray, fi: IntArray, fj: IntArray,
    center: FloatArray, rim: FloatArray, slope: FloatArray, height: FloatArray,
    slant: FloatArray, comfort: float, relieved: np.ndarray, scales: FloatArray,
    spacing: float, pad: float,
) -> FloatArray:  # fmt: skip
    """(F,) for each way (from ``leaders[w]`` along ``offsets[w]``) the first of ``scales``
    (widest first; the last when none is) whose way keeps ``comfort`` from the obstacles
    ``fj`` paired with it (``fi``), or as much as its start has where that is less and
    ``relieved[w]``: the paper distance capped above the top, over the slant (a lower
    bound of the true clearance), at the way's samples. Used by
    :func:`apf_mav.planner.slots.clear_scales`.

    The way of share s is the segment from the start to the start + the offset with its
    horizontal part × s; its samples lie at min(k · spacing / length, 1) of it, k = 0, 1, ….
    For each pair and share only the run of samples inside the circle the way must keep
    out of (the obstacle's widest radius along the way plus ``comfort`` and ``pad``, × its
    slant), one more at each end, is evaluated."""
    f, k = len(leaders), len(scales)
    # Each way's pairs (counting sort by way): its shares are tried widest first, and the
    # first clear one ends the way's search.
    start = np.zeros(f + 1, dtype=np.intp)
    for p in range(len(fi)):
        start[fi[p] + 1] += 1
    for w in range(f):
        start[w + 1] += start[w]
    order = np.empty(len(fi), dtype=np.intp)
    fill = start[:-1].copy()
    for p in range(len(fi)):
        order[fill[fi[p]]] = p
        fill[fi[p]] += 1
    out = np.full(f, scales[k - 1])
    for w in range(f):
        lx, ly, lz = leaders[w, 0], leaders[w, 1], leaders[w, 2]
        if math.isnan(lx + ly + lz):  # a leader not seen yet: no way to sample
            out[w] = scales[0]
            continue
        zlow = lz + min(offsets[w, 2], 0.0)
        for s in range(k):
            cx, cy, cz = offsets[w, 0] * scales[s], offsets[w, 1] * scales[s], offsets[w, 2]
            length = max(math.sqrt(cx * cx + cy * cy + cz * cz), 1e-12)
            # The margin to keep: ``comfort``, or the leader's own clearance where that is
            # less (``relieved``, the pairs whose run starts at the leader), found first so
            # that the share fails at its first sample under it.
            need = comfort
            if relieved[w]:
                for q in range(start[w], start[w + 1]):
                    j = fj[order[q]]
                    k0, _ = _sample_run(
                        lx, ly, zlow, cx, cy, length, spacing, center[j, 0], center[j, 1],
                        rim[j], slope[j], height[j], slant[j], comfort + pad,
                    )  # fmt: skip
                    if k0 == 0:
                        rho = paper_distance_at(
                            lx, ly, lz, center[j, 0], center[j, 1], rim[j], slope[j],
                            height[j], True,
                        )[0]  # fmt: skip
                        need = min(need, rho / slant[j])
            clear = True
            for q in range(start[w], start[w + 1]):
                j = fj[order[q]]
                k0, k1 = _sample_run(
                    lx, ly, zlow, cx, cy, length, spacing, center[j, 0], center[j, 1], rim[j],
                    slope[j], height[j], slant[j], comfort + pad,
                )  # fmt: skip
                for u in range(k0, k1 + 1):
                    t = min(u * spacing / length, 1.0)
                    rho = paper_distance_at(
                        lx + t * cx, ly + t * cy, lz + t * cz, center[j, 0], center[j, 1],
                        rim[j], slope[j], height[j], True,
                    )[0]  # fmt: skip
                    if rho / slant[j] < need - 1e-9:
                        clear = False
                        break
                if not clear:
                    break
            if clear:
                out[w] = scales[s]
                break
    return out


def clearance(
    points: FloatArray, obs: Obstacles, pi: IntArray, pj: IntArray
) -> tuple[FloatArray, FloatArray]:
    """Signed true 3-D distance from each drone to each obstacle solid, and its gradient.

    Returns
    -------
    dist : (P,) Euclidean distance to the solid, negative inside (minus the depth)
    normal : (P, 3) gradient of ``dist`` (the outward unit normal of the nearest surface)
    """
    g = pair_geometry(points, obs, pi, pj)
    n_pairs = len(pi)
    dist = np.empty(n_pairs)
    normal = np.zeros((n_pairs, 3))
    cone = obs.is_cone[pj]
    r = obs.radius[pj]
    cyl = ~cone
    if cyl.any():
        dz, rxy = g.dz[cyl], g.rho_xy[cyl]
        side = rxy - r[cyl]
        nx, ny = g.ux[cyl], g.uy[cyl]
        d = np.empty(len(dz))
        nrm = np.zeros((len(dz), 3))
        # Below the top: the side (outside) or the nearer of side and top (inside).
        low = dz <= 0
        top_nearer = low & (side < 0) & (dz > side)
        sidewards = low & ~top_nearer
        d[sidewards] = side[sidewards]
        nrm[sidewards, 0], nrm[sidewards, 1] = nx[sidewards], ny[sidewards]
        d[top_nearer] = dz[top_nearer]
        nrm[top_nearer, 2] = 1.0
        # Above the top: straight down onto the cap, or onto the rim edge.
        high = ~low
        over = np.maximum(side[high], 0.0)
        dh = np.hypot(over, dz[high])
        d[high] = dh
        nrm[high, 0] = over * nx[high] / dh
        nrm[high, 1] = over * ny[high] / dh
        nrm[high, 2] = dz[high] / dh
        dist[cyl], normal[cyl] = d, nrm
    if cone.any():
        dz, rxy = g.dz[cone], g.rho_xy[cone]
        k = r[cone] / obs.height[pj[cone]]  # tan of the half-angle
        s = np.sqrt(1.0 + k * k)
        # Position of the foot along the slanted generator, from the apex downwards.
        t = (rxy * k - dz) / s
        apex = t <= 0
        d = np.empty(len(dz))
        nrm = np.zeros((len(dz), 3))
        da = np.hypot(rxy[apex], dz[apex])
        d[apex] = da
        inv = 1.0 / np.maximum(da, AXIS_EPS)
        nrm[apex, 0] = rxy[apex] * g.ux[cone][apex] * inv
        nrm[apex, 1] = rxy[apex] * g.uy[cone][apex] * inv
        nrm[apex, 2] = dz[apex] * inv
        sl = ~apex
        d[sl] = (rxy[sl] + k[sl] * dz[sl]) / s[sl]
        nrm[sl, 0] = g.ux[cone][sl] / s[sl]
        nrm[sl, 1] = g.uy[cone][sl] / s[sl]
        nrm[sl, 2] = k[sl] / s[sl]
        dist[cone], normal[cone] = d, nrm
    return dist, normal


def clearance_distance(
    points: FloatArray, obs: Obstacles, pi: IntArray, pj: IntArray
) -> FloatArray:
    """(P,) the ``dist`` of :func:`clearance` alone, the same values at a third of the cost.

    For tables and minima, which need no normal.
    """
    g = pair_geometry(points, obs, pi, pj)
    dz, rxy = g.dz, g.rho_xy
    side = rxy - obs.radius[pj]
    # Cylinder: below the top the side, or inside the nearer of side and top; above the top
    # straight down onto the cap, or onto the rim edge.
    dist: FloatArray = np.where(
        dz <= 0, np.where(side < 0, np.maximum(side, dz), side), np.hypot(np.maximum(side, 0.0), dz)
    )
    cone = np.flatnonzero(obs.is_cone[pj])
    if len(cone):
        dzc, rc = dz[cone], rxy[cone]
        k = obs.radius[pj[cone]] / obs.height[pj[cone]]
        s = np.sqrt(1.0 + k * k)
        # The apex, or the slanted side (where the foot along the generator is below it).
        apex = (rc * k - dzc) / s <= 0
        dist[cone] = np.where(apex, np.hypot(rc, dzc), (rc + k * dzc) / s)
    return dist


#: Groups (independent problems planned in one batch, e.g. evaluation trials) are moved this
#: far apart along x in the neighbour search only, so no pair crosses groups. The geometry
#: itself is always computed in the true coordinates.
GROUP_SPACING = 1.0e7


def _shifted(xy: FloatArray, groups: IntArray | None) -> FloatArray:
    if groups is None:
        return xy
    out = np.array(xy, dtype=float)
    out[:, 0] += groups * GROUP_SPACING
    return out


def near_pairs(
    points: FloatArray, obs: Obstacles, pi: IntArray, pj: IntArray, reach: float
) -> NDArray[np.bool_]:
    """A cheap superset test: pairs whose true clearance may be below ``reach``.

    Uses the horizontal distance to the obstacle's widest point at or below the drone's
    height, which divided by the slant bounds the true clearance from below.
    """
    p = points[pi]
    rho_xy = np.hypot(p[:, 0] - obs.center[pj, 0], p[:, 1] - obs.center[pj, 1])
    dz = np.minimum(p[:, 2] - obs.height[pj], 0.0)
    near: NDArray[np.bool_] = rho_xy - (obs.rim[pj] + obs.slope[pj] * dz) < reach * obs.slant[pj]
    return near


class PairIndex:
    """Finds the (drone, obstacle) pairs that can interact within a reach.

    Dense for few obstacles; a 2-D k-d tree over the axes otherwise. The query radius is the
    reach plus the largest effective radius at the lowest drone (a cone widens downwards),
    so no pair within ``reach`` (by the paper's distance or the true clearance) is missed.
    With ``groups`` (obstacle → group id), drones only pair with obstacles of their group.
    """

    def __init__(
        self,
        obs: Obstacles,
        groups: IntArray | None = None,
        dense_max: int = DENSE_MAX_OBSTACLES,
    ) -> None:
        self.obs = obs
        self.groups = groups
        self.dense = len(obs) <= dense_max and groups is None
        self._tree: Any = None
        if not self.dense and len(obs):
            # One mission's tree is the obstacles' own, shared with min_clearance.
            self._tree = obs.axis_tree if groups is None else cKDTree(_shifted(obs.center, groups))
        self._dense_cache: dict[int, tuple[IntArray, IntArray]] = {}

    def all_pairs(self, n: int) -> tuple[IntArray, IntArray]:
        """:func:`dense_pairs` of ``n`` drones and these obstacles, made once per ``n``."""
        cached = self._dense_cache.get(n)
        if cached is None:
            cached = dense_pairs(n, len(self.obs))
            self._dense_cache[n] = cached
        return cached

    def pairs(
        self, points: FloatArray, reach: float, groups: IntArray | None = None
    ) -> tuple[IntArray, IntArray]:
        """(drone, obstacle) index pairs, as kernel arrays (C-contiguous ``intp``); dense
        drone-major layout when ``self.dense``."""
        n, m = len(points), len(self.obs)
        if m == 0 or n == 0:
            empty = np.zeros(0, dtype=np.intp)
            return empty, empty
        if self._tree is None:
            return self.all_pairs(n)
        z_min = float(points[:, 2].min())
        widest = float(
            np.max(self.obs.rim + self.obs.slope * np.minimum(z_min - self.obs.height, 0.0))
        )
        hits = self._tree.query_ball_point(
            _shifted(points[:, :2], groups), reach + widest, return_sorted=False
        )
        counts = np.fromiter(map(len, hits), dtype=np.intp, count=n)
        total = int(counts.sum())
        if total == 0:
            empty = np.zeros(0, dtype=np.intp)
            return empty, empty
        pi = np.repeat(np.arange(n, dtype=np.intp), counts)
        pj = np.fromiter(itertools.chain.from_iterable(hits), dtype=np.intp, count=total)
        return pi, pj


def drone_pairs(
    points: FloatArray, reach: float, groups: IntArray | None = None
) -> tuple[IntArray, IntArray]:
    """Unordered drone pairs (i < k) that may be closer than ``reach``, within groups."""
    n = len(points)
    if n <= DENSE_MAX_DRONES and groups is None:
        i, k = np.triu_indices(n, 1)
        return i.astype(np.intp), k.astype(np.intp)
    shifted = (
        points
        if groups is None
        else np.column_stack((_shifted(points[:, :2], groups), points[:, 2]))
    )
    found = cKDTree(shifted).query_pairs(reach, output_type="ndarray")
    return found[:, 0].astype(np.intp), found[:, 1].astype(np.intp)


#: Clearance tables are computed this many (point, obstacle) pairs at a time (memory bound).
CLEARANCE_CHUNK_PAIRS = 200_000

#: The pruned :func:`min_clearance` seeds each point's bound with this many nearest axes.
NEAREST_AXES = 4

#: Relative and absolute (metres) widening of the pruned search's radius, so that the k-d
#: tree's own rounding can never drop an obstacle that lies exactly at the bound.
PRUNE_SLACK = 1e-9


#: The pruned :func:`min_separations` finds each window's candidate pairs once for this
#: many frames: a longer window lets the drones move further, so it keeps more pairs.
SEPARATION_WINDOW = 8


def min_separations(frames: FloatArray, dense_max: int = DENSE_MAX_DRONES) -> FloatArray:
    """(t,) the least distance between two of the n points of each frame (``inf`` for n < 2).

    Parameters
    ----------
    frames : (t, n, 3) positions, e.g. a fleet at every step

    Exact either way: every pair for up to ``dense_max`` points, in bounded-memory chunks of
    frames. Otherwise per window of ``SEPARATION_WINDOW`` frames, with D the window's largest
    displacement of a drone from the first frame and s the least separation there: a pair
    farther than s + 4D apart in the first frame stays farther than s + 2D apart, while the
    closest pair of the first frame stays within s + 2D, so the pairs within s + 4D (a k-d
    tree query) hold each frame's least separation.
    """
    t, n = frames.shape[0], frames.shape[1]
    out = np.full(t, np.inf)
    if n < 2 or t == 0:
        return out
    if n <= dense_max:
        i, k = np.triu_indices(n, 1)
        size = max(1, CLEARANCE_CHUNK_PAIRS // len(i))
        for s in range(0, t, size):
            out[s : s + size] = _frame_min(frames[s : s + size], i, k)
        return out
    for s in range(0, t, SEPARATION_WINDOW):
        win = frames[s : s + SEPARATION_WINDOW]
        first = win[0]
        shift = win - first
        drift = float(np.sqrt(np.einsum("tij,tij->ti", shift, shift).max()))
        tree = cKDTree(first)
        nearest, _ = tree.query(first, k=2)
        reach = (float(nearest[:, 1].min()) + 4.0 * drift) * (1.0 + PRUNE_SLACK) + PRUNE_SLACK
        pairs = tree.query_pairs(reach, output_type="ndarray")
        out[s : s + len(win)] = _frame_min(win, pairs[:, 0], pairs[:, 1])
    return out


def _frame_min(frames: FloatArray, i: IntArray, k: IntArray) -> FloatArray:
    """(t,) the least distance over the pairs (i, k) in each of the (t, n, 3) frames."""
    d = frames[:, i] - frames[:, k]
    dist: FloatArray = np.sqrt(np.einsum("tpj,tpj->tp", d, d)).min(axis=1)
    return dist


def clearances(points: FloatArray, obs: Obstacles) -> FloatArray:
    """(k, m) true clearance of each point to each obstacle, in bounded-memory chunks."""
    k, m = len(points), len(obs)
    out = np.empty((k, m))
    size = max(1, CLEARANCE_CHUNK_PAIRS // max(m, 1))
    for s in range(0, k, size):
        pts = points[s : s + size]
        pi, pj = dense_pairs(len(pts), m)
        out[s : s + size] = clearance_distance(pts, obs, pi, pj).reshape(len(pts), m)
    return out


def min_clearance(
    points: FloatArray, obs: Obstacles, dense_max: int = DENSE_MAX_OBSTACLES
) -> FloatArray:
    """(k,) each point's minimum true clearance over all obstacles (``inf`` with none).

    Exact either way: a dense (points × obstacles) pass for up to ``dense_max`` obstacles,
    otherwise :func:`pruned_min_clearance`.
    """
    k, m = len(points), len(obs)
    if m == 0:
        return np.full(k, np.inf)
    if m > dense_max:
        return pruned_min_clearance(points, obs)
    best = np.empty(k)
    size = max(1, CLEARANCE_CHUNK_PAIRS // m)
    for s in range(0, k, size):
        best[s : s + size] = clearances(points[s : s + size], obs).min(axis=1)
    return best


def pruned_min_clearance(points: FloatArray, obs: Obstacles) -> FloatArray:
    """(k,) :func:`min_clearance` through the axes' k-d tree, skipping far obstacles exactly.

    The true clearance to obstacle *j* is at least (ρ_xy − w)/slant_j, w the widest radius
    of *j* at or below the point (:func:`near_pairs`), so it is at least ``c`` wherever
    ρ_xy > W + max(c, 0) · max slant, W bounding w over every obstacle
    (:meth:`Obstacles.widest_at_or_below`). Each point's exact clearance to its
    ``NEAREST_AXES`` nearest axes gives such a ``c`` (an upper bound of its minimum); only
    the points with another axis inside that radius query the tree again, for every
    obstacle there.
    """
    k, m = len(points), len(obs)
    if m == 0:
        return np.full(k, np.inf)
    best = np.empty(k)
    if k == 0:
        return best
    tree = obs.axis_tree
    xy = points[:, :2]
    nearest = min(NEAREST_AXES, m)
    axis_dist, near = tree.query(xy, k=nearest)
    axis_dist = axis_dist.reshape(k, nearest)
    pi = np.repeat(np.arange(k), nearest)
    best[:] = clearance_distance(points, obs, pi, near.reshape(-1)).reshape(k, nearest).min(axis=1)
    if nearest == m:
        return best
    reach = obs.widest_at_or_below(points[:, 2]) + np.maximum(best, 0.0) * float(obs.slant.max())
    reach = reach * (1.0 + PRUNE_SLACK) + PRUNE_SLACK
    # An axis beyond the last of the nearest ones is at least that far away.
    open_ = np.flatnonzero(axis_dist[:, -1] <= reach)
    if not len(open_):
        return best
    hits = tree.query_ball_point(xy[open_], reach[open_], return_sorted=False)
    counts = np.fromiter((len(h) for h in hits), dtype=np.intp, count=len(open_))
    total = int(counts.sum())
    pj = np.fromiter((j for h in hits for j in h), dtype=np.intp, count=total)
    pi = np.repeat(open_, counts)
    np.minimum.at(best, pi, clearance_distance(points, obs, pi, pj))
    return best


def walls(obs: Obstacles, gap: float, groups: IntArray | None = None) -> IntArray:
    """(m,) a label per obstacle: obstacles whose surfaces at the ground (their widest) are
    closer than ``gap`` share a label, and so does everything joined through them (a wall
    no drone passes through); with ``groups``, only obstacles of one group join."""
    m = len(obs)
    if m == 0:
        return np.zeros(0, dtype=np.intp)
    reach = 2.0 * float(obs.radius.max()) + gap
    pairs = cKDTree(_shifted(obs.center, groups)).query_pairs(reach, output_type="ndarray")
    i, k = pairs[:, 0], pairs[:, 1]
    apart = np.linalg.norm(obs.center[i] - obs.center[k], axis=1) - obs.radius[i] - obs.radius[k]
    keep = apart < gap
    graph = coo_matrix((np.ones(int(keep.sum())), (i[keep], k[keep])), shape=(m, m))
    _, labels = connected_components(graph, directed=False)
    out: IntArray = labels.astype(np.intp)
    return out
