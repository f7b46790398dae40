"""ArduPilot (ArduCopter): its mode numbers, and the parameters that keep a vehicle safe
without the controller."""

from __future__ import annotations

from apf_mav.mavlink.autopilot import Autopilot, Lag, Param, VehicleView
from apf_mav.mission import FlightConfig

__all__ = ["ARDUPILOT", "COPTER_LAG", "COPTER_MODES", "ArduCopter", "mode_name"]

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
    28: "TURTLE",
}

#: FS_GCS_ENABLE: 5 Land; 7 Brake (or Land where it cannot brake), then hover.
_FS_GCS_LAND, _FS_GCS_BRAKE = 5, 7
#: FS_OPTIONS bit 2, "continue in GUIDED" (on an RC failsafe): kept clear.
_FS_OPTIONS_CONTINUE_GUIDED = 1 << 2
#: GUID_TIMEOUT's range (s): how long a velocity target is flown without a new one.
GUIDED_TIMEOUT_MIN_S, GUIDED_TIMEOUT_MAX_S = 0.1, 5.0
#: FS_GCS_TIMEOUT is never below this (s): MAVSDK sends its heartbeat at 1 Hz, so a shorter
#: timeout fires on a heartbeat merely late.
GCS_TIMEOUT_MIN_S = 2.0
#: MAVLink's MAV_STATE_STANDBY: before it, a mode command is overwritten by INITIAL_MODE.
MAV_STATE_STANDBY = 3
#: Messages of a refused arming that pass once the estimator has settled.
_SETTLING = ("Need Position Estimate", "waiting for home", "inconsistent", "Throttle")
#: ArduCopter's velocity response, measured on 4.6.2 SITL: the setpoint takes effect after
#: 0.33 s, then a 0.45 s lag, at most 2.5 m/s² (docs/design.md §5).
COPTER_LAG = Lag(dead_time=0.33, tau=0.45, accel=2.5)
GUIDED = 4
BRAKE = 17


def mode_name(custom_mode: int) -> str:
    """ArduCopter's ``custom_mode`` as a name (unknown: ``MODE(n)``)."""
    return COPTER_MODES.get(custom_mode, f"MODE({custom_mode})")


class ArduCopter(Autopilot):
    """ArduPilot's multicopter firmware (measured on ArduCopter 4.6.2).

    It is flown in GUIDED (MAVSDK's offboard), arms only in GUIDED here, stays in GUIDED
    after a take-off, and holds in BRAKE: MAVSDK's hold puts it there (it stops at once and
    holds its position, with no RC needed, unlike LOITER's pilot input), and the GCS
    failsafe's "brake" is the same mode.
    """

    name = "ArduPilot"
    commanded_mode = "GUIDED"
    hold_mode = "BRAKE"
    arm_in_mode = GUIDED
    lag = COPTER_LAG

    def mode_name(self, custom_mode: int) -> str:
        return mode_name(custom_mode)

    def failsafe_params(
        self,
        flight: FlightConfig,
        home_xy: tuple[float, float],
        ground: float,
        controller_system_id: int,
    ) -> list[Param]:
        # ArduCopter has no offboard-loss failsafe: GUID_TIMEOUT only stops the vehicle, which
        # then hovers in GUIDED. So the controller is made the vehicle's GCS: when its
        # heartbeat stops for FS_GCS_TIMEOUT, the vehicle lands (or brakes and hovers).
        hold = flight.on_abort == "hold"
        timeout = float(flight.link_timeout_s)
        return [
            Param("SYSID_MYGCS", controller_system_id, True),
            Param("FS_GCS_ENABLE", _FS_GCS_BRAKE if hold else _FS_GCS_LAND, True),
            Param("FS_GCS_TIMEOUT", max(timeout, GCS_TIMEOUT_MIN_S), False),
            Param("FS_OPTIONS", 0, True, mask=_FS_OPTIONS_CONTINUE_GUIDED),
            Param(
                "GUID_TIMEOUT",
                min(max(timeout, GUIDED_TIMEOUT_MIN_S), GUIDED_TIMEOUT_MAX_S),
                False,
            ),
        ]

    def not_ready(self, view: VehicleView) -> list[str]:
        # A mode commanded before STANDBY is overwritten by INITIAL_MODE. Its pre-arm checks
        # are those of the mode it is in: only in GUIDED (arm_in_mode) does the pre-arm bit
        # mean "can fly GUIDED" (in STABILIZE it needs no GPS).
        return ["standby (booting)"] if view.system_status < MAV_STATE_STANDBY else []

    def retry_refusal(self, reason: str, said: str | None) -> bool:
        return said is not None and any(s in said for s in _SETTLING)


ARDUPILOT = ArduCopter()
