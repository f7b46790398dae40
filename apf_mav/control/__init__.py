"""Control: planner ticks → velocity setpoints (pure, no I/O), shared by the flight and by
``replay --replan``.

- :mod:`~apf_mav.control.setpoints` — :class:`SetpointLaw`, :func:`velocity_commands`,
  limits and yaw;
- :mod:`~apf_mav.control.barrier` — the velocity barrier around obstacles and vehicles.
"""

from apf_mav.control.barrier import safety_barrier
from apf_mav.control.setpoints import SetpointLaw, enforce_limits, velocity_commands, yaw_degrees

__all__ = ["SetpointLaw", "enforce_limits", "safety_barrier", "velocity_commands", "yaw_degrees"]
