"""Which live position samples the planner's detectors see as fresh (docs/design.md §4.10).

The flight and ``replay --replan`` both ask :class:`FreshSamples`, so a re-planned tick
sees exactly the samples the flight's planner took as fresh, and its trap detectors fire
where the flight's did.
"""

from __future__ import annotations

import numpy as np

from apf_mav.core.geometry import FloatArray
from apf_mav.planner.state import BoolArray

__all__ = ["FreshSamples"]


class FreshSamples:
    """A sample is fresh for the planner when it is new since the last tick *and* its
    vehicle has moved at least one planner step ``d`` since the last sample taken as fresh:
    offline every step moves ``d``, while a vehicle accelerating from a hover moves
    millimetres per tick, and |ΔU| < U_min would call it trapped.

    One instance per flight phase (the planner's state starts afresh with each phase).
    """

    def __init__(self, n: int, step: float) -> None:
        self.step = step
        self.reference = np.full((n, 3), np.nan)  # the last positions taken as fresh

    def __call__(self, positions: FloatArray, new: BoolArray) -> BoolArray:
        """(n,) fresh for the planner, given the (n, 3) positions and which are ``new``."""
        ref = self.reference
        first = np.isnan(ref[:, 0])
        moved = np.linalg.norm(positions - np.nan_to_num(ref), axis=1)
        fresh: BoolArray = new & (first | (moved >= self.step))
        ref[fresh] = positions[fresh]
        return fresh
