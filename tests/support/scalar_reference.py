"""An independent, straightforward scalar reference for the planning core's numerics.

Written from the paper's formulas (cited in docs/design.md) and the
readings of docs/design.md §4, one drone and one obstacle at a time, in plain Python floats. It
deliberately shares no code with :mod:`apf_mav`: the tests compare the vectorised code
against it.

Obstacles (docs/design.md §4.1): a cylinder is ``ρ_xy ≤ r`` for ``z ≤ h``; a cone is
``ρ_xy ≤ r (h − z) / h`` for ``z ≤ h`` (apex at ``h``); both continue below z = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Vec3 = tuple[float, float, float]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: axis at (cx, cy), base radius r, height h (apex height for a cone)."""

    cx: float
    cy: float
    r: float
    h: float
    cone: bool

    def radius_at(self, z: float) -> float:
        """The paper's r_j at height z: r for a cylinder, r (h − z) / h for a cone."""
        return self.r * (self.h - z) / self.h if self.cone else self.r


def _horizontal(p: Sequence[float], ob: Obstacle) -> tuple[float, float, float]:
    """(ρ_xy, ux, uy): horizontal distance to the axis and the unit vector away from it."""
    dx, dy = p[0] - ob.cx, p[1] - ob.cy
    rxy = math.sqrt(dx * dx + dy * dy)
    if rxy == 0.0:
        return 0.0, 0.0, 0.0
    return rxy, dx / rxy, dy / rxy


def norm(v: Sequence[float]) -> float:
    return math.sqrt(sum(c * c for c in v))


# ----------------------------------------------------------------------------------------
# Distances


def paper_rho(p: Sequence[float], ob: Obstacle, cap: bool = False) -> tuple[float, Vec3]:
    """The paper's ρ_obs and ∂ρ_obs/∂X.

    Below the top: ρ = ρ_xy − r_j(z). Above it: ∞ (gradient 0), or with ``cap`` the
    Euclidean distance to the top: the cap disc of a cylinder, the apex of a cone.
    """
    rxy, ux, uy = _horizontal(p, ob)
    z = p[2]
    if z <= ob.h:
        rho = rxy - ob.radius_at(z)
        dz = ob.r / ob.h if ob.cone else 0.0  # ∂(−r_j(z))/∂z
        return rho, (ux, uy, dz)
    if not cap:
        return math.inf, (0.0, 0.0, 0.0)
    # Nearest point of the top: the disc of radius r at z = h (cylinder), the apex (cone).
    top_radius = 0.0 if ob.cone else ob.r
    if rxy <= top_radius:
        qx, qy = p[0], p[1]
    else:
        qx, qy = ob.cx + top_radius * ux, ob.cy + top_radius * uy
    d = (p[0] - qx, p[1] - qy, z - ob.h)
    dist = norm(d)
    return dist, (d[0] / dist, d[1] / dist, d[2] / dist)


def inside(p: Sequence[float], ob: Obstacle) -> bool:
    """Direct point-in-solid test (boundary counts as inside)."""
    rxy, _, _ = _horizontal(p, ob)
    return p[2] <= ob.h and rxy <= ob.radius_at(p[2])


def clearance(p: Sequence[float], ob: Obstacle) -> tuple[float, Vec3]:
    """Signed Euclidean distance to the solid (negative inside) and its gradient.

    Works in the (ρ_xy, z) half-plane, where both solids are convex regions, by finding the
    nearest boundary point directly: clamping to the cylinder's quarter-plane, projecting on
    the cone's generator ray from the apex.
    """
    rxy, ux, uy = _horizontal(p, ob)
    z = p[2]
    if not ob.cone:
        if inside(p, ob):
            to_side, to_top = ob.r - rxy, ob.h - z
            if to_side <= to_top:
                return -to_side, (ux, uy, 0.0)
            return -to_top, (0.0, 0.0, 1.0)
        q_rho, q_z = min(rxy, ob.r), min(z, ob.h)
    else:
        # Generator ray from the apex (0, h) downwards along e = (r, −h)/|(r, −h)|.
        length = math.hypot(ob.r, ob.h)
        e_rho, e_z = ob.r / length, -ob.h / length
        t = rxy * e_rho + (z - ob.h) * e_z
        if inside(p, ob):
            # Nearest boundary point is the foot on the (infinite downward) generator.
            q_rho, q_z = t * e_rho, ob.h + t * e_z
            d_rho, d_z = q_rho - rxy, q_z - z
            dist = math.hypot(d_rho, d_z)
            # Outward normal of the slant in (ρ, z): (h, r)/|(r, −h)| = (−e_z, e_rho).
            return -dist, (-e_z * ux, -e_z * uy, e_rho)
        t = max(t, 0.0)
        q_rho, q_z = t * e_rho, ob.h + t * e_z
    d_rho, d_z = rxy - q_rho, z - q_z
    dist = math.hypot(d_rho, d_z)
    if dist == 0.0:
        return 0.0, (0.0, 0.0, 0.0)
    return dist, (d_rho / dist * ux, d_rho / dist * uy, d_z / dist)


# ----------------------------------------------------------------------------------------
# Potentials and forces (Table 1 symbols)


def goal_distance(p: Sequence[float], g: Sequence[float]) -> tuple[float, Vec3]:
    """ρ_g and ∂ρ_g/∂X (taken as 0 at the target, where it is undefined)."""
    d = (p[0] - g[0], p[1] - g[1], p[2] - g[2])
    rg = norm(d)
    if rg == 0.0:
        return 0.0, (0.0, 0.0, 0.0)
    return rg, (d[0] / rg, d[1] / rg, d[2] / rg)


def u_att(p: Sequence[float], g: Sequence[float], k_att: float) -> float:
    """U_att = ½ K_att ρ_g² (docs/design.md §4.3)."""
    rg, _ = goal_distance(p, g)
    return 0.5 * k_att * rg * rg


def f_att(p: Sequence[float], g: Sequence[float], k_att: float) -> Vec3:
    """F_att = −∇U_att = −K_att (X − X_g)."""
    return (-k_att * (p[0] - g[0]), -k_att * (p[1] - g[1]), -k_att * (p[2] - g[2]))


def u_obs_traditional(rho: float, k_obs: float, rho_0: float) -> float:
    """½ K_obs (1/ρ − 1/ρ_0)² for 0 < ρ ≤ ρ_0, else 0."""
    if not 0.0 < rho <= rho_0:
        return 0.0
    gap = 1.0 / rho - 1.0 / rho_0
    return 0.5 * k_obs * gap * gap


def f_obs_traditional(rho: float, grad: Sequence[float], k_obs: float, rho_0: float) -> Vec3:
    """K_obs (1/ρ − 1/ρ_0) / ρ² · ∂ρ/∂X for 0 < ρ ≤ ρ_0, else 0."""
    if not 0.0 < rho <= rho_0:
        return (0.0, 0.0, 0.0)
    c = k_obs * (1.0 / rho - 1.0 / rho_0) / (rho * rho)
    return (c * grad[0], c * grad[1], c * grad[2])


@dataclass(frozen=True)
class Reach:
    """How the factor ρ_g^ℜ is bounded: floored (``follower_reach_floor``), capped and made
    (min(ρ_g, cap) / cap)^ℜ (``bounded_reach``), or neither; the floor wins over the cap."""

    floor: float | None = None
    cap: float | None = None

    def factor(self, rho_g: float, re: float) -> float:
        rg = rho_g if self.cap is None else min(rho_g, self.cap)
        if self.floor is not None:
            rg = max(rg, self.floor)
        return math.pow(rg if self.cap is None else rg / self.cap, re)

    def varies(self, rho_g: float) -> bool:
        """The factor changes with ρ_g here (F_obs2 is not zero)."""
        return (self.floor is None or rho_g >= self.floor) and (
            self.cap is None or rho_g <= self.cap
        )


def u_obs_improved(
    rho: float, rho_g: float, k_obs: float, rho_0: float, re: float, reach: Reach = Reach()
) -> float:
    """The paper's improved potential ½ K_obs (1/ρ − 1/ρ_0)² ρ_g^ℜ (bounded as ``reach``
    says)."""
    return u_obs_traditional(rho, k_obs, rho_0) * reach.factor(rho_g, re)


def f_obs1(
    rho: float,
    grad: Sequence[float],
    rho_g: float,
    k_obs: float,
    rho_0: float,
    re: float,
    reach: Reach = Reach(),
) -> Vec3:
    """F_obs1 = K_obs (1/ρ − 1/ρ_0) ρ_g^ℜ / ρ² · ∂ρ/∂X."""
    f = f_obs_traditional(rho, grad, k_obs, rho_0)
    s = reach.factor(rho_g, re)
    return (s * f[0], s * f[1], s * f[2])


def f_obs2(
    rho: float,
    rho_g: float,
    grad_g: Sequence[float],
    k_obs: float,
    rho_0: float,
    re: float,
    reach: Reach = Reach(),
) -> Vec3:
    """F_obs2 = −(ℜ/2) K_obs (1/ρ − 1/ρ_0)² ρ_g^(ℜ−1) · ∂ρ_g/∂X.

    With a floor the factor is max(ρ_g, floor)^ℜ, constant (no F_obs2) where it binds; with
    a cap it is over cap^ℜ, constant beyond the cap. At the target ∂ρ_g/∂X is taken as 0.
    """
    if not 0.0 < rho <= rho_0 or rho_g == 0.0 or not reach.varies(rho_g):
        return (0.0, 0.0, 0.0)
    gap = 1.0 / rho - 1.0 / rho_0
    c = -0.5 * re * k_obs * gap * gap * math.pow(rho_g, re - 1.0)
    if reach.cap is not None:
        c /= math.pow(reach.cap, re)
    return (c * grad_g[0], c * grad_g[1], c * grad_g[2])


def f_obs_improved(
    p: Sequence[float],
    g: Sequence[float],
    ob: Obstacle,
    k_obs: float,
    rho_0: float,
    re: float,
    cap: bool = False,
    reach: Reach = Reach(),
) -> Vec3:
    """F_obs = F_obs1 + F_obs2 of one drone and one obstacle."""
    rho, grad = paper_rho(p, ob, cap)
    rg, grad_g = goal_distance(p, g)
    a = f_obs1(rho, grad, rg, k_obs, rho_0, re, reach)
    b = f_obs2(rho, rg, grad_g, k_obs, rho_0, re, reach)
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def u_rep(points: Sequence[Sequence[float]], i: int, k_rep: float, rho_rep0: float) -> float:
    """Σ_k≠i ½ K_rep (1/ρ − 1/ρ_rep0)² over the drones within ρ_rep0 of drone i."""
    total = 0.0
    for k, q in enumerate(points):
        if k == i:
            continue
        d = norm([points[i][a] - q[a] for a in range(3)])
        if 0.0 < d <= rho_rep0:
            gap = 1.0 / d - 1.0 / rho_rep0
            total += 0.5 * k_rep * gap * gap
    return total


def f_rep(points: Sequence[Sequence[float]], i: int, k_rep: float, rho_rep0: float) -> Vec3:
    """Σ_k≠i K_rep (1/ρ − 1/ρ_rep0) / ρ² · ∂ρ/∂X_i (the paper's F_rep), 0 for coincident."""
    fx = fy = fz = 0.0
    for k, q in enumerate(points):
        if k == i:
            continue
        d = [points[i][a] - q[a] for a in range(3)]
        dist = norm(d)
        if 0.0 < dist <= rho_rep0:
            c = k_rep * (1.0 / dist - 1.0 / rho_rep0) / (dist * dist) / dist
            fx, fy, fz = fx + c * d[0], fy + c * d[1], fz + c * d[2]
    return (fx, fy, fz)


# ----------------------------------------------------------------------------------------
# Local minima and slots


def type1_angle(rho_axis: float, r_j: float) -> float:
    """θ = arcsin(r_j / ρ_axis); π/2 where the drone is within the radius (docs/design.md §4.5)."""
    if rho_axis <= r_j:
        return math.pi / 2
    return math.asin(r_j / rho_axis)


def rotate_z(v: Sequence[float], angle: float) -> Vec3:
    c, s = math.cos(angle), math.sin(angle)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def type2_weights(rhos: Sequence[float], rho_0: float) -> list[float]:
    """ρ_j / Σ_k ρ_k over the obstacles within ρ_0 (0 for the others)."""
    active = [r if r <= rho_0 else 0.0 for r in rhos]
    total = sum(active)
    return [a / total if total > 0 else 0.0 for a in active]


def slot(l_i: float, alpha: float, beta: float) -> Vec3:
    """The paper's X_g − X_0: (−l cos α cos β, −l sin α cos β, −l sin β)."""
    return (
        -l_i * math.cos(alpha) * math.cos(beta),
        -l_i * math.sin(alpha) * math.cos(beta),
        -l_i * math.sin(beta),
    )


# ----------------------------------------------------------------------------------------
# Test support: seeded samples built directly in each region, and finite differences.
# (numpy only; nothing here knows apf_mav.)


#: Samples keep at least this far from every kink and discontinuity (z = h, ρ = ρ_0, the
#: axis, region boundaries of the clearance).
MARGIN = 0.05


def random_obstacle(rng: np.random.Generator, cone: bool, spread: float = 50.0) -> Obstacle:
    return Obstacle(
        cx=float(rng.uniform(-spread, spread)),
        cy=float(rng.uniform(-spread, spread)),
        r=float(rng.uniform(1.0, 5.0)),
        h=float(rng.uniform(8.0, 40.0)),
        cone=cone,
    )


def obstacle_arrays(
    obs: Sequence[Obstacle],
) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """(center (m, 2), radius (m,), height (m,), is_cone (m,)) of a list of obstacles."""
    return (
        np.array([[o.cx, o.cy] for o in obs], dtype=float).reshape(-1, 2),
        np.array([o.r for o in obs], dtype=float),
        np.array([o.h for o in obs], dtype=float),
        np.array([o.cone for o in obs], dtype=bool),
    )


def _place(ob: Obstacle, rxy: float, z: float, phi: float) -> Vec3:
    return (ob.cx + rxy * math.cos(phi), ob.cy + rxy * math.sin(phi), z)


def _cone_frame(ob: Obstacle) -> tuple[float, float]:
    """Unit generator direction e = (e_rho, e_z) from the apex downwards, (ρ_xy, z) plane."""
    length = math.hypot(ob.r, ob.h)
    return ob.r / length, -ob.h / length


def sample_paper_region(
    rng: np.random.Generator, ob: Obstacle, rho_lo: float, rho_hi: float, above: bool
) -> tuple[Vec3, float]:
    """A point with paper distance ρ ∈ [rho_lo, rho_hi], below the top or (capped) above it.

    Returns the point and its smallest distance to a kink (axis, z = h, cap rim edge).
    """
    phi = float(rng.uniform(0.0, 2.0 * math.pi))
    rho = float(rng.uniform(rho_lo, rho_hi))
    if not above:
        z = ob.h - float(rng.uniform(MARGIN, 10.0))
        rxy = rho + ob.radius_at(z)
        return _place(ob, rxy, z, phi), min(rxy, ob.h - z)
    if not ob.cone and rng.uniform() < 0.5 and ob.r > 2 * MARGIN:
        # Straight above the cap disc: ρ is the height above the top.
        rxy = float(rng.uniform(MARGIN, ob.r - MARGIN))
        rho = max(rho, MARGIN)
        return _place(ob, rxy, ob.h + rho, phi), min(rxy, ob.r - rxy, rho)
    # Beyond the rim edge (cylinder) or the apex (cone), at elevation psi.
    psi = float(rng.uniform(0.15, math.pi / 2 - 0.15))
    top = 0.0 if ob.cone else ob.r
    over, dz = rho * math.cos(psi), rho * math.sin(psi)
    rxy = top + over
    return _place(ob, rxy, ob.h + dz, phi), min(rxy, dz, over)


CYLINDER_REGIONS = ("side", "top", "rim", "inside_side", "inside_top")
CONE_REGIONS = ("slant", "apex", "inside")


def sample_clearance_region(
    rng: np.random.Generator, ob: Obstacle, region: str
) -> tuple[Vec3, float]:
    """A point in one region of the signed clearance, and its distance to the region's edges."""
    phi = float(rng.uniform(0.0, 2.0 * math.pi))
    m = MARGIN
    if region == "side":
        d, z = float(rng.uniform(m, 4.0)), ob.h - float(rng.uniform(m, 10.0))
        return _place(ob, ob.r + d, z, phi), min(d, ob.h - z)
    if region == "top":
        rxy, dz = float(rng.uniform(m, ob.r - m)), float(rng.uniform(m, 3.0))
        return _place(ob, rxy, ob.h + dz, phi), min(rxy, ob.r - rxy, dz)
    if region == "rim":
        over, dz = float(rng.uniform(m, 3.0)), float(rng.uniform(m, 3.0))
        return _place(ob, ob.r + over, ob.h + dz, phi), min(over, dz)
    if region == "inside_side":
        side = float(rng.uniform(m, ob.r - m))  # depth below the side
        depth_top = side + float(rng.uniform(m, 5.0))
        rxy = ob.r - side
        return _place(ob, rxy, ob.h - depth_top, phi), min(rxy, depth_top - side)
    if region == "inside_top":
        side = float(rng.uniform(3 * m, ob.r - m))
        depth_top = float(rng.uniform(m, side - m))
        rxy = ob.r - side
        return _place(ob, rxy, ob.h - depth_top, phi), min(rxy, depth_top, side - depth_top)
    e_rho, e_z = _cone_frame(ob)
    n_rho, n_z = -e_z, e_rho  # outward normal of the slant
    if region == "slant":
        t, d = float(rng.uniform(m, 12.0)), float(rng.uniform(m, 4.0))
        rxy, z = t * e_rho + d * n_rho, ob.h + t * e_z + d * n_z
        return _place(ob, rxy, z, phi), min(t, d, abs(z - ob.h), rxy)
    if region == "apex":
        lo = math.atan2(n_z, n_rho) + 0.1  # the normal's elevation: the apex region starts
        psi = float(rng.uniform(lo, math.pi / 2 - 0.1))
        d = float(rng.uniform(m, 4.0))
        rxy, dz = d * math.cos(psi), d * math.sin(psi)
        return _place(ob, rxy, ob.h + dz, phi), min(d, rxy, d * math.sin(psi - lo + 0.1))
    if region == "inside":
        t = float(rng.uniform(1.0, 12.0))
        d_max = (t * e_rho - 2 * m) / (-e_z)
        d = float(rng.uniform(m, max(m, 0.9 * d_max)))
        rxy, z = t * e_rho - d * n_rho, ob.h + t * e_z - d * n_z
        return _place(ob, rxy, z, phi), min(d, rxy)
    raise ValueError(region)


def fd_gradient(
    fn: Callable[[FloatArray], FloatArray], points: FloatArray, steps: FloatArray
) -> FloatArray:
    """Central differences of a vectorised scalar field ``fn: (k, 3) -> (k,)`` at (k, 3).

    ``steps`` (k,) is each point's own step.
    """
    k = len(points)
    out = np.empty((k, 3))
    for a in range(3):
        e = np.zeros((k, 3))
        e[:, a] = steps
        out[:, a] = (fn(points + e) - fn(points - e)) / (2 * steps)
    return out
