"""Leader–follower slots in the paper's l-α-β form (world frame, no leader heading).

For follower i with following distance l_i, horizontal angle α_i and vertical angle β_i::

    X_g = X_0 − l cos α cos β
    Y_g = Y_0 − l sin α cos β
    Z_g = Z_0 − l sin β

An *offset* is the same slot written as the vector X_g − X_0.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from apf_mav.core.geometry import FloatArray
from apf_mav.core.jit import as_kernel_array, kernel


def slot_offset(distance: float, azimuth: float, elevation: float) -> FloatArray:
    """X_g − X_0 for one follower; angles in radians. Shape (3,)."""
    cb = np.cos(elevation)
    out: FloatArray = -distance * np.array(
        [np.cos(azimuth) * cb, np.sin(azimuth) * cb, np.sin(elevation)], dtype=float
    )
    return out


def slot_polar(offset: FloatArray) -> tuple[float, float, float]:
    """Inverse of :func:`slot_offset`: (l, α, β) in radians of an offset X_g − X_0.

    A zero offset has l = 0 and, by convention, α = β = 0.
    """
    v = -np.asarray(offset, dtype=float)
    distance = float(np.linalg.norm(v))
    if distance == 0.0:
        return 0.0, 0.0, 0.0
    elevation = float(np.arctan2(v[2], np.hypot(v[0], v[1])))
    azimuth = float(np.arctan2(v[1], v[0]))
    return distance, azimuth, elevation


def targets(
    positions: FloatArray,
    goal: FloatArray,
    offsets: FloatArray,
    leader: int | NDArray[np.intp],
) -> FloatArray:
    """Each drone's target: the goal for a leader, its leader's position + offset for a
    follower.

    Parameters
    ----------
    positions : (n, 3) current positions
    goal : (3,) the leader's goal, or (n, 3) one goal per drone (read for leaders only)
    offsets : (n, 3) slot offsets, leaders' rows ignored
    leader : index of the leader, or (n,) each drone's leader (several formations at once;
        a drone that is its own leader is a leader)
    """
    n = len(positions)
    if np.shape(offsets) != (n, 3):
        raise ValueError(f"offsets must have shape ({n}, 3), got {np.shape(offsets)}")
    goals = goal if np.shape(goal) == (n, 3) else np.broadcast_to(goal, (n, 3))
    leader_of = leader if np.shape(leader) == (n,) else np.broadcast_to(leader, (n,))
    return _targets(
        as_kernel_array(positions), as_kernel_array(goals), as_kernel_array(offsets),
        as_kernel_array(leader_of, np.intp),
    )  # fmt: skip


@kernel("float64[:, ::1](float64[:, ::1], float64[:, ::1], float64[:, ::1], intp[::1])")
def _targets(
    positions: FloatArray, goals: FloatArray, offsets: FloatArray, leader_of: NDArray[np.intp]
) -> FloatArray:
    """:func:`targets` of one goal per drone and each drone's leader."""
    out = np.empty_like(positions)
    n = len(positions)
    for i in range(n):
        lead = leader_of[i]
        if lead < 0 or lead >= n:
            raise IndexError("targets: a leader index is out of range")
        for c in range(3):
            out[i, c] = goals[i, c] if lead == i else positions[lead, c] + offsets[i, c]
    return out


def final_positions(goal: FloatArray, offsets: FloatArray, leader: int) -> FloatArray:
    """Where every drone ends when the formation has arrived: goal + offsets. (n, 3)."""
    out = goal + offsets
    out[leader] = goal
    return out


def error_stats(errors: FloatArray) -> tuple[float, float, float] | None:
    """(mean, p95, max) of ``errors`` (any shape, pooled); None when it is empty."""
    if errors.size == 0:
        return None
    return float(errors.mean()), float(np.percentile(errors, 95)), float(errors.max())


def formation_errors(positions: FloatArray, offsets: FloatArray, leader: int) -> FloatArray:
    """Each drone's distance to its slot, leader + offset; the leader's is 0.

    Parameters
    ----------
    positions : (..., n, 3) positions (a time series too: (g, n, 3))
    offsets : (n, 3) slot offsets
    leader : index of the leader

    Returns
    -------
    (..., n) metres
    """
    slots = positions[..., leader : leader + 1, :] + offsets
    out: FloatArray = np.linalg.norm(positions - slots, axis=-1)
    out[..., leader] = 0.0
    return out
