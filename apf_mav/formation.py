"""Leader–follower slots in the paper's l-α-β form (world frame, no leader heading).

For follower i with following distance l_i, horizontal angle α_i and vertical angle β_i::

    X_g = X_0 − l cos α cos β
    Y_g = Y_0 − l sin α cos β
    Z_g = Z_0 − l sin β

An *offset* is the same slot written as the vector X_g − X_0.
"""

from __future__ import annotations

import numpy as np

from apf_mav.geometry import FloatArray


def slot_offset(distance: float, azimuth: float, elevation: float) -> FloatArray:
    """X_g − X_0 for one follower; angles in radians. Shape (3,)."""
    cb = np.cos(elevation)
    return -distance * np.array(
        [np.cos(azimuth) * cb, np.sin(azimuth) * cb, np.sin(elevation)], dtype=float
    )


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
    positions: FloatArray, goal: FloatArray, offsets: FloatArray, leader: int
) -> FloatArray:
    """Each drone's target: the goal for the leader, leader position + offset for followers.

    Parameters
    ----------
    positions : (n, 3) current positions
    goal : (3,) the leader's goal
    offsets : (n, 3) slot offsets, the leader's row ignored
    leader : index of the leader
    """
    out = positions[leader] + offsets
    out[leader] = goal
    return out  # type: ignore[no-any-return]


def final_positions(goal: FloatArray, offsets: FloatArray, leader: int) -> FloatArray:
    """Where every drone ends when the formation has arrived: goal + offsets. (n, 3)."""
    out = goal + offsets
    out[leader] = goal
    return out
