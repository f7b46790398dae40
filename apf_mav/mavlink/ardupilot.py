"""ArduPilot (ArduCopter): its mode numbers, and the parameters that keep a vehicle safe
without the controller."""

from __future__ import annotations

from apf_mav.mavlink.autopilot import Autopilot, Param
from apf_mav.mission import FlightConfig

__all__ = ["ARDUPILOT", "COPTER_MODES", "ArduCopter", "mode_name"]

#: ArduCopter's custom_mode numbers (also used by ArduPilot's multirotor MAV_TYPEs).
COPTER_MODES = {
    0: "STABILIZE",
    1: "ACRO",
    2: "ALT_HOLD",
    3: "AUTO",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    7: "CIRCLE",
    9: "LAND",
    11: "DRIFT",
    13: "SPORT",
    14: "FLIP",
    15: "AUTOTUNE",
    16: "POSHOLD",
    17: "BRAKE",
    18: "THROW",
    19: "AVOID_ADSB",
    20: "GUIDED_NOGPS",
    21: "SMART_RTL",
    22: "FLOWHOLD",
    23: "FOLLOW",
    24: "ZIGZAG",
    25: "SYSTEMID",
    26: "AUTOROTATE",
    27: "AUTO_RTL",
}

#: FS_GCS_ENABLE 5: land.
_FS_GCS_LAND = 5
#: GUID_TIMEOUT is never below this (s).
GUIDED_TIMEOUT_MIN_S = 1.0


def mode_name(custom_mode: int) -> str:
    """ArduCopter's ``custom_mode`` as a name (unknown: ``MODE(n)``)."""
    return COPTER_MODES.get(custom_mode, f"MODE({custom_mode})")


class ArduCopter(Autopilot):
    """ArduPilot's multicopter firmware."""

    name = "ArduPilot"
    commanded_mode = "GUIDED"

    def mode_name(self, custom_mode: int) -> str:
        return mode_name(custom_mode)

    def failsafe_params(
        self, flight: FlightConfig, home_xy: tuple[float, float], ground: float
    ) -> list[Param]:
        # Velocity targets expire after GUID_TIMEOUT.
        return [
            Param("FS_GCS_ENABLE", _FS_GCS_LAND, True),
            Param("GUID_TIMEOUT", max(float(flight.link_timeout_s), GUIDED_TIMEOUT_MIN_S), False),
        ]


ARDUPILOT = ArduCopter()
