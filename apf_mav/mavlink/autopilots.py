"""Which autopilot a HEARTBEAT comes from, and its mode by name."""

from __future__ import annotations

from apf_mav.mavlink import ardupilot, px4
from apf_mav.mavlink.ardupilot import ARDUPILOT
from apf_mav.mavlink.autopilot import Autopilot
from apf_mav.mavlink.protocol import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
)
from apf_mav.mavlink.px4 import PX4

__all__ = ["autopilot_for", "decode_mode"]


def autopilot_for(mav_autopilot: int) -> Autopilot:
    """The autopilot of a HEARTBEAT's ``autopilot`` field (PX4 unless it says ArduPilot)."""
    return ARDUPILOT if mav_autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA else PX4


def decode_mode(autopilot: int, base_mode: int, custom_mode: int) -> str:
    """A HEARTBEAT's flight mode as a name: PX4 and ArduCopter decoded, others numbered."""
    if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return f"BASE({base_mode})"
    if autopilot == MAV_AUTOPILOT_PX4:
        return px4.mode_name(custom_mode)
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ardupilot.mode_name(custom_mode)
    return f"MODE({custom_mode})"
