"""MAVLink at the edge: one place per autopilot (PX4, ArduPilot) for mode decoding, the
commanded mode and the failsafe parameters; the frame conversions; the enum values used.

- :mod:`~apf_mav.mavlink.autopilot` — the :class:`Autopilot` interface;
- :mod:`~apf_mav.mavlink.px4`, :mod:`~apf_mav.mavlink.ardupilot` — the two autopilots;
- :mod:`~apf_mav.mavlink.autopilots` — which one a HEARTBEAT is, and its mode names;
- :mod:`~apf_mav.mavlink.frames` — ENU ↔ NED, geodetic → ENU;
- :mod:`~apf_mav.mavlink.protocol` — MAVLink enum values and bits.
"""

from apf_mav.mavlink.ardupilot import ARDUPILOT
from apf_mav.mavlink.autopilot import Autopilot, Param
from apf_mav.mavlink.autopilots import autopilot_for, decode_mode
from apf_mav.mavlink.frames import enu_to_ned, geodetic_to_enu, ned_to_enu, point_to_enu
from apf_mav.mavlink.px4 import PX4

__all__ = [
    "ARDUPILOT",
    "PX4",
    "Autopilot",
    "Param",
    "autopilot_for",
    "decode_mode",
    "enu_to_ned",
    "geodetic_to_enu",
    "ned_to_enu",
    "point_to_enu",
]
