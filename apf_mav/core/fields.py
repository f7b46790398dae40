"""Potential fields and their forces (negative gradients), vectorised over pairs.

Notation follows the paper: ρ_g distance to the target, ρ_obs the paper's obstacle distance
(:func:`apf_mav.geometry.paper_distance`), ρ_0 the obstacle influence distance, ℜ the
reach exponent.

* attraction: U_att = ½ K_att ρ_g² (docs/design.md §4.3), F_att = −K_att (X − X_g);
* traditional repulsion: U = ½ K_obs (1/ρ − 1/ρ_0)² for 0 < ρ ≤ ρ_0;
* improved repulsion: U = ½ K_obs (1/ρ − 1/ρ_0)² · ρ_g^ℜ, whose force is F_obs1 + F_obs2:
  F_obs1 = K_obs (1/ρ − 1/ρ_0) ρ_g^ℜ / ρ² · ∂ρ/∂X (away from the obstacle),
  F_obs2 = −(ℜ/2) K_obs (1/ρ − 1/ρ_0)² ρ_g^(ℜ−1) · ∂ρ_g/∂X (towards the target);
* inter-drone repulsion: U = ½ K_rep (1/ρ − 1/ρ_rep0)² for 0 < ρ ≤ ρ_rep0.

The paper's F_obs1 as printed reads "+ ∂ρ/∂X"; −∇U gives exactly that since
∂/∂ρ (1/ρ − 1/ρ_0)² = −2 (1/ρ − 1/ρ_0)/ρ². Both signs are right (docs/design.md §4.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from apf_mav.core.geometry import FloatArray, IntArray
from apf_mav.core.jit import as_kernel_array, kernel

#: ρ_g below this is treated as this in ρ_g^(ℜ−1) and in ∂ρ_g/∂X (which is undefined at
#: the target): ρ_g^(ℜ−1) diverges there (docs/design.md §4.4).
GOAL_EPS = 1e-9

#: ρ_obs (or the inter-drone distance) is floored here. The potentials are undefined for
#: ρ ≤ 0 (inside the obstacle); flooring keeps the force finite, huge, and pointing out.
RHO_FLOOR = 1e-6


def attraction(
    positions: FloatArray, targets: FloatArray, k_att: float
) -> tuple[FloatArray, FloatArray]:
    """U_att (n,) and F_att (n, 3)."""
    return goal_fields(positions, targets, k_att)[2:]


def goal_terms(positions: FloatArray, targets: FloatArray) -> tuple[FloatArray, FloatArray]:
    """ρ_g (n,) and ∂ρ_g/∂X (n, 3), the latter zero at the target."""
    return goal_fields(positions, targets, 1.0)[:2]


def goal_fields(
    positions: FloatArray, targets: FloatArray, k_att: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`goal_terms` and :func:`attraction` at once: ρ_g, ∂ρ_g/∂X, U_att, F_att."""
    return _goal_fields(as_kernel_array(positions), as_kernel_array(targets), float(k_att))


@kernel(
    "Tuple((float64[::1], float64[:, ::1], float64[::1], float64[:, ::1]))"
    "(float64[:, ::1], float64[:, ::1], float64)"
)
def _goal_fields(
    positions: FloatArray, targets: FloatArray, k_att: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    n = len(positions)
    rho_g = np.empty(n)
    grad = np.empty((n, 3))
    u = np.empty(n)
    f = np.empty((n, 3))
    for i in range(n):
        d0 = positions[i, 0] - targets[i, 0]
        d1 = positions[i, 1] - targets[i, 1]
        d2 = positions[i, 2] - targets[i, 2]
        squared = d0 * d0 + d1 * d1 + d2 * d2
        rho_g[i] = math.sqrt(squared)
        inv = max(rho_g[i], GOAL_EPS)
        grad[i, 0], grad[i, 1], grad[i, 2] = d0 / inv, d1 / inv, d2 / inv
        u[i] = 0.5 * k_att * squared
        f[i, 0], f[i, 1], f[i, 2] = -k_att * d0, -k_att * d1, -k_att * d2
    return rho_g, grad, u, f


@dataclass(frozen=True, slots=True)
class Repulsion:
    """Obstacle repulsion of each pair, and its sums per drone.

    Attributes
    ----------
    potential : (P,) U_obs of the pair (0 outside ρ_0)
    force : (P, 3) F_obs = F_obs1 + F_obs2 of the pair
    active : (P,) 0 < ρ ≤ ρ_0 (ρ floored at RHO_FLOOR)
    drone_potential, drone_force, drone_active : (n,), (n, 3), (n,) per drone the sum of
        its pairs' potentials and forces, and how many of them are active
    """

    potential: FloatArray
    force: FloatArray
    active: np.ndarray
    drone_potential: FloatArray
    drone_force: FloatArray
    drone_active: FloatArray


def obstacle_repulsion(
    rho: FloatArray,
    grad_rho: FloatArray,
    pi: IntArray,
    rho_g: FloatArray,
    grad_rho_g: FloatArray,
    *,
    k_obs: float,
    rho_0: float,
    reach_exponent: float,
    improved: bool,
    rho_g_floor: FloatArray | None = None,
    rho_g_cap: float | None = None,
) -> Repulsion:
    """Traditional or improved (× ρ_g^ℜ) repulsion of each (drone ``pi``, obstacle) pair.

    Parameters
    ----------
    rho, grad_rho : (P,), (P, 3) the paper's ρ_obs and its gradient
    pi : (P,) drone index of each pair
    rho_g, grad_rho_g : (n,), (n, 3) distance to target and its gradient per drone
    improved : multiply by ρ_g^ℜ (the paper's method) or not (traditional APF)
    rho_g_floor : (n,) optional; the factor uses max(ρ_g, floor) (``follower_reach_floor``),
        whose gradient is zero where the floor binds.
    rho_g_cap : optional (``bounded_reach``); the factor becomes (min(ρ_g, cap) / cap)^ℜ:
        the classic repulsion beyond ``cap`` of the target, fading as the paper's ρ_g^ℜ
        within it; its gradient is zero where the cap binds. With a floor as well, the
        floor wins.
    """
    n = len(rho_g)
    sums = _repulsion(
        as_kernel_array(rho), as_kernel_array(grad_rho), as_kernel_array(pi, np.intp),
        as_kernel_array(rho_g), as_kernel_array(grad_rho_g),
        np.zeros(n) if rho_g_floor is None else as_kernel_array(rho_g_floor),
        float(k_obs), float(rho_0), float(reach_exponent), bool(improved),
        -1.0 if rho_g_cap is None else float(rho_g_cap),
    )  # fmt: skip
    return Repulsion(*sums)


@kernel(
    "Tuple((float64[::1], float64[:, ::1], boolean[::1], float64[::1], float64[:, ::1],"
    " float64[::1]))(float64[::1], float64[:, ::1], intp[::1], float64[::1], float64[:, ::1],"
    " float64[::1], float64, float64, float64, boolean, float64)"
)
def _repulsion(
    rho: FloatArray, grad_rho: FloatArray, pi: IntArray, rho_g: FloatArray,
    grad_rho_g: FloatArray, floor: FloatArray, k_obs: float, rho_0: float,
    reach_exponent: float, improved: bool, cap: float,
) -> tuple[FloatArray, FloatArray, np.ndarray, FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """:func:`obstacle_repulsion` (``cap`` < 0: no cap; a floor of 0 binds nowhere)."""
    n, n_pairs = len(rho_g), len(rho)
    # Per drone the reach factor ρ_g^ℜ (floored, capped) and its derivative in ρ_g.
    factor = np.ones(n)
    dfactor = np.zeros(n)
    if improved:
        for i in range(n):
            rg = rho_g[i] if cap < 0.0 else min(rho_g[i], cap)
            rg = max(rg, floor[i])
            factor[i] = rg**reach_exponent  # exactly 0 at the target
            dfactor[i] = reach_exponent * max(rg, GOAL_EPS) ** (reach_exponent - 1.0)
            if cap >= 0.0:  # the factor is 1 (classic) where the cap binds
                if rho_g[i] > cap:
                    dfactor[i] = 0.0
                unit = cap**reach_exponent
                factor[i] /= unit
                dfactor[i] /= unit
            if rho_g[i] < floor[i]:
                dfactor[i] = 0.0
    potential = np.zeros(n_pairs)
    force = np.zeros((n_pairs, 3))
    active = rho <= rho_0
    u_sum = np.zeros(n)
    f_sum = np.zeros((n, 3))
    count = np.zeros(n)
    for p in range(n_pairs):
        if not active[p]:
            continue
        i = pi[p]
        if i < 0 or i >= n:
            raise IndexError("obstacle_repulsion: a pair's drone index is out of range")
        r = max(rho[p], RHO_FLOOR)
        inv_gap = 1.0 / r - 1.0 / rho_0
        slope = k_obs * inv_gap / (r * r)  # −dU/dρ per unit factor: K (1/ρ − 1/ρ0) / ρ²
        half_sq = 0.5 * k_obs * inv_gap * inv_gap
        pull = half_sq * dfactor[i]
        potential[p] = half_sq * factor[i]
        for c in range(3):
            force[p, c] = slope * factor[i] * grad_rho[p, c] - pull * grad_rho_g[i, c]
            f_sum[i, c] += force[p, c]
        u_sum[i] += potential[p]
        count[i] += 1.0
    return potential, force, active, u_sum, f_sum, count


@kernel(
    "float64(float64[:, ::1], intp, intp, float64, float64, float64[::1], float64[:, ::1])"
)
def _add_drone_pair(
    positions: FloatArray, i: int, k: int, k_rep: float, rho_rep0: float,
    potential: FloatArray, force: FloatArray,
) -> float:  # fmt: skip
    """Add the repulsion of drones ``i`` and ``k`` to both (in place); returns their
    distance (nan for a drone not seen yet, which repels nothing)."""
    d0 = positions[i, 0] - positions[k, 0]
    d1 = positions[i, 1] - positions[k, 1]
    d2 = positions[i, 2] - positions[k, 2]
    d = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if not d <= rho_rep0:
        return d
    r = max(d, RHO_FLOOR)
    inv_gap = 1.0 / r - 1.0 / rho_rep0
    u = 0.5 * k_rep * inv_gap * inv_gap
    c = k_rep * inv_gap / (r * r * r)  # zero direction for coincident drones
    potential[i] += u
    potential[k] += u
    force[i, 0] += c * d0
    force[i, 1] += c * d1
    force[i, 2] += c * d2
    force[k, 0] -= c * d0
    force[k, 1] -= c * d1
    force[k, 2] -= c * d2
    return d


def drone_repulsion(
    positions: FloatArray,
    pi: IntArray,
    pk: IntArray,
    *,
    k_rep: float,
    rho_rep0: float,
) -> tuple[FloatArray, FloatArray]:
    """Inter-drone potential (n,) and force (n, 3), summed over unordered pairs (i, k).

    U_rep^i = Σ_k ½ K_rep (1/ρ_ik − 1/ρ_rep0)² for 0 < ρ_ik ≤ ρ_rep0, and
    F_rep^i = Σ_k K_rep (1/ρ_ik − 1/ρ_rep0) / ρ_ik² · (X_i − X_k)/ρ_ik.
    Coincident drones have no defined direction: their pair contributes zero force (and the
    floored, finite potential).
    """
    return _drone_repulsion_pairs(
        as_kernel_array(positions), as_kernel_array(pi, np.intp), as_kernel_array(pk, np.intp),
        float(k_rep), float(rho_rep0),
    )  # fmt: skip


@kernel(
    "Tuple((float64[::1], float64[:, ::1]))(float64[:, ::1], intp[::1], intp[::1], float64,"
    " float64)"
)
def _drone_repulsion_pairs(
    positions: FloatArray, pi: IntArray, pk: IntArray, k_rep: float, rho_rep0: float
) -> tuple[FloatArray, FloatArray]:
    """:func:`drone_repulsion`: each pair's terms added to both drones."""
    n = len(positions)
    potential = np.zeros(n)
    force = np.zeros((n, 3))
    for p in range(len(pi)):
        i, k = pi[p], pk[p]
        if i < 0 or i >= n or k < 0 or k >= n:
            raise IndexError("drone_repulsion: a pair's drone index is out of range")
        _add_drone_pair(positions, i, k, k_rep, rho_rep0, potential, force)
    return potential, force


def drone_repulsion_dense(
    positions: FloatArray, *, k_rep: float, rho_rep0: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`drone_repulsion` over all pairs of a small fleet, as (n, n) matrices.

    Returns the potential (n,), the force (n, 3) and the distance matrix (n, n) (``inf`` on
    the diagonal), which the collision guard reuses.
    """
    return _drone_repulsion_dense(as_kernel_array(positions), float(k_rep), float(rho_rep0))


@kernel(
    "Tuple((float64[::1], float64[:, ::1], float64[:, ::1]))(float64[:, ::1], float64, float64)"
)
def _drone_repulsion_dense(
    positions: FloatArray, k_rep: float, rho_rep0: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`drone_repulsion_dense`: each pair once, its terms added to both drones."""
    n = len(positions)
    potential = np.zeros(n)
    force = np.zeros((n, 3))
    dist = np.empty((n, n))
    for i in range(n):
        dist[i, i] = np.inf
        for k in range(i + 1, n):
            dist[i, k] = dist[k, i] = _add_drone_pair(
                positions, i, k, k_rep, rho_rep0, potential, force
            )
    return potential, force, dist
