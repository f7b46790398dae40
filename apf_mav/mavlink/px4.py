"""PX4: its mode numbers, and the parameters that keep a vehicle safe without the controller.

``custom_mode = main << 16 | sub << 24`` (docs/design.md §5): OFFBOARD is main 6; AUTO is
main 4 with sub TAKEOFF 2, LOITER (HOLD) 3, MISSION 4, RTL 5, LAND 6.
"""

from __future__ import annotations

import math

from apf_mav.mavlink.autopilot import Autopilot, Lag, Param
from apf_mav.mission import FlightConfig

__all__ = ["NAV_STATE_NAMES", "PX4", "PX4_LAG", "Px4", "mode_name"]

_MAIN = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
    9: "SIMPLE",
    10: "TERMINATION",
}
_AUTO_SUB = {
    1: "READY",
    2: "TAKEOFF",
    3: "HOLD",
    4: "MISSION",
    5: "RTL",
    6: "LAND",
    7: "RTGS",
    8: "FOLLOW_TARGET",
    9: "PRECLAND",
    10: "VTOL_TAKEOFF",
}
_POSCTL_SUB = {1: "ORBIT", 2: "POSCTL_SLOW"}

#: PX4's ``vehicle_status.nav_state`` (ULog) under the names :func:`mode_name` gives.
NAV_STATE_NAMES = {
    0: "MANUAL",
    1: "ALTCTL",
    2: "POSCTL",
    3: "MISSION",
    4: "HOLD",
    5: "RTL",
    6: "POSCTL_SLOW",
    10: "ACRO",
    12: "DESCEND",
    13: "TERMINATION",
    14: "OFFBOARD",
    15: "STABILIZED",
    17: "TAKEOFF",
    18: "LAND",
    19: "FOLLOW_TARGET",
    20: "PRECLAND",
    21: "ORBIT",
    22: "VTOL_TAKEOFF",
}

#: PX4 parameter values: COM_OBL_RC_ACT 4 Land, 5 Hold; GF_ACTION 2 Hold, 5 Land.
_OBL_LAND, _OBL_HOLD = 4, 5
_GF_HOLD, _GF_LAND = 2, 5
#: The autopilot's geofence is the mission's box enlarged by this much (m): the box itself
#: is enforced on every command by the flight, the autopilot's fence only backs it up.
FENCE_MARGIN = 5.0
#: The horizontal velocity response measured on PX4 v1.16 SITL (SIH): ~0.1 s dead time, a
#: first-order lag of 0.6–0.8 s; MPC_ACC_HOR is 3 m/s², 2.5 is counted on (docs/design.md §5).
PX4_LAG = Lag(dead_time=0.1, tau=0.75, accel=2.5)


def mode_name(custom_mode: int) -> str:
    """PX4's ``custom_mode`` as a name (``OFFBOARD``, ``HOLD`` …; unknown: ``PX4(main.sub)``)."""
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    if main == 4:
        return _AUTO_SUB.get(sub, f"AUTO.{sub}")
    if main == 3 and sub in _POSCTL_SUB:
        return _POSCTL_SUB[sub]
    return _MAIN.get(main, f"PX4({main}.{sub})")


#: AUTO.LOITER (HOLD): PX4 arms there; in OFFBOARD, POSCTL or LAND it refuses.
HOLD = (4 << 16) | (3 << 24)


class Px4(Autopilot):
    """PX4 (v1.14 and later; measured on v1.16)."""

    name = "PX4"
    arm_in_mode = HOLD
    commanded_mode = "OFFBOARD"
    hold_mode = "HOLD"
    takeoff_mode = "TAKEOFF"
    takeoff_altitude_param = "MIS_TAKEOFF_ALT"
    lag = PX4_LAG

    def mode_name(self, custom_mode: int) -> str:
        return mode_name(custom_mode)

    def mode_command(self, custom_mode: int) -> tuple[int, int]:
        # PX4's DO_SET_MODE takes the main mode in param2 and the sub mode in param3.
        return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF

    def failsafe_params(
        self,
        flight: FlightConfig,
        home_xy: tuple[float, float],
        ground: float,
        controller_system_id: int,
    ) -> list[Param]:
        # The controller's death stops the setpoints: the offboard-loss failsafe lands or
        # holds the vehicle after COM_OF_LOSS_T. NAV_DLL_ACT (the GCS data-link action) is
        # left alone: with it set, PX4 refuses to arm without a GCS (docs/design.md §5).
        # The autopilot's own fallback never flies anywhere: RTL goes straight through the
        # obstacles (docs/design.md §3), so `return` falls back to landing where it is.
        hold = flight.on_abort == "hold"
        out = [
            Param("COM_OF_LOSS_T", float(flight.link_timeout_s), False),
            Param("COM_OBL_RC_ACT", _OBL_HOLD if hold else _OBL_LAND, True),
        ]
        fence = flight.geofence
        if fence is not None:
            # PX4's fence is a cylinder around home: the smallest one holding the box. Its
            # parameters need no GCS.
            xs, ys = (fence.min[0], fence.max[0]), (fence.min[1], fence.max[1])
            corners = [(x, y) for x in xs for y in ys]
            radius = max(math.dist(home_xy, c) for c in corners)
            out += [
                Param("GF_MAX_HOR_DIST", round(radius + FENCE_MARGIN, 1), False),
                Param("GF_MAX_VER_DIST", round(fence.max[2] - ground + FENCE_MARGIN, 1), False),
                Param("GF_ACTION", _GF_HOLD if hold else _GF_LAND, True),
            ]
        return out

    def takeoff_params(self, altitude: float) -> list[Param]:
        # PX4's navigator climbs to MIS_TAKEOFF_ALT (MAVSDK sends NAV_TAKEOFF without an
        # altitude); it may use a stale value when the parameter changed in the last second,
        # so it is written with the preflight parameters, well before the take-off.
        return [Param("MIS_TAKEOFF_ALT", round(float(altitude), 2), False)]

    def retry_refusal(self, reason: str, said: str | None) -> bool:
        # PX4 answers TEMPORARILY_REJECTED while its checks settle after boot; MAVSDK reports
        # it, like a hard refusal, as "command denied".
        return reason == "command denied"


PX4 = Px4()
