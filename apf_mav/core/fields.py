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

from dataclasses import dataclass

import numpy as np

from apf_mav.core.geometry import FloatArray, IntArray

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
    diff = positions - targets
    return 0.5 * k_att * np.einsum("ij,ij->i", diff, diff), -k_att * diff


def goal_terms(positions: FloatArray, targets: FloatArray) -> tuple[FloatArray, FloatArray]:
    """ρ_g (n,) and ∂ρ_g/∂X (n, 3), the latter zero at the target."""
    diff = positions - targets
    rho_g = np.sqrt(np.einsum("ij,ij->i", diff, diff))
    grad = diff / np.maximum(rho_g, GOAL_EPS)[:, None]
    return rho_g, grad


@dataclass(frozen=True, slots=True)
class Repulsion:
    """Obstacle repulsion of each pair.

    Attributes
    ----------
    potential : (P,) U_obs of the pair (0 outside ρ_0)
    force : (P, 3) F_obs = F_obs1 + F_obs2 of the pair
    active : (P,) 0 < ρ ≤ ρ_0 (ρ floored at RHO_FLOOR)
    """

    potential: FloatArray
    force: FloatArray
    active: np.ndarray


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
    active = rho <= rho_0
    r = np.maximum(rho, RHO_FLOOR)
    inv_gap = np.where(active, 1.0 / r - 1.0 / rho_0, 0.0)
    # −dU/dρ per unit factor: K (1/ρ − 1/ρ0) / ρ².
    slope = k_obs * inv_gap / (r * r)
    half_sq = 0.5 * k_obs * inv_gap * inv_gap
    if not improved:
        return Repulsion(half_sq, slope[:, None] * grad_rho, active)
    rg = rho_g if rho_g_cap is None else np.minimum(rho_g, rho_g_cap)
    if rho_g_floor is not None:
        rg = np.maximum(rg, rho_g_floor)
    rg_safe = np.maximum(rg, GOAL_EPS)
    factor = rg**reach_exponent  # ρ_g^ℜ, exactly 0 at the target
    # d(ρ_g^ℜ)/dρ_g = ℜ ρ_g^(ℜ−1); zero where the floor or the cap binds.
    dfactor = reach_exponent * rg_safe ** (reach_exponent - 1.0)
    if rho_g_cap is not None:
        dfactor = np.where(rho_g <= rho_g_cap, dfactor, 0.0)
        unit = rho_g_cap**reach_exponent  # the factor is 1 (classic) where the cap binds
        factor = factor / unit
        dfactor = dfactor / unit
    if rho_g_floor is not None:
        dfactor = np.where(rho_g >= rho_g_floor, dfactor, 0.0)
    f1 = (slope * factor[pi])[:, None] * grad_rho
    f2 = -(half_sq * dfactor[pi])[:, None] * grad_rho_g[pi]
    return Repulsion(half_sq * factor[pi], f1 + f2, active)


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
    n = len(positions)
    potential = np.zeros(n)
    force = np.zeros((n, 3))
    if len(pi) == 0:
        return potential, force
    diff = positions[pi] - positions[pk]
    dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
    active = dist <= rho_rep0
    if not active.any():
        return potential, force
    pi, pk, diff, dist = pi[active], pk[active], diff[active], dist[active]
    r = np.maximum(dist, RHO_FLOOR)
    inv_gap = 1.0 / r - 1.0 / rho_rep0
    u = 0.5 * k_rep * inv_gap * inv_gap
    # Zero direction for coincident drones: diff is exactly 0 there.
    f = (k_rep * inv_gap / (r * r * r))[:, None] * diff
    potential += np.bincount(pi, u, n) + np.bincount(pk, u, n)
    for axis in range(3):
        force[:, axis] += np.bincount(pi, f[:, axis], n) - np.bincount(pk, f[:, axis], n)
    return potential, force


def drone_repulsion_dense(
    positions: FloatArray, *, k_rep: float, rho_rep0: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`drone_repulsion` over all pairs of a small fleet, as (n, n) matrices.

    Returns the potential (n,), the force (n, 3) and the distance matrix (n, n) (``inf`` on
    the diagonal), which the collision guard reuses.
    """
    diff = positions[:, None, :] - positions[None, :, :]
    dist = np.sqrt(np.einsum("ikc,ikc->ik", diff, diff))
    np.fill_diagonal(dist, np.inf)
    active = dist <= rho_rep0
    r = np.maximum(dist, RHO_FLOOR)
    inv_gap = np.where(active, 1.0 / r - 1.0 / rho_rep0, 0.0)
    potential = 0.5 * k_rep * np.einsum("ik,ik->i", inv_gap, inv_gap)
    coeff = k_rep * inv_gap / (r * r * r)
    force = np.einsum("ik,ikc->ic", coeff, diff)
    return potential, force, dist


def sum_pairs(values: FloatArray, pi: IntArray, n: int, dense_m: int | None) -> FloatArray:
    """Sum per-pair values (P,) or (P, 3) into per-drone sums (n,) or (n, 3).

    ``dense_m`` is the obstacle count when the pairs are the dense drone-major layout, which
    turns the sum into a cheap reshape.
    """
    out: FloatArray
    if dense_m is not None:
        if values.ndim == 1:
            out = values.reshape(n, dense_m).sum(axis=1)
        else:
            out = values.reshape(n, dense_m, values.shape[1]).sum(axis=1)
    elif values.ndim == 1:
        out = np.bincount(pi, values, n).astype(float)
    else:
        out = np.stack(
            [np.bincount(pi, values[:, a], n) for a in range(values.shape[1])], axis=1
        ).astype(float)
    return out
