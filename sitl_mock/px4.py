"""PX4's rules: commands, arming, the mode machine and its numbers, failsafes, parameters.

:class:`PX4` implements :class:`sitl_mock.autopilot.Autopilot` for one vehicle. What it
reproduces was measured on PX4 v1.16.0 SITL (SIH) driven by MAVSDK 4 (``docs/px4-vs-mock.md``
lists each rule, how it was seen, and the test that pins it):

- ``custom_mode = main << 16 | sub << 24``; OFFBOARD main 6; AUTO main 4 with sub TAKEOFF 2,
  LOITER 3, MISSION 4, RTL 5, LAND 6; POSCTL 3, ALTCTL 2, MANUAL 1, STABILIZED 7, ACRO 5.
  base_mode 29 in AUTO, 17 in OFFBOARD, 81 / 65 in the pilot's modes, +128 armed.
  system_status 0 until the vehicle can arm (and whenever it cannot, disarmed), 3 ready,
  4 armed, 5 during a failsafe. Integer parameters travel bytewise inside PARAM_VALUE's float;
  a PARAM_SET of the wrong type is ignored, unanswered.
- STATUSTEXT, with PX4's own texts (the trailing tab included), goes only to a link that has
  heard a HEARTBEAT of MAV_TYPE_GCS. Every refusal says why: arming's "Preflight Fail: ..."
  line, then "Arming denied: Resolve system health failures first".
- The boot: HOME at ~2.6 s, arming possible at ~4 s (TEMPORARILY_REJECTED before), the global
  position at ~5 s, SYS_STATUS's PREARM bit at ~8 s. Home starts 0.45 m below the ground and
  moves to the vehicle when it arms.
- Only a HEARTBEAT of MAV_TYPE_GCS is the data link: with NAV_DLL_ACT ≠ 0 and no GCS heard
  (within COM_DL_LOSS_T), arming is refused. COM_ARM_ODID 2 and COM_ARMABLE 0 refuse it too.
- DO_SET_MODE is ACCEPTED (an unknown AUTO sub-mode aside). Disarmed, the mode is taken (and
  arming then refused in OFFBOARD without setpoints, the pilot's modes and LAND; MISSION and
  RTL arm into LOITER; TAKEOFF arms and takes off); armed, a mode that cannot run (OFFBOARD
  without a setpoint stream above 2 Hz, the pilot's modes without an RC, MISSION without a
  mission) is silently not entered. NAV_TAKEOFF, NAV_LAND and hold are ACCEPTED disarmed too.
- Take-off: NAV_TAKEOFF's param7 NaN climbs to MIS_TAKEOFF_ALT (a finite one is an AMSL
  altitude) after a spin-up (COM_SPOOLUP_TIME and the part of the MPC_TKO_RAMP_T ramp below
  hover thrust), at up to MPC_TKO_SPEED, then AUTO.LOITER within NAV_MC_ALT_RAD of the height.
  The navigator's race: a take-off less than a second after a PARAM_SET climbs to the
  MIS_TAKEOFF_ALT of a second earlier.
- Landing: the land detector says landed ~5 s after touchdown, COM_DISARM_LAND later the
  vehicle disarms; after any disarm the mode returns to the one before LAND / RTL / TAKEOFF
  (OFFBOARD after a landing from offboard, LOITER after one from hold).
- Failsafes, each latched until a mode change or the disarm, the most severe one flown:
  offboard loss (the user's mode OFFBOARD and no setpoint for COM_OF_LOSS_T + ~0.1 s:
  COM_OBL_RC_ACT at once), the geofence (GF_MAX_HOR_DIST / GF_MAX_VER_DIST around home:
  GF_ACTION, RTL and LAND after COM_FAIL_ACT_T of hold), the data link (NAV_DLL_ACT, delayed
  likewise), a critical battery (COM_LOW_BAT_ACT), GPS loss in the air (land). A failsafe
  changes the mode, not the user's mode: the offboard-loss one still applies after a geofence
  hold.

Where the mock is simpler than PX4, on purpose:

- No RC, ever: the position / altitude / stabilized fallbacks of COM_OBL_RC_ACT 0-2 descend
  and land in POSCTL / ALTCTL / STABILIZED, as PX4 SITL without an RC was seen to.
- No mission: MISSION never runs. No events protocol, no health report (STATUSTEXT only).
- The take-off's mode change and the offboard switch show at once (PX4: ~0.1-0.9 s later).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import replace
from typing import TYPE_CHECKING, Any, ClassVar

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import (
    CMD_COMPONENT_ARM_DISARM,
    CMD_DO_CHANGE_SPEED,
    CMD_DO_FLIGHTTERMINATION,
    CMD_DO_REPOSITION,
    CMD_DO_SET_MODE,
    CMD_NAV_LAND,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_PREFLIGHT_REBOOT_SHUTDOWN,
    CMD_RUN_PREARM_CHECKS,
    FORCE_MAGIC,
    PARAM_INT32,
    PARAM_REAL32,
    BatteryState,
    Mode,
    Result,
)
from sitl_mock.dynamics import AirframeParams
from sitl_mock.guidance import GuidanceParams

if TYPE_CHECKING:
    from sitl_mock.vehicle import Vehicle

__all__ = [
    "FAST_PARAMS",
    "MODES",
    "PARAM_DEFAULTS",
    "PX4",
    "px4_custom_mode",
]

M = mavlink
#: MAV_STATE values of HEARTBEAT.system_status.
STATE_UNINIT: int = M.MAV_STATE_UNINIT
STATE_BOOT: int = M.MAV_STATE_BOOT
STATE_STANDBY: int = M.MAV_STATE_STANDBY
STATE_ACTIVE: int = M.MAV_STATE_ACTIVE
STATE_CRITICAL: int = M.MAV_STATE_CRITICAL
#: base_mode's armed flag.
ARMED_FLAG: int = M.MAV_MODE_FLAG_SAFETY_ARMED

PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7
PX4_SUB_TAKEOFF = 2
PX4_SUB_LOITER = 3
PX4_SUB_MISSION = 4
PX4_SUB_RTL = 5
PX4_SUB_LAND = 6
#: AUTO sub-modes PX4 knows but the mock never runs (follow target, precision land, VTOL
#: take-off, external modes 1-8).
PX4_SUBS_NOT_RUN = frozenset({8, 9, 10, *range(11, 19)})

#: A PX4 mode: (main, sub).
Px4Mode = tuple[int, int]
LOITER: Px4Mode = (PX4_MAIN_AUTO, PX4_SUB_LOITER)
TAKEOFF: Px4Mode = (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF)
LAND: Px4Mode = (PX4_MAIN_AUTO, PX4_SUB_LAND)
RTL: Px4Mode = (PX4_MAIN_AUTO, PX4_SUB_RTL)
MISSION: Px4Mode = (PX4_MAIN_AUTO, PX4_SUB_MISSION)
OFFBOARD: Px4Mode = (PX4_MAIN_OFFBOARD, 0)
POSCTL: Px4Mode = (PX4_MAIN_POSCTL, 0)
ALTCTL: Px4Mode = (PX4_MAIN_ALTCTL, 0)
MANUAL: Px4Mode = (PX4_MAIN_MANUAL, 0)
STABILIZED: Px4Mode = (PX4_MAIN_STABILIZED, 0)
ACRO: Px4Mode = (PX4_MAIN_ACRO, 0)
#: The pilot's modes: they need an RC, which the mock has not.
PILOT_MODES = frozenset({POSCTL, ALTCTL, MANUAL, STABILIZED, ACRO})
#: Modes after which a disarm does not return (PX4 returns to the mode before them).
LANDING_MODES = frozenset({LAND, RTL, TAKEOFF})

MODE_NAMES: Mapping[Px4Mode, str] = {
    LOITER: "AUTO.LOITER",
    TAKEOFF: "AUTO.TAKEOFF",
    LAND: "AUTO.LAND",
    RTL: "AUTO.RTL",
    MISSION: "AUTO.MISSION",
    OFFBOARD: "OFFBOARD",
    POSCTL: "POSCTL",
    ALTCTL: "ALTCTL",
    MANUAL: "MANUAL",
    STABILIZED: "STABILIZED",
    ACRO: "ACRO",
}
#: What each PX4 mode flies (a failsafe's fallback to a pilot's mode flies LAND instead).
BEHAVIOURS: Mapping[Px4Mode, Mode] = {
    LOITER: Mode.HOLD,
    TAKEOFF: Mode.TAKEOFF,
    LAND: Mode.LAND,
    RTL: Mode.RTL,
    MISSION: Mode.HOLD,
    OFFBOARD: Mode.OFFBOARD,
    **dict.fromkeys(PILOT_MODES, Mode.MANUAL),
}
#: The mock's modes as PX4's (main, sub), for readers of the numbers.
MODES: Mapping[Mode, tuple[int, int]] = {
    Mode.HOLD: LOITER,
    Mode.TAKEOFF: TAKEOFF,
    Mode.LAND: LAND,
    Mode.RTL: RTL,
    Mode.OFFBOARD: OFFBOARD,
    Mode.MANUAL: POSCTL,
}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's HEARTBEAT.custom_mode for a main and sub mode."""
    return (main << 16) | (sub << 24)


#: Setpoints must arrive at intervals below this (s), i.e. above 2 Hz, for OFFBOARD.
OFFBOARD_STREAM_MAX_GAP = 0.5
#: The offboard-loss failsafe fires this long (s) after COM_OF_LOSS_T: measured +0.08 s.
OFFBOARD_LOSS_LATENCY = 0.08
#: TAKEOFF never climbs to less than this height (m), whatever altitude it is given.
MIN_TAKEOFF_ALT = 0.5
#: A take-off less than this long (s) after a PARAM_SET uses the MIS_TAKEOFF_ALT of this long
#: before it (the navigator's stale copy; measured: 4 of 6 take-offs 0.4-0.7 s after the
#: preflight parameters, none 2 s after).
PARAM_RACE_WINDOW = 1.0
#: Before its first arming, home sits this far (m) below the ground (measured 0.37-0.52).
BOOT_HOME_BELOW = 0.45
#: The land detector says landed this long (s) after touchdown (measured 4.7-6).
LAND_DETECT_S = 5.0
#: Take-off: the navigator's latency (s) before the spin-up, the share of MPC_TKO_RAMP_T
#: spent below hover thrust (no climb), and the approach to the height (m/s², 1/s): fitted to
#: the measured climbs (10 / 50 / 90 / 95 % of 8 m at 4.5 / 7.2 / 9.7 / 10.4 s, AUTO.LOITER at
#: 9.9 s).
TAKEOFF_LATENCY = 0.6
TAKEOFF_RAMP_BELOW_HOVER = 2.0 / 3.0
TAKEOFF_DECEL = 0.3
TAKEOFF_GAIN = 1.0
#: The config's delay scale is a time scale for the take-off's approach: its gain (1/s) is
#: divided by it, its deceleration (m/s²) by its square; never by less than this.
MIN_DELAY_SCALE = 1e-3

#: The boot, in seconds since the PX4 process started (measured with 3 instances).
BOOT_TIMES: Mapping[str, float] = {
    "home": 2.6,
    "ready": 4.0,
    "global_position": 5.0,
    "prearm": 8.0,
}

#: name -> (default, MAV_PARAM_TYPE). PX4 v1.16 defaults unless noted.
PARAM_DEFAULTS: dict[str, tuple[float, int]] = {
    "MIS_TAKEOFF_ALT": (2.5, PARAM_REAL32),
    "NAV_MC_ALT_RAD": (0.8, PARAM_REAL32),
    "COM_OF_LOSS_T": (1.0, PARAM_REAL32),
    "COM_OBL_RC_ACT": (0, PARAM_INT32),
    "NAV_DLL_ACT": (0, PARAM_INT32),
    "COM_DL_LOSS_T": (10, PARAM_INT32),
    "COM_FAIL_ACT_T": (5.0, PARAM_REAL32),
    "COM_DISARM_LAND": (2.0, PARAM_REAL32),
    "COM_DISARM_PRFLT": (10.0, PARAM_REAL32),
    "COM_SPOOLUP_TIME": (1.0, PARAM_REAL32),
    "COM_LOW_BAT_ACT": (3, PARAM_INT32),
    "COM_ARM_ODID": (0, PARAM_INT32),
    "COM_ARMABLE": (1, PARAM_INT32),
    "BAT_LOW_THR": (0.15, PARAM_REAL32),
    "BAT_CRIT_THR": (0.07, PARAM_REAL32),
    "BAT_EMERGEN_THR": (0.05, PARAM_REAL32),
    "GF_ACTION": (2, PARAM_INT32),
    "GF_MAX_HOR_DIST": (0.0, PARAM_REAL32),
    "GF_MAX_VER_DIST": (0.0, PARAM_REAL32),
    "RTL_RETURN_ALT": (60.0, PARAM_REAL32),
    "MPC_XY_CRUISE": (5.0, PARAM_REAL32),
    "MPC_TKO_SPEED": (1.5, PARAM_REAL32),
    "MPC_TKO_RAMP_T": (3.0, PARAM_REAL32),
    "MPC_LAND_SPEED": (0.7, PARAM_REAL32),
    "MPC_Z_V_AUTO_DN": (1.5, PARAM_REAL32),
    "MPC_LAND_ALT1": (10.0, PARAM_REAL32),
    "MPC_LAND_ALT2": (5.0, PARAM_REAL32),
    "MAV_SYS_ID": (1, PARAM_INT32),
    # the airframe's limits (defaults replaced by the configured airframe's own)
    "MPC_XY_VEL_MAX": (12.0, PARAM_REAL32),
    "MPC_Z_VEL_MAX_UP": (3.0, PARAM_REAL32),
    "MPC_Z_VEL_MAX_DN": (1.5, PARAM_REAL32),
    "MPC_ACC_HOR_MAX": (5.0, PARAM_REAL32),
    # accepted and reported, no effect on the mock (no RC, no mission, no terrain)
    "RTL_DESCEND_ALT": (30.0, PARAM_REAL32),
    "RTL_LAND_DELAY": (0.0, PARAM_REAL32),
    "COM_RC_IN_MODE": (1, PARAM_INT32),
    "NAV_RCL_ACT": (2, PARAM_INT32),
    "COM_RCL_EXCEPT": (0, PARAM_INT32),
    "COM_ARM_WO_GPS": (1, PARAM_INT32),
    "COM_POSCTL_NAVL": (0, PARAM_INT32),
    "SYS_AUTOSTART": (4001, PARAM_INT32),
}

#: Parameters that set the airframe's limits -> the AirframeParams field.
AIRFRAME_PARAMS = {
    "MPC_XY_VEL_MAX": "max_speed_xy",
    "MPC_Z_VEL_MAX_UP": "max_climb",
    "MPC_Z_VEL_MAX_DN": "max_descent",
    "MPC_ACC_HOR_MAX": "max_accel",
}

#: Quick climbs, descents and auto-disarm, for tests.
FAST_PARAMS: dict[str, float] = {
    "MPC_TKO_SPEED": 5.0,
    "MPC_TKO_RAMP_T": 0.0,
    "COM_SPOOLUP_TIME": 0.0,
    "MPC_LAND_SPEED": 5.0,
    "MPC_Z_V_AUTO_DN": 5.0,
    "COM_DISARM_LAND": 0.5,
    "MIS_TAKEOFF_ALT": 5.0,
}

#: PX4's default airframe, as measured on SIH: horizontal velocity a first-order lag of
#: 0.61-0.82 s after 0.06-0.12 s of dead time, vertical 0.11-0.24 s; MPC_* limits.
DEFAULT_AIRFRAME = AirframeParams(tau=0.65, tau_z=0.2, dead_time=0.1)

#: Stream rates (Hz) of PX4's onboard link, as measured, where the mock can afford them: the
#: positions and attitude stay at 10 Hz (PX4: 50 / 30 / 100 Hz), which costs the mock too
#: much CPU at 100 vehicles (docs/px4-vs-mock.md). SET_MESSAGE_INTERVAL changes any of them.
DEFAULT_RATES_HZ: Mapping[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_ALTITUDE: 10.0,
}

#: PX4's texts, as its STATUSTEXT carries them (PX4 ends those it also sends as events with a
#: tab; its "Preflight Fail" lines have none).
ARM_DENIED = "Arming denied: Resolve system health failures first\t"
DISARM_DENIED = "Disarming denied: not landed\t"
PREFLIGHT_GCS = "Preflight Fail: No connection to the ground control station"
PREFLIGHT_ODID = "Preflight Fail: Open Drone ID system missing"
PREFLIGHT_SAFETY = "Preflight Fail: Vehicle is in safety configuration"
PREFLIGHT_OFFBOARD = "Preflight Fail: No offboard signal"
PREFLIGHT_RC = "Preflight Fail: No manual control input"
PREFLIGHT_POSITION = "Preflight Fail: No valid global position estimate"
PREFLIGHT_BATTERY = "Preflight Fail: Low battery"
ARMED_BY = "Armed by {}\t"
DISARMED_BY = "Disarmed by {}\t"
TAKEOFF_DETECTED = "Takeoff detected\t"
LANDING_DETECTED = "Landing detected\t"
FAILSAFE = "Failsafe activated\t"
FAILSAFE_HOLD = "Failsafe activated: entering Hold for {} seconds\t"
DEFAULT_TAKEOFF_ALT = "Using default takeoff altitude: {:.1f} m\t"
UNSUPPORTED_AUTO = "Unsupported auto mode\t"
MODE_NOT_POSSIBLE = "Switching to {} is currently not possible\t"
LOW_BATTERY = "Low battery level\t"
GEOFENCE_DISTANCE = "Geofence: exceeding maximum distance to Home"
GEOFENCE_ALTITUDE = "Geofence: exceeding maximum altitude above Home"
#: Arm/disarm reasons (PX4's arm_disarm_reason_str).
BY_COMMAND = "external command"
BY_LANDING = "landing"
BY_PREFLIGHT = "auto preflight disarming"
BY_FAILSAFE = "failsafe"

#: MAV_SEVERITY of the texts.
EMERGENCY, CRITICAL, WARNING, INFO = 0, 2, 4, 6

#: Failsafe actions, mildest first (PX4's failsafe::Action order).
ACTIONS = ("warn", "posctl", "altctl", "stab", "hold", "rtl", "land", "disarm", "terminate")
SEVERITY = {a: i for i, a in enumerate(ACTIONS)}
#: COM_OBL_RC_ACT -> action.
OFFBOARD_LOSS_ACTIONS = {
    0: "posctl",
    1: "altctl",
    2: "stab",
    3: "rtl",
    4: "land",
    5: "hold",
    6: "terminate",
    7: "disarm",
}
#: NAV_DLL_ACT -> action.
DATA_LINK_LOSS_ACTIONS = {1: "hold", 2: "rtl", 3: "land", 5: "terminate", 6: "disarm"}
#: COM_LOW_BAT_ACT -> action on a critical battery (3: return at critical, land at emergency).
LOW_BATTERY_ACTIONS = {0: "warn", 2: "land", 3: "rtl"}
#: GF_ACTION -> action on a geofence breach.
GEOFENCE_ACTIONS = {1: "warn", 2: "hold", 3: "rtl", 4: "terminate", 5: "land"}
#: Actions a COM_FAIL_ACT_T hold may precede.
DELAYABLE = frozenset({"posctl", "altctl", "stab", "rtl", "land"})
#: Action -> the mode it flies, and what that mode flies.
ACTION_MODES: Mapping[str, tuple[Px4Mode, Mode]] = {
    "hold": (LOITER, Mode.HOLD),
    "rtl": (RTL, Mode.RTL),
    "land": (LAND, Mode.LAND),
    "posctl": (POSCTL, Mode.LAND),
    "altctl": (ALTCTL, Mode.LAND),
    "stab": (STABILIZED, Mode.LAND),
}

#: PX4 v1.16.0, FIRMWARE_VERSION_TYPE_OFFICIAL.
FLIGHT_SW_VERSION = (1 << 24) | (16 << 16) | (0 << 8) | 255
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
_SENSORS: int = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_AHRS
)
_GPS: int = M.MAV_SYS_STATUS_SENSOR_GPS
_BATTERY: int = M.MAV_SYS_STATUS_SENSOR_BATTERY
_PREARM: int = M.MAV_SYS_STATUS_PREARM_CHECK
_PRESENT: int = _SENSORS | _GPS | _BATTERY | _PREARM
_BASE_AUTO: int = (
    M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    | M.MAV_MODE_FLAG_GUIDED_ENABLED
    | M.MAV_MODE_FLAG_AUTO_ENABLED
)
_BASE_OFFBOARD: int = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
_BASE_PILOT: int = _BASE_OFFBOARD | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
_BASE_MANUAL: int = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED


def _int_param(x: float) -> int | None:
    """A command parameter that carries an integer; None where it cannot."""
    return int(x) if math.isfinite(x) else None


class PX4:
    """PX4's rules for one vehicle (see the module docstring)."""

    name: ClassVar[str] = "px4"
    mav_autopilot: ClassVar[int] = M.MAV_AUTOPILOT_PX4
    mav_type: ClassVar[int] = M.MAV_TYPE_QUADROTOR
    capabilities: ClassVar[int] = CAPABILITIES
    flight_sw_version: ClassVar[int] = FLIGHT_SW_VERSION
    param_defaults: ClassVar[Mapping[str, tuple[float, int]]] = PARAM_DEFAULTS
    fast_params: ClassVar[Mapping[str, float]] = FAST_PARAMS
    default_airframe: ClassVar[AirframeParams] = DEFAULT_AIRFRAME
    boot_times: ClassVar[Mapping[str, float]] = BOOT_TIMES
    ready_milestone: ClassVar[str] = "ready"
    default_rates: ClassVar[Mapping[int, float]] = DEFAULT_RATES_HZ
    streams: ClassVar[frozenset[int]] = frozenset(DEFAULT_RATES_HZ)
    statustext_needs_gcs: ClassVar[bool] = True
    heartbeat_on_arming: ClassVar[bool] = True
    request_unavailable: ClassVar[Result] = Result.UNSUPPORTED

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        vehicle.home_offset_down = BOOT_HOME_BELOW
        self.fw: Px4Mode = LOITER
        """The mode PX4 is in (HEARTBEAT.custom_mode)."""
        self.intention: Px4Mode = LOITER
        """The user's mode: the last one commanded (a failsafe changes :attr:`fw` only)."""
        self.after_disarm: Px4Mode = LOITER
        """Where a disarm returns: the user's last mode before LAND / RTL / TAKEOFF."""
        self.gcs_heard_t: float | None = None
        """When a HEARTBEAT of MAV_TYPE_GCS last came (the data link)."""
        self.failsafes: dict[str, str] = {}
        """Active failsafes: cause -> action (latched until a mode change or the disarm)."""
        self.delay_until = -math.inf
        """A delayed failsafe action holds until then."""
        self._dl_lost_for: float | None = None
        """The GCS heartbeat time the data-link failsafe has fired for."""
        self._battery_seen = BatteryState.OK
        self._takeoff_alts: list[tuple[float, float]] = []
        """(when written by PARAM_SET, value) of MIS_TAKEOFF_ALT, oldest first."""
        self._last_remote_write = -math.inf

    # ---------------------------------------------------------------- parameters
    def initial_params(self) -> dict[str, float]:
        v = self.v
        out = {k: float(d) for k, (d, _) in PARAM_DEFAULTS.items()}
        out["MAV_SYS_ID"] = float(v.system_id)
        for name, field_name in AIRFRAME_PARAMS.items():
            out[name] = float(getattr(v.airframe, field_name))
        self._takeoff_alts = [(-math.inf, out["MIS_TAKEOFF_ALT"])]
        return out

    def param_changed(self, name: str, value: float, *, remote: bool) -> None:
        v = self.v
        if remote:
            self._last_remote_write = v.t
        if name == "MIS_TAKEOFF_ALT":
            if remote:
                self._takeoff_alts.append((v.t, value))
            else:  # as if from the airframe file: the navigator has always known it
                self._takeoff_alts = [(-math.inf, value)]
        if name == "MPC_XY_CRUISE":
            v.guidance.cruise = value
        field_name = AIRFRAME_PARAMS.get(name)
        if field_name is not None and value > 0:
            limits: dict[str, Any] = {field_name: value}
            v.airframe = replace(v.airframe, **limits)

    def param_set_accepted(self, name: str, ptype: int) -> bool:
        """Only a PARAM_SET of the parameter's own type (PX4 logs "param types mismatch" and
        stays silent otherwise)."""
        return self.v.param_types.get(name) == ptype

    def guidance_params(self) -> GuidanceParams:
        p = self.v.params
        scale = max(self.v.config.delay_scale, MIN_DELAY_SCALE)
        ramp = p["MPC_TKO_RAMP_T"]
        return GuidanceParams(
            cruise_speed=p["MPC_XY_CRUISE"],
            takeoff_speed=p["MPC_TKO_SPEED"],
            land_speed=p["MPC_LAND_SPEED"],
            return_alt=p["RTL_RETURN_ALT"],
            takeoff_delay=TAKEOFF_LATENCY * scale
            + p["COM_SPOOLUP_TIME"]
            + TAKEOFF_RAMP_BELOW_HOVER * ramp,
            takeoff_ramp=(1.0 - TAKEOFF_RAMP_BELOW_HOVER) * ramp,
            takeoff_decel=TAKEOFF_DECEL / scale**2,
            takeoff_gain=TAKEOFF_GAIN / scale,
            takeoff_done=p["NAV_MC_ALT_RAD"],
            takeoff_detect=p["COM_SPOOLUP_TIME"],
            land_speed_high=max(p["MPC_Z_V_AUTO_DN"], p["MPC_LAND_SPEED"]),
            land_alt_low=p["MPC_LAND_ALT2"],
            land_alt_high=max(p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"]),
        )

    def encode_param(self, value: float, ptype: int) -> float:
        """Integers bytewise inside the float field (PARAM_ENCODE_BYTEWISE)."""
        if ptype == PARAM_INT32:
            return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
        return float(value)

    def decode_param(self, value: float, ptype: int) -> float:
        if ptype == PARAM_INT32:
            try:
                return float(struct.unpack("<i", struct.pack("<f", value))[0])
            except (OverflowError, struct.error):
                return math.nan
        return float(value)

    # ---------------------------------------------------------------- identity
    def custom_mode(self) -> int:
        return px4_custom_mode(*self.fw)

    def mode_name(self) -> str:
        return MODE_NAMES.get(self.fw, f"PX4({self.fw[0]},{self.fw[1]})")

    def base_mode(self) -> int:
        main = self.fw[0]
        if main == PX4_MAIN_AUTO:
            base = _BASE_AUTO
        elif main == PX4_MAIN_OFFBOARD:
            base = _BASE_OFFBOARD
        elif main in (PX4_MAIN_MANUAL, PX4_MAIN_ACRO):
            base = _BASE_MANUAL
        else:
            base = _BASE_PILOT
        return base | (ARMED_FLAG if self.v.armed else 0)

    def system_status(self) -> int:
        v = self.v
        if not v.healthy:
            return STATE_UNINIT
        critical = self.failsafe_active() or v.battery_critical()
        if v.armed:
            return STATE_CRITICAL if critical else STATE_ACTIVE
        if v.battery_critical():
            return STATE_CRITICAL
        return STATE_STANDBY if self.armable() else STATE_UNINIT

    def sensor_bits(self) -> tuple[int, int, int]:
        v = self.v
        health = 0
        if v.healthy:
            health |= _SENSORS | _BATTERY
            if v.gps_ok and v.booted("global_position"):
                health |= _GPS
        if self.armable() and v.booted("prearm"):  # deny_arming refuses the command only
            health |= _PREARM
        if v.battery_critical():
            health &= ~_BATTERY
        return _PRESENT, _PRESENT, health

    def global_position_known(self) -> bool:
        return self.v.gps_ok

    def local_position_known(self) -> bool:
        return self.v.gps_ok

    def home_known(self) -> bool:
        return self.v.booted("home")

    def ekf_flags(self) -> int | None:
        return None

    # ---------------------------------------------------------------- inputs
    def heartbeat_from(self, system_id: int, mav_type: int) -> None:
        """Only a ground station is the data link (a companion computer, or MAVSDK's default
        identity, is not). A ground station that connects (or comes back) hears the checks
        failing now, once: PX4 v1.16 SITL said "Preflight Fail: Vehicle is in safety
        configuration" when the controller connected, and not again while it waited."""
        if mav_type == M.MAV_TYPE_GCS:
            connecting = not self.gcs_connected()
            self.gcs_heard_t = self.v.t
            if connecting and not self.v.armed:
                for line in self._arm_failures()[1]:
                    self.v.say(CRITICAL, line)

    def gcs_connected(self) -> bool:
        heard = self.gcs_heard_t
        return heard is not None and self.v.t - heard <= self.v.params["COM_DL_LOSS_T"]

    def take_setpoint(self) -> bool:
        return True

    def set_mode(self, base_mode: int, custom_mode: int) -> Result:
        """SET_MODE: the same as DO_SET_MODE with the main and sub mode unpacked."""
        return self._cmd_set_mode(base_mode, (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    def command(self, cmd: int, p: tuple[float, ...], *, is_int: bool) -> Result:
        v = self.v
        if cmd == CMD_COMPONENT_ARM_DISARM:
            return self._cmd_arm(p[0] > 0.5, p[1] == FORCE_MAGIC)
        if cmd == CMD_NAV_TAKEOFF:
            return self._cmd_takeoff(p[6])
        if cmd == CMD_NAV_LAND:
            return self._user_mode(LAND)
        if cmd == CMD_NAV_RETURN_TO_LAUNCH:
            return self._user_mode(RTL)
        if cmd == CMD_DO_SET_MODE:
            base, main, sub = (_int_param(x) for x in p[:3])
            if base is None or main is None or sub is None:
                return Result.DENIED
            return self._cmd_set_mode(base, main, sub)
        if cmd == CMD_DO_CHANGE_SPEED:
            if math.isfinite(p[1]) and p[1] > 0:
                v.guidance.cruise = float(p[1])
            return Result.ACCEPTED
        if cmd == CMD_DO_REPOSITION:
            return self._cmd_reposition(p, is_int)
        if cmd == CMD_DO_FLIGHTTERMINATION:
            if p[0] > 0.5 and v.armed:
                self._disarm(BY_FAILSAFE)
                return Result.ACCEPTED
            return Result.DENIED
        if cmd == CMD_RUN_PREARM_CHECKS:
            for line in self._arm_failures()[1]:
                v.say(CRITICAL, line)
            return Result.ACCEPTED
        if cmd == CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            return Result.DENIED if v.armed else Result.UNSUPPORTED
        return Result.UNSUPPORTED

    # ---------------------------------------------------------------- arming
    def _arm_failures(self, fw: Px4Mode | None = None) -> tuple[bool, list[str]]:
        """(whether arming is blocked, the Preflight Fail lines saying why) in mode ``fw``
        (the current one by default). Blocked without a line: still booting, or in LAND,
        MISSION or RTL (arming there goes to AUTO.LOITER first: :meth:`_cmd_arm`)."""
        v, p = self.v, self.v.params
        fw = self.fw if fw is None else fw
        lines: list[str] = []
        if int(p["NAV_DLL_ACT"]) != 0 and not self.gcs_connected():
            lines.append(PREFLIGHT_GCS)
        if int(p["COM_ARM_ODID"]) == 2:
            lines.append(PREFLIGHT_ODID)
        if int(p["COM_ARMABLE"]) == 0:
            lines.append(PREFLIGHT_SAFETY)
        if self.battery_state() is BatteryState.CRITICAL:
            lines.append(PREFLIGHT_BATTERY)
        if not v.gps_ok and fw not in PILOT_MODES and fw != LAND:
            lines.append(PREFLIGHT_POSITION)
        if fw == OFFBOARD and not self.offboard_stream_ok():
            lines.append(PREFLIGHT_OFFBOARD)
        if fw in PILOT_MODES:
            lines.append(PREFLIGHT_RC)
        blocked = bool(lines) or not v.healthy or v.in_air or fw in (LAND, MISSION, RTL)
        return blocked, lines

    def armable(self) -> bool:
        """PX4's prearm checks of the current mode, as the mock models them."""
        return not self._arm_failures()[0]

    def _cmd_arm(self, arm: bool, force: bool) -> Result:
        v = self.v
        if arm:
            if v.armed:
                return Result.ACCEPTED
            into_loiter = self.fw in (MISSION, RTL)  # nothing to fly there on the ground
            if not force:
                blocked, lines = self._arm_failures(LOITER if into_loiter else None)
                if blocked or v.deny_arming:
                    for line in lines:
                        v.say(CRITICAL, line)
                    v.say(CRITICAL, ARM_DENIED)
                    return Result.TEMPORARILY_REJECTED
            if into_loiter:
                self._enter(LOITER, user=True)
            v.arm()
            v.say(INFO, ARMED_BY.format(BY_COMMAND))
            return Result.ACCEPTED
        if not v.armed:
            return Result.ACCEPTED
        if v.in_air and not force:
            v.say(CRITICAL, DISARM_DENIED)
            return Result.TEMPORARILY_REJECTED
        self._disarm(BY_COMMAND)
        return Result.ACCEPTED

    def _disarm(self, reason: str) -> None:
        """Disarm; the mode returns to the user's mode from before the landing."""
        v = self.v
        v.disarm()
        v.say(INFO, DISARMED_BY.format(reason))
        self.failsafes.clear()
        self.delay_until = -math.inf
        self._enter(self.after_disarm, user=True)

    # ---------------------------------------------------------------- modes
    def offboard_stream_ok(self) -> bool:
        """True while setpoints arrive above 2 Hz."""
        v = self.v
        return (
            v.t - v.setpoint_last_t < OFFBOARD_STREAM_MAX_GAP
            and v.setpoint_last_t - v.setpoint_prev_t < OFFBOARD_STREAM_MAX_GAP
        )

    def can_run(self, fw: Px4Mode) -> bool:
        """Whether mode ``fw`` can run now (what an armed vehicle needs to enter it)."""
        v = self.v
        if fw == LAND:
            return True
        if fw == OFFBOARD:
            return v.gps_ok and self.offboard_stream_ok()
        if fw in (LOITER, RTL, TAKEOFF):
            return v.gps_ok
        return False  # the pilot's modes (no RC), MISSION (no mission), the others

    def _enter(self, fw: Px4Mode, *, user: bool, behaviour: Mode | None = None) -> None:
        """Switch to PX4 mode ``fw``, flying ``behaviour`` (by default the mode's own);
        ``user``: the user's choice (a failsafe's is not)."""
        self.fw = fw
        if user:
            self.intention = fw
            if fw not in LANDING_MODES:
                self.after_disarm = fw
        self.v.set_mode(behaviour or BEHAVIOURS[fw])

    def _user_mode(self, fw: Px4Mode) -> Result:
        """A mode the user asked for: ACCEPTED; taken disarmed, or armed if it can run (the
        user then takes over from any failsafe)."""
        v = self.v
        if fw == OFFBOARD and v.reject_offboard:
            v.say(CRITICAL, MODE_NOT_POSSIBLE.format("Offboard"))
            return Result.TEMPORARILY_REJECTED
        if v.armed and not self.can_run(fw):
            return Result.ACCEPTED  # PX4 acknowledges, and stays where it is
        if fw == TAKEOFF and self.fw != TAKEOFF:
            v.guidance.takeoff_alt = self._takeoff_height(math.nan)
        if v.armed:
            self.failsafes.clear()
            self.delay_until = -math.inf
        if fw != self.fw or fw != self.intention:
            self._enter(fw, user=True)
        return Result.ACCEPTED

    def _cmd_set_mode(self, base: int, main: int, sub: int) -> Result:
        if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if base & M.MAV_MODE_FLAG_AUTO_ENABLED:
                return self._user_mode(MISSION)
            if base & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
                if base & M.MAV_MODE_FLAG_GUIDED_ENABLED:
                    return self._user_mode(POSCTL)
                if base & M.MAV_MODE_FLAG_STABILIZE_ENABLED:
                    return self._user_mode(STABILIZED)
                return self._user_mode(MANUAL)
            return Result.ACCEPTED  # no mode asked for
        if main == PX4_MAIN_AUTO:
            if sub == 0:
                return self._user_mode(MISSION)
            if (main, sub) in BEHAVIOURS:
                return self._user_mode((main, sub))
            if sub in PX4_SUBS_NOT_RUN:
                return Result.ACCEPTED  # a mode the mock never runs: not entered
            self.v.say(CRITICAL, UNSUPPORTED_AUTO)
            return Result.TEMPORARILY_REJECTED
        if main == PX4_MAIN_POSCTL:
            return self._user_mode(POSCTL)  # its sub-modes fly the same without an RC
        if (main, 0) in BEHAVIOURS:
            return self._user_mode((main, 0))
        return Result.ACCEPTED  # no such main mode: nothing changes

    def navigator_takeoff_alt(self) -> float:
        """MIS_TAKEOFF_ALT as the navigator sees it now: a PARAM_SET in the last
        :data:`PARAM_RACE_WINDOW` s leaves it the value from before that window."""
        v = self.v
        if not v.config.param_race or v.t - self._last_remote_write >= PARAM_RACE_WINDOW:
            return v.params["MIS_TAKEOFF_ALT"]
        seen = self._takeoff_alts[0][1]
        for when, value in self._takeoff_alts:
            if when <= v.t - PARAM_RACE_WINDOW:
                seen = value
        return seen

    def _takeoff_height(self, alt_amsl: float) -> float:
        """The height (m above the ground) a take-off to ``alt_amsl`` climbs to; NaN: the
        navigator's MIS_TAKEOFF_ALT (and PX4 says which)."""
        v = self.v
        if math.isfinite(alt_amsl):
            height = alt_amsl - v.origin[2]
        else:
            height = self.navigator_takeoff_alt()
            v.say(INFO, DEFAULT_TAKEOFF_ALT.format(height))
        return max(height, MIN_TAKEOFF_ALT)

    def _cmd_takeoff(self, alt_amsl: float) -> Result:
        v = self.v
        if v.armed and not self.can_run(TAKEOFF):
            v.say(CRITICAL, MODE_NOT_POSSIBLE.format("Takeoff"))
            return Result.TEMPORARILY_REJECTED
        if self.fw == TAKEOFF:
            return Result.ACCEPTED
        v.guidance.takeoff_alt = self._takeoff_height(alt_amsl)
        if v.armed:
            self.failsafes.clear()
            self.delay_until = -math.inf
        self._enter(TAKEOFF, user=True)
        return Result.ACCEPTED

    def _cmd_reposition(self, p: tuple[float, ...], is_int: bool) -> Result:
        v = self.v
        if not (v.armed and v.in_air and v.gps_ok):
            return Result.TEMPORARILY_REJECTED
        lat, lon, alt = p[4], p[5], p[6]
        if is_int:
            lat, lon = lat * 1e-7, lon * 1e-7
        if not (math.isfinite(lat) and math.isfinite(lon)):
            return Result.DENIED
        cur = v.state.pos
        has_alt = math.isfinite(alt)
        e, n, u = v.home_frame.from_geodetic(lat, lon, alt if has_alt else v.origin[2])
        self.failsafes.clear()
        self._enter(LOITER, user=True)
        v.set_mode(Mode.HOLD, target=[n, e, -u if has_alt else cur[2]])
        if math.isfinite(p[0]) and p[0] > 0:
            v.guidance.cruise = float(p[0])
        return Result.ACCEPTED

    # ---------------------------------------------------------------- checks
    def battery_state(self) -> BatteryState:
        level, p = self.v.battery, self.v.params
        if level <= p["BAT_CRIT_THR"]:
            return BatteryState.CRITICAL
        if level <= p["BAT_LOW_THR"]:
            return BatteryState.LOW
        return BatteryState.OK

    def land_detect_delay(self) -> float:
        return LAND_DETECT_S * self.v.config.delay_scale

    def takeoff_detected(self) -> None:
        self.v.say(INFO, TAKEOFF_DETECTED)

    def landing_detected(self) -> None:
        self.v.say(INFO, LANDING_DETECTED)

    def failsafe_active(self) -> bool:
        return any(a != "warn" for a in self.failsafes.values())

    def _raise(self, cause: str, action: str, *, delayed: bool = False) -> None:
        """Latch failsafe ``cause`` with ``action`` (once until it is cleared)."""
        if cause in self.failsafes:
            return
        v, p = self.v, self.v.params
        self.failsafes[cause] = action
        if action == "warn":
            return
        hold_s = p["COM_FAIL_ACT_T"]
        if delayed and action in DELAYABLE and hold_s > 0:
            self.delay_until = v.t + hold_s
            v.say(CRITICAL, FAILSAFE_HOLD.format(round(hold_s)))
        else:
            v.say(CRITICAL, FAILSAFE)

    def check_failsafes(self) -> None:
        v = self.v
        p = v.params
        if not v.armed:
            self._battery_seen = self.battery_state()
            return
        if self.intention == OFFBOARD and v.t - v.setpoint_last_t > (
            p["COM_OF_LOSS_T"] + OFFBOARD_LOSS_LATENCY
        ):
            self._raise("offboard", OFFBOARD_LOSS_ACTIONS.get(int(p["COM_OBL_RC_ACT"]), "hold"))
        gf = int(p["GF_ACTION"])
        if v.in_air and gf != 0 and "geofence" not in self.failsafes:
            n, e, _ = v.state.pos
            hmax, vmax = p["GF_MAX_HOR_DIST"], p["GF_MAX_VER_DIST"]
            far = hmax > 0 and math.hypot(n - v.home_ned[0], e - v.home_ned[1]) > hmax
            high = vmax > 0 and v.home_ned[2] - v.state.pos[2] > vmax
            if far or high:
                v.say(CRITICAL, GEOFENCE_DISTANCE if far else GEOFENCE_ALTITUDE)
                self._raise("geofence", GEOFENCE_ACTIONS.get(gf, "warn"), delayed=True)
        heard = self.gcs_heard_t
        dll = int(p["NAV_DLL_ACT"])
        lost = heard is not None and heard != self._dl_lost_for and not self.gcs_connected()
        if dll != 0 and lost:
            self._dl_lost_for = heard
            self._raise("datalink", DATA_LINK_LOSS_ACTIONS.get(dll, "hold"), delayed=True)
        battery = self.battery_state()
        if battery is not self._battery_seen:
            if battery is BatteryState.LOW:
                v.say(EMERGENCY, LOW_BATTERY)
            elif battery is BatteryState.CRITICAL:
                self._raise("battery", LOW_BATTERY_ACTIONS.get(int(p["COM_LOW_BAT_ACT"]), "warn"))
            self._battery_seen = battery
        if v.in_air and not v.gps_ok and self.fw != LAND and self.fw not in PILOT_MODES:
            self._raise("position", "land")
        self._fly_failsafe()

    def _fly_failsafe(self) -> None:
        """Fly the most severe active failsafe (a delayed one holds first)."""
        v = self.v
        acting = [a for a in self.failsafes.values() if a != "warn"]
        if not acting:
            return
        action = max(acting, key=SEVERITY.__getitem__)
        if action in ("disarm", "terminate"):
            self._disarm(BY_FAILSAFE)
            return
        if v.t < self.delay_until and action in DELAYABLE:
            action = "hold"
        if not v.gps_ok and action in ("hold", "rtl"):
            action = "land"  # no position: descend
        if not v.in_air:
            if v.took_off and v.mode is Mode.LAND:
                return  # landed: LAND waits for the disarm
            action = "hold"
        fw, behaviour = ACTION_MODES[action]
        if fw != self.fw or behaviour is not v.mode:
            self._enter(fw, user=False, behaviour=behaviour)

    def after_step(self) -> None:
        v = self.v
        if self.fw == TAKEOFF and v.armed and v.in_air and v.guidance.takeoff_reached(v.state):
            self._enter(LOITER, user=True)  # the navigator's end of the take-off
            v.set_mode(Mode.HOLD, target=v.guidance.takeoff_hold_point(v.state))
        if v.armed and not v.in_air:
            if v.took_off:
                limit = v.params["COM_DISARM_LAND"]
                if limit > 0 and v.t - v.landed_at >= limit:
                    self._disarm(BY_LANDING)
            else:
                limit = v.params["COM_DISARM_PRFLT"]
                if limit > 0 and self.fw != TAKEOFF and v.t - v.armed_at >= limit:
                    self._disarm(BY_PREFLIGHT)
