"""The airframes the barrier's closed-loop tests simulate, and the cylinder they fly at."""

from __future__ import annotations

from apf_mav.control.barrier import Lag

PX4 = Lag(0.1, 0.75, 2.5)
COPTER = Lag(0.33, 0.45, 2.5)
MOCK = Lag(0.0, 0.35, 3.0)


class Cylinder:
    """A cylinder 1 m in radius and 20 m tall, its axis through the origin."""

    type = "cylinder"
    center = (0.0, 0.0)
    radius = 1.0
    height = 20.0
