"""ArduCopter's rules: its modes and their numbers, arming per mode, GUIDED, the GCS failsafe,
its parameters.

:class:`ArduCopter` implements :class:`sitl_mock.autopilot.Autopilot` for one vehicle. What it
reproduces was measured on ArduCopter 4.6.2 SITL driven by MAVSDK 4 (``docs/px4-vs-mock.md``
lists each rule, how it was seen, and the test that pins it):

- HEARTBEAT autopilot ARDUPILOTMEGA (3), type QUADROTOR (2), ``custom_mode`` = the plain mode
  number (:data:`MODES`), base_mode 81, or 89 with GUIDED_ENABLED in the position modes, +128
  armed; system_status BOOT (1) until "ArduPilot Ready", STANDBY (3), ACTIVE (4) armed,
  CRITICAL (5) while a failsafe is set (sticky after landing, until it clears). A HEARTBEAT
  goes out at once on a mode change, an arming only shows with the next 1 Hz one.
- Boot in STABILIZE (INITIAL_MODE); a mode set before STANDBY is acknowledged, then undone.
  Then the GPS fix (GLOBAL_POSITION_INT carries lat = lon = alt = 0 before it), home ("EKF3
  IMU0 origin set", HOME_POSITION sent once, and again at every arming: home moves there),
  the prearm checks of STABILIZE, and last "EKF3 IMU0 is using GPS": only then the position
  modes (GUIDED, LOITER, POSHOLD...) pass their prearm checks. The default boot is shorter
  than the measured ~41 s (:data:`BOOT_TIMES`); the order is kept.
- Arming only in the armable modes; every refusal is MAV_RESULT_FAILED with an "Arm: ..."
  STATUSTEXT. STATUSTEXT goes to everyone. An unknown mode number is FAILED with "No such mode
  N"; a mode whose init fails is FAILED with "Mode change to X failed: ...".
- GUIDED: NAV_TAKEOFF (param7 = metres above home; armed, on the ground) spins up ~2.5 s,
  climbs at up to WPNAV_SPEED_UP and stays GUIDED (landed_state TAKEOFF during the climb, then
  IN_AIR). SET_POSITION_TARGET is obeyed only in GUIDED; a velocity target holds for
  GUID_TIMEOUT, then the vehicle stops and hovers, still GUIDED. MAVSDK's hold is BRAKE (17),
  its offboard start GUIDED (4) with no setpoint-stream precondition.
- The GCS failsafe: its clock starts with the first HEARTBEAT from system SYSID_MYGCS (any
  MAV_TYPE); FS_GCS_TIMEOUT after the last one, "GCS Failsafe" and FS_GCS_ENABLE's action (5
  LAND after a 4 s pause, 7 BRAKE and hover), FS_OPTIONS' exceptions; "Arm: GCS failsafe on"
  until the next heartbeat clears it ("GCS Failsafe Cleared").
- LAND disarms at land detection (~2 s after touchdown); a landing in another mode disarms
  DISARM_DELAY later, and so does an armed vehicle that never took off. Disarm in the air is
  refused.
- Parameters with their real types (INT8 / INT16 / INT32 / REAL32), values as plain floats; a
  PARAM_SET of the wrong type is applied anyway (truncated); unknown names get no answer.
- The airframe: commands taken up after 0.33 s, a first-order lag of 0.45 s, |a| ≤ 2.5 m/s².

Where the mock is simpler than ArduCopter, on purpose: no RC (SITL's RC sits at low throttle;
the pilot's modes hold in the air), no mission (AUTO never runs), SmartRTL flies RTL, no
EKF failsafe beyond GPS loss (LAND), the battery failsafe on a fixed charge threshold.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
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
    PARAM_INT8,
    PARAM_INT16,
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

__all__ = ["BOOT_TIMES", "FAST_PARAMS", "MODES", "PARAM_DEFAULTS", "ArduCopter", "CopterMode"]

M = mavlink
#: MAV_STATE values of HEARTBEAT.system_status.
STATE_UNINIT: int = M.MAV_STATE_UNINIT
STATE_BOOT: int = M.MAV_STATE_BOOT
STATE_STANDBY: int = M.MAV_STATE_STANDBY
STATE_ACTIVE: int = M.MAV_STATE_ACTIVE
STATE_CRITICAL: int = M.MAV_STATE_CRITICAL
#: base_mode's armed flag.
ARMED_FLAG: int = M.MAV_MODE_FLAG_SAFETY_ARMED
GUIDED_FLAG: int = M.MAV_MODE_FLAG_GUIDED_ENABLED


@dataclass(frozen=True)
class CopterMode:
    """One ArduCopter flight mode."""

    number: int
    label: str
    """The name as the mode table writes it (HEARTBEAT decoders show this)."""
    behaviour: Mode
    """What the mock flies in it."""
    armable: bool = False
    position: bool = False
    """Needs a position estimate: to arm in it, and to enter it armed."""
    guided_flag: bool = False
    """HEARTBEAT base_mode carries GUIDED_ENABLED."""
    autopilot: bool = False
    """The autopilot flies it (not the pilot): FS_OPTIONS' pilot-control exception does not
    apply."""
    init_fails: tuple[str, ...] | None = None
    """Texts before the refusal when entering it always fails in the mock (None: it
    enters)."""
    fail_reason: str = "init failed"
    text_name: str = ""
    """The name ArduCopter's texts use ("SMARTRTL", "AUTO RTL"; default: :attr:`label`)."""

    @property
    def name(self) -> str:
        return self.text_name or self.label


STABILIZE, GUIDED, LOITER, RTL_MODE, LAND_MODE, BRAKE, AUTO = 0, 4, 5, 6, 9, 17, 3
SMART_RTL = 21

_MODE_LIST = (
    CopterMode(0, "STABILIZE", Mode.MANUAL, armable=True),
    CopterMode(1, "ACRO", Mode.MANUAL, armable=True),
    CopterMode(2, "ALT_HOLD", Mode.MANUAL, armable=True),
    CopterMode(3, "AUTO", Mode.HOLD, position=True, guided_flag=True, autopilot=True),
    CopterMode(4, "GUIDED", Mode.HOLD, True, True, True, True),
    CopterMode(5, "LOITER", Mode.HOLD, True, True, True),
    CopterMode(6, "RTL", Mode.RTL, position=True, guided_flag=True, autopilot=True),
    CopterMode(7, "CIRCLE", Mode.HOLD, position=True, guided_flag=True, autopilot=True),
    CopterMode(9, "LAND", Mode.LAND, guided_flag=True, autopilot=True),
    CopterMode(11, "DRIFT", Mode.MANUAL, armable=True, position=True),
    CopterMode(14, "FLIP", Mode.MANUAL, init_fails=()),
    CopterMode(15, "AUTOTUNE", Mode.MANUAL, init_fails=()),
    CopterMode(16, "POSHOLD", Mode.HOLD, True, True, True),
    CopterMode(17, "BRAKE", Mode.HOLD, position=True, guided_flag=True),
    CopterMode(18, "THROW", Mode.MANUAL, armable=True, position=True),
    CopterMode(19, "AVOID_ADSB", Mode.HOLD, position=True, guided_flag=True, autopilot=True),
    CopterMode(20, "GUIDED_NOGPS", Mode.MANUAL, True, False, True, True),
    CopterMode(
        21,
        "SMART_RTL",
        Mode.RTL,
        position=True,
        guided_flag=True,
        autopilot=True,
        text_name="SMARTRTL",
    ),
    CopterMode(22, "FLOWHOLD", Mode.MANUAL, init_fails=()),
    CopterMode(23, "FOLLOW", Mode.HOLD, init_fails=("Set FOLL_ENABLE = 1",)),
    CopterMode(24, "ZIGZAG", Mode.HOLD, True, True, True),
    CopterMode(25, "SYSTEMID", Mode.MANUAL, init_fails=("No axis selected, SID_AXIS = 0",)),
    CopterMode(
        27,
        "AUTO_RTL",
        Mode.RTL,
        init_fails=("Unable to start landing sequence",),
        fail_reason="No return path or landing sequence found",
        text_name="AUTO RTL",
    ),
    CopterMode(28, "TURTLE", Mode.MANUAL, init_fails=()),
)
#: ArduCopter 4.6.2's modes by number (8, 10, 12 never existed; 13 SPORT and 26 AUTOROTATE
#: are not in the quad build).
MODES: Mapping[int, CopterMode] = {m.number: m for m in _MODE_LIST}

#: The boot, in seconds. Measured on 4.6.2 SITL: STANDBY 2.5, GPS fix 10.1, home 20.0,
#: STABILIZE's prearm 23.6, "EKF3 IMU0 is using GPS" 41.4; the mock's default is shorter,
#: in the same order (VehicleConfig.ready_delay moves all of them).
BOOT_TIMES: Mapping[str, float] = {
    "standby": 2.5,
    "gps_fix": 5.0,
    "home": 7.0,
    "prearm_manual": 8.0,
    "ekf_gps": 12.0,
}

#: name -> (default, MAV_PARAM_TYPE), ArduCopter 4.6.2's defaults and types (as read back).
PARAM_DEFAULTS: dict[str, tuple[float, int]] = {
    "SYSID_THISMAV": (1, PARAM_INT16),
    "SYSID_MYGCS": (255, PARAM_INT16),
    "SYSID_ENFORCE": (0, PARAM_INT8),
    "FS_GCS_ENABLE": (0, PARAM_INT8),
    "FS_GCS_TIMEOUT": (5.0, PARAM_REAL32),
    "FS_OPTIONS": (16, PARAM_INT32),
    "FS_THR_ENABLE": (1, PARAM_INT8),
    "FS_EKF_ACTION": (1, PARAM_INT8),
    "BATT_FS_LOW_ACT": (0, PARAM_INT8),
    "BATT_FS_CRT_ACT": (0, PARAM_INT8),
    "GUID_TIMEOUT": (3.0, PARAM_REAL32),
    "GUID_OPTIONS": (0, PARAM_INT32),
    "DISARM_DELAY": (10, PARAM_INT8),
    "LAND_SPEED": (50, PARAM_INT16),
    "LAND_SPEED_HIGH": (0, PARAM_INT16),
    "LAND_ALT_LOW": (1000, PARAM_INT16),
    "RTL_ALT": (1500, PARAM_INT16),
    "WPNAV_SPEED": (1000.0, PARAM_REAL32),
    "WPNAV_SPEED_UP": (250.0, PARAM_REAL32),
    "WPNAV_SPEED_DN": (150.0, PARAM_REAL32),
    "WPNAV_ACCEL": (250.0, PARAM_REAL32),
    "PILOT_TKOFF_ALT": (0.0, PARAM_REAL32),
    "ARMING_CHECK": (1, PARAM_INT32),
    "INITIAL_MODE": (0, PARAM_INT8),
    "FENCE_ENABLE": (0, PARAM_INT8),
    "ANGLE_MAX": (3000, PARAM_INT16),
    "LOIT_SPEED": (1250.0, PARAM_REAL32),
    "PSC_VELXY_P": (2.0, PARAM_REAL32),
    "PSC_JERK_XY": (5.0, PARAM_REAL32),
    "MOT_SPIN_ARM": (0.1, PARAM_REAL32),
    "SR0_POSITION": (10, PARAM_INT16),
    "SR0_EXTRA1": (10, PARAM_INT16),
    "SR0_EXT_STAT": (2, PARAM_INT16),
}

#: Parameters that set the airframe's limits (cm/s, cm/s²) -> the AirframeParams field (m).
AIRFRAME_PARAMS = {
    "WPNAV_SPEED": "max_speed_xy",
    "WPNAV_SPEED_UP": "max_climb",
    "WPNAV_SPEED_DN": "max_descent",
    "WPNAV_ACCEL": "max_accel",
}
#: cm to m.
CM = 0.01

#: Quick climbs, descents and auto-disarm, for tests.
FAST_PARAMS: dict[str, float] = {
    "WPNAV_SPEED_UP": 500.0,
    "WPNAV_SPEED_DN": 500.0,
    "LAND_SPEED": 300,
    "DISARM_DELAY": 2,
}

#: ArduCopter's airframe in GUIDED velocity control, as measured: the command taken up after
#: 0.325 s, then a first-order lag of 0.45 s at |a| ≤ 2.5 m/s² (WPNAV_ACCEL) — stopping
#: distances 0.71 / 1.69 / 3.10 m from 1 / 2 / 3 m/s.
DEFAULT_AIRFRAME = AirframeParams(
    tau=0.45, dead_time=0.325, max_accel=2.5, max_speed_xy=10.0, max_climb=2.5, max_descent=1.5
)

#: EKF_STATUS_REPORT, ArduPilot's dialect.
MSG_ID_EKF_STATUS_REPORT = 193
#: Streams sent without being asked for (the SITL's SR0_* rates). EXTENDED_SYS_STATE only when
#: SET_MESSAGE_INTERVAL asks for it; HOME_POSITION once when set (and at every arming).
DEFAULT_RATES_HZ: Mapping[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    MSG_ID_EKF_STATUS_REPORT: 2.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0,
}
STREAMS = frozenset(
    {
        *DEFAULT_RATES_HZ,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
        M.MAVLINK_MSG_ID_HOME_POSITION,
        M.MAVLINK_MSG_ID_ALTITUDE,
    }
)

#: Take-off in GUIDED: no motion for 2.5 s (spool-up), the climb rate ramped up over 0.5 s,
#: the approach to the height (m/s², 1/s): fitted to the measured climb (95 % of 7 m at
#: 7.4 s, 7.0 m at 8.6 s, peak 2.15 m/s, no overshoot).
TAKEOFF_SPOOL_S = 2.5
TAKEOFF_RAMP_S = 0.5
TAKEOFF_DECEL = 0.5
TAKEOFF_GAIN = 1.5
TAKEOFF_DONE = 0.05
#: The land detector (s from touchdown; measured ~2), LAND's pause on a failsafe (s; measured
#: 4-4.5), and how late the GCS failsafe fires after FS_GCS_TIMEOUT (s; measured 0.1-0.27).
LAND_DETECT_S = 2.0
LAND_PAUSE_S = 4.0
GCS_FAILSAFE_LATENCY = 0.1
#: The config's delay scale is a time scale for the take-off's approach: its gain (1/s) is
#: divided by it, its deceleration (m/s²) by its square; never by less than this.
MIN_DELAY_SCALE = 1e-3
#: Battery thresholds (share of the charge) for the battery failsafe.
BATTERY_LOW = 0.15
BATTERY_CRITICAL = 0.07
#: FS_OPTIONS bits.
FS_OPT_CONTINUE_AUTO = 1 << 1
FS_OPT_CONTINUE_LANDING = 1 << 3
FS_OPT_CONTINUE_PILOT = 1 << 4
#: FS_GCS_ENABLE -> the mode number its action flies (3, 4: SmartRTL; 6: RTL; other: RTL).
GCS_FAILSAFE_MODES = {
    1: RTL_MODE,
    2: RTL_MODE,
    3: SMART_RTL,
    4: SMART_RTL,
    5: LAND_MODE,
    6: RTL_MODE,
    7: BRAKE,
}
#: BATT_FS_*_ACT -> mode number (5: terminate).
BATTERY_FAILSAFE_MODES = {1: LAND_MODE, 2: RTL_MODE, 3: SMART_RTL, 4: SMART_RTL}
BATTERY_TERMINATE = 5

#: ArduCopter 4.6.2, FIRMWARE_VERSION_TYPE_OFFICIAL.
FLIGHT_SW_VERSION = (4 << 24) | (6 << 16) | (2 << 8) | 255
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
_SENSORS: int = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
)
_GPS: int = M.MAV_SYS_STATUS_SENSOR_GPS
_AHRS: int = M.MAV_SYS_STATUS_AHRS
_BATTERY: int = M.MAV_SYS_STATUS_SENSOR_BATTERY
_PREARM: int = M.MAV_SYS_STATUS_PREARM_CHECK
_PRESENT: int = _SENSORS | _GPS | _AHRS | _BATTERY | _PREARM
#: EKF_STATUS_REPORT flags (measured on 4.6.2 SITL): uninitialised; attitude, velocities and
#: height with a constant position; and with the absolute horizontal position.
EKF_UNINITIALISED = 0x0400
EKF_NO_POSITION = 0x00A7
EKF_ON_GPS = 0x033F
#: base_mode: CUSTOM | STABILIZE | MANUAL_INPUT, and GUIDED_ENABLED.
_BASE: int = (
    M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
)

#: MAV_SEVERITY of the texts.
CRITICAL, WARNING, INFO = 2, 4, 6
ARMING = "Arming motors"
DISARMING = "Disarming motors"
READY = "ArduPilot Ready"
ORIGIN_SET = "EKF3 IMU0 origin set"
USING_GPS = "EKF3 IMU0 is using GPS"
NO_SUCH_MODE = "No such mode {}"
MODE_FAILED = "Mode change to {} failed: {}"
NOT_ARMABLE = "Arm: {} mode not armable"
NEED_POSITION = "Arm: Need Position Estimate"
WAITING_FOR_HOME = "Arm: AHRS: waiting for home"
GYROS = "Arm: Gyros inconsistent"
GCS_FAILSAFE_ON = "Arm: GCS failsafe on"
SAFETY_SWITCH = "Arm: Hardware safety switch"
BATTERY_UNHEALTHY = "Arm: Battery 1 unhealthy"
GCS_FAILSAFE = "GCS Failsafe"
GCS_FAILSAFE_CLEARED = "GCS Failsafe Cleared"
EKF_FAILSAFE = "EKF Failsafe: changed to {} Mode"
WAITING_FOR_THROW = "waiting for throw"


class ArduCopter:
    """ArduCopter's rules for one vehicle (see the module docstring)."""

    name: ClassVar[str] = "ardupilot"
    mav_autopilot: ClassVar[int] = M.MAV_AUTOPILOT_ARDUPILOTMEGA
    mav_type: ClassVar[int] = M.MAV_TYPE_QUADROTOR
    capabilities: ClassVar[int] = CAPABILITIES
    flight_sw_version: ClassVar[int] = FLIGHT_SW_VERSION
    param_defaults: ClassVar[Mapping[str, tuple[float, int]]] = PARAM_DEFAULTS
    fast_params: ClassVar[Mapping[str, float]] = FAST_PARAMS
    default_airframe: ClassVar[AirframeParams] = DEFAULT_AIRFRAME
    boot_times: ClassVar[Mapping[str, float]] = BOOT_TIMES
    ready_milestone: ClassVar[str] = "ekf_gps"
    default_rates: ClassVar[Mapping[int, float]] = DEFAULT_RATES_HZ
    streams: ClassVar[frozenset[int]] = STREAMS
    statustext_needs_gcs: ClassVar[bool] = False
    heartbeat_on_arming: ClassVar[bool] = False
    request_unavailable: ClassVar[Result] = Result.FAILED

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        self.fw = STABILIZE
        """The flight mode (HEARTBEAT.custom_mode)."""
        self.gcs_heard_t: float | None = None
        """When a HEARTBEAT from SYSID_MYGCS last came (None: never since boot)."""
        self.gcs_failsafe = False
        self.other_failsafe = False
        """The EKF (GPS) or battery failsafe has fired since the last arming."""
        self._said: set[str] = set()
        """Boot milestones announced."""
        self._battery_seen = BatteryState.OK

    # ---------------------------------------------------------------- parameters
    def initial_params(self) -> dict[str, float]:
        v = self.v
        out = {k: float(d) for k, (d, _) in PARAM_DEFAULTS.items()}
        out["SYSID_THISMAV"] = float(v.system_id)
        for name, field_name in AIRFRAME_PARAMS.items():
            out[name] = round(float(getattr(v.airframe, field_name)) / CM, 3)
        return out

    def param_changed(self, name: str, value: float, *, remote: bool) -> None:
        v = self.v
        if name == "WPNAV_SPEED":
            v.guidance.cruise = value * CM
        field_name = AIRFRAME_PARAMS.get(name)
        if field_name is not None and value > 0:
            limits: dict[str, Any] = {field_name: value * CM}
            v.airframe = replace(v.airframe, **limits)

    def param_set_accepted(self, name: str, ptype: int) -> bool:
        """Any PARAM_SET of a known name, whatever its type (ArduCopter casts the value)."""
        return True

    def guidance_params(self) -> GuidanceParams:
        p = self.v.params
        scale = max(self.v.config.delay_scale, MIN_DELAY_SCALE)
        high = p["LAND_SPEED_HIGH"] if p["LAND_SPEED_HIGH"] > 0 else p["WPNAV_SPEED_DN"]
        alt_low = p["LAND_ALT_LOW"] * CM
        return GuidanceParams(
            cruise_speed=p["WPNAV_SPEED"] * CM,
            takeoff_speed=p["WPNAV_SPEED_UP"] * CM,
            land_speed=p["LAND_SPEED"] * CM,
            return_alt=p["RTL_ALT"] * CM,
            takeoff_delay=TAKEOFF_SPOOL_S * scale,
            takeoff_ramp=TAKEOFF_RAMP_S * scale,
            takeoff_decel=TAKEOFF_DECEL / scale**2,
            takeoff_gain=TAKEOFF_GAIN / scale,
            takeoff_done=TAKEOFF_DONE,
            takeoff_detect=TAKEOFF_SPOOL_S * scale,
            land_speed_high=max(high * CM, p["LAND_SPEED"] * CM),
            land_alt_low=alt_low,
            land_alt_high=alt_low,
        )

    def encode_param(self, value: float, ptype: int) -> float:
        """The value itself, whatever its type (PARAM_ENCODE_C_CAST)."""
        return float(value)

    def decode_param(self, value: float, ptype: int) -> float:
        return float(value)

    # ---------------------------------------------------------------- identity
    @property
    def mode(self) -> CopterMode:
        return MODES[self.fw]

    def custom_mode(self) -> int:
        return self.fw

    def mode_name(self) -> str:
        return self.mode.label

    def base_mode(self) -> int:
        base = _BASE | (GUIDED_FLAG if self.mode.guided_flag else 0)
        return base | (ARMED_FLAG if self.v.armed else 0)

    def system_status(self) -> int:
        v = self.v
        if not v.booted("standby"):
            return STATE_BOOT
        if self.gcs_failsafe or self.other_failsafe or v.battery_critical():
            return STATE_CRITICAL
        return STATE_ACTIVE if v.armed else STATE_STANDBY

    def sensor_bits(self) -> tuple[int, int, int]:
        v = self.v
        health = 0
        if v.booted("standby") and not v.never_healthy:
            health |= _SENSORS | _BATTERY
            if v.gps_ok and v.booted("gps_fix"):
                health |= _GPS
            if self.position_ok():
                health |= _AHRS
        if self.armable():
            health |= _PREARM
        if v.battery_critical():
            health &= ~_BATTERY
        return _PRESENT, _PRESENT, health

    def global_position_known(self) -> bool:
        return self.v.gps_ok and self.v.booted("gps_fix")

    def local_position_known(self) -> bool:
        """LOCAL_POSITION_NED only once the EKF has a position (it uses GPS)."""
        return self.position_ok()

    def home_known(self) -> bool:
        return self.v.booted("home")

    def ekf_flags(self) -> int:
        """EKF3's flags as measured: uninitialised until STANDBY, then attitude, velocity and
        height but only a constant position (0x00a7), then the absolute position too (0x033f)
        once it uses GPS: MAVSDK's position health follows the last."""
        v = self.v
        if not v.booted("standby"):
            return EKF_UNINITIALISED
        return EKF_ON_GPS if self.position_ok() else EKF_NO_POSITION

    # ---------------------------------------------------------------- inputs
    def heartbeat_from(self, system_id: int, mav_type: int) -> None:
        """Only SYSID_MYGCS's heartbeats (of any MAV_TYPE) feed the GCS failsafe."""
        v = self.v
        if system_id != int(v.params["SYSID_MYGCS"]):
            return
        self.gcs_heard_t = v.t
        if self.gcs_failsafe:
            self.gcs_failsafe = False
            v.say(WARNING, GCS_FAILSAFE_CLEARED)

    def take_setpoint(self) -> bool:
        """Only in GUIDED; in the air the vehicle then follows it (ending a take-off or a
        GUID_TIMEOUT stop)."""
        v = self.v
        if self.fw != GUIDED:
            return False
        if v.armed and v.in_air and v.mode is not Mode.OFFBOARD:
            v.set_mode(Mode.OFFBOARD)
        return True

    def set_mode(self, base_mode: int, custom_mode: int) -> Result:
        if not base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Result.UNSUPPORTED
        return self._change_mode(custom_mode)

    def command(self, cmd: int, p: tuple[float, ...], *, is_int: bool) -> Result:
        v = self.v
        if cmd == CMD_COMPONENT_ARM_DISARM:
            return self._cmd_arm(p[0] > 0.5, p[1] == FORCE_MAGIC)
        if cmd == CMD_NAV_TAKEOFF:
            return self._cmd_takeoff(p[6])
        if cmd == CMD_NAV_LAND:
            return self._change_mode(LAND_MODE)
        if cmd == CMD_NAV_RETURN_TO_LAUNCH:
            return self._change_mode(RTL_MODE)
        if cmd == CMD_DO_SET_MODE:
            if not (math.isfinite(p[0]) and math.isfinite(p[1])):
                return Result.FAILED
            return self.set_mode(int(p[0]), int(p[1]))
        if cmd == CMD_DO_CHANGE_SPEED:
            if math.isfinite(p[1]) and p[1] > 0:
                v.guidance.cruise = float(p[1])
            return Result.ACCEPTED
        if cmd == CMD_DO_REPOSITION:
            return self._cmd_reposition(p, is_int)
        if cmd == CMD_DO_FLIGHTTERMINATION:
            if p[0] > 0.5 and v.armed:
                self._disarm()
                return Result.ACCEPTED
            return Result.FAILED
        if cmd == CMD_RUN_PREARM_CHECKS:
            for line in self._arm_failures():
                v.say(CRITICAL, "Pre" + line)
            return Result.ACCEPTED
        if cmd == CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            return Result.FAILED if v.armed else Result.UNSUPPORTED
        return Result.UNSUPPORTED

    # ---------------------------------------------------------------- modes
    def _enter(self, number: int) -> None:
        self.fw = number
        self.v.set_mode(MODES[number].behaviour)

    def _change_mode(self, number: int) -> Result:
        """A mode change asked for (DO_SET_MODE, SET_MODE, NAV_LAND, NAV_RTL)."""
        v = self.v
        m = MODES.get(number)
        if m is None:
            v.say(WARNING, NO_SUCH_MODE.format(number))
            return Result.FAILED
        if number == self.fw:
            return Result.ACCEPTED
        if m.init_fails is not None or (number == AUTO and v.armed):
            for line in m.init_fails or ():
                v.say(WARNING, line)
            v.say(WARNING, MODE_FAILED.format(m.name, m.fail_reason))
            return Result.FAILED
        if v.armed and m.position and not self.position_ok():
            v.say(WARNING, MODE_FAILED.format(m.name, "requires position"))
            return Result.FAILED
        self._enter(number)
        return Result.ACCEPTED

    def position_ok(self) -> bool:
        """The EKF has a position (it uses GPS)."""
        return self.v.gps_ok and self.v.booted("ekf_gps")

    # ---------------------------------------------------------------- arming
    def _arm_failures(self) -> list[str]:
        """Why arming in the current mode is refused now ("Arm: ..." texts; empty: it is
        not)."""
        v = self.v
        m = self.mode
        if self.gcs_failsafe:
            return [GCS_FAILSAFE_ON]
        if not m.armable:
            return [NOT_ARMABLE.format(m.name)]
        if not v.booted("home"):
            return [WAITING_FOR_HOME]
        if v.never_healthy or not v.booted("prearm_manual"):
            return [GYROS]
        if m.position and not self.position_ok():
            return [NEED_POSITION]
        if self.battery_state() is BatteryState.CRITICAL:
            return [BATTERY_UNHEALTHY]
        return []

    def armable(self) -> bool:
        v = self.v
        return not v.armed and not v.in_air and not self._arm_failures()

    def _cmd_arm(self, arm: bool, force: bool) -> Result:
        v = self.v
        if arm:
            if v.armed:
                return Result.ACCEPTED
            if not force:
                why = self._arm_failures()
                if v.deny_arming and not why:
                    why = [SAFETY_SWITCH]
                if why:
                    for line in why:
                        v.say(CRITICAL, line)
                    return Result.FAILED
            v.arm()
            self.other_failsafe = False
            v.say(INFO, ARMING)
            if self.mode.label == "THROW":
                v.say(INFO, WAITING_FOR_THROW)
            return Result.ACCEPTED
        if not v.armed:
            return Result.ACCEPTED
        if v.in_air and not force:
            return Result.FAILED
        self._disarm()
        return Result.ACCEPTED

    def _disarm(self) -> None:
        self.v.disarm()
        self.v.say(INFO, DISARMING)

    def _cmd_takeoff(self, alt: float) -> Result:
        """NAV_TAKEOFF: param7 metres above home; armed, on the ground, in GUIDED."""
        v = self.v
        if not (v.armed and not v.in_air and self.fw == GUIDED and math.isfinite(alt)):
            return Result.FAILED
        if alt <= 0 or v.mode is Mode.TAKEOFF:
            return Result.FAILED if alt <= 0 else Result.ACCEPTED
        v.guidance.takeoff_alt = alt
        v.set_mode(Mode.TAKEOFF)
        return Result.ACCEPTED

    def _cmd_reposition(self, p: tuple[float, ...], is_int: bool) -> Result:
        v = self.v
        if not (v.armed and v.in_air and self.fw == GUIDED):
            return Result.FAILED
        lat, lon, alt = p[4], p[5], p[6]
        if is_int:
            lat, lon = lat * 1e-7, lon * 1e-7
        if not (math.isfinite(lat) and math.isfinite(lon)):
            return Result.FAILED
        cur = v.state.pos
        has_alt = math.isfinite(alt)
        e, n, u = v.home_frame.from_geodetic(lat, lon, alt if has_alt else v.origin[2])
        v.set_mode(Mode.HOLD, target=[n, e, -u if has_alt else cur[2]])
        return Result.ACCEPTED

    # ---------------------------------------------------------------- checks
    def battery_state(self) -> BatteryState:
        level = self.v.battery
        if level <= BATTERY_CRITICAL:
            return BatteryState.CRITICAL
        if level <= BATTERY_LOW:
            return BatteryState.LOW
        return BatteryState.OK

    def land_detect_delay(self) -> float:
        return LAND_DETECT_S * self.v.config.delay_scale

    def takeoff_detected(self) -> None:
        """ArduCopter says nothing."""

    def landing_detected(self) -> None:
        """LAND (and RTL's landing) disarm at once."""
        if self.v.armed and self.fw in (LAND_MODE, RTL_MODE, SMART_RTL):
            self._disarm()

    def _boot(self) -> None:
        """Announce the boot milestones; at STANDBY the mode becomes INITIAL_MODE (undoing any
        mode set before)."""
        v = self.v
        for milestone, text in (("standby", READY), ("home", ORIGIN_SET), ("ekf_gps", USING_GPS)):
            if milestone not in self._said and v.booted(milestone):
                self._said.add(milestone)
                v.say(INFO, text)
                if milestone == "standby":
                    initial = int(v.params["INITIAL_MODE"])
                    self._enter(initial if initial in MODES else STABILIZE)

    def _failsafe_mode(self, number: int, *, pause: bool = False) -> None:
        """Fly failsafe mode ``number`` (LAND after ``pause``: ArduCopter's land with pause;
        RTL / BRAKE fall back to it where they cannot run)."""
        v = self.v
        if number != LAND_MODE and not self.position_ok():
            number, pause = LAND_MODE, True
        self._enter(number)
        if number == LAND_MODE and pause:
            v.guidance.land_pause_until = v.t + LAND_PAUSE_S * v.config.delay_scale

    def _gcs_failsafe(self) -> None:
        """FS_GCS_ENABLE's action, with ArduCopter's exceptions (disarmed, landed, FS_OPTIONS)."""
        v, p = self.v, self.v.params
        opts = int(p["FS_OPTIONS"])
        m = self.mode
        landing = self.fw == LAND_MODE or v.guidance.landing(v.mode)
        if not v.armed:
            v.say(WARNING, GCS_FAILSAFE)
        elif not v.in_air:
            v.say(WARNING, GCS_FAILSAFE + ": Disarming")
            self._disarm()
        elif landing and opts & FS_OPT_CONTINUE_LANDING:
            v.say(WARNING, GCS_FAILSAFE + ": Continuing Landing")
        elif self.fw == AUTO and opts & FS_OPT_CONTINUE_AUTO:
            v.say(WARNING, GCS_FAILSAFE + ": Continuing Auto Mode")
        elif opts & FS_OPT_CONTINUE_PILOT and not m.autopilot:
            v.say(WARNING, GCS_FAILSAFE + ": Continuing Pilot Control")
        else:
            v.say(WARNING, GCS_FAILSAFE)
            number = GCS_FAILSAFE_MODES.get(int(p["FS_GCS_ENABLE"]), RTL_MODE)
            self._failsafe_mode(number, pause=True)

    def check_failsafes(self) -> None:
        v, p = self.v, self.v.params
        self._boot()
        sp = v.guidance.setpoint
        velocity_only = all(x is None for x in sp.pos)
        if (
            self.fw == GUIDED
            and v.mode is Mode.OFFBOARD
            and velocity_only
            and v.t - v.setpoint_last_t > p["GUID_TIMEOUT"]
        ):
            v.set_mode(Mode.HOLD)  # GUID_TIMEOUT: stop, and hover in GUIDED
        heard = self.gcs_heard_t
        if (
            int(p["FS_GCS_ENABLE"]) != 0
            and heard is not None
            and not self.gcs_failsafe
            and v.t - heard > p["FS_GCS_TIMEOUT"] + GCS_FAILSAFE_LATENCY
        ):
            self.gcs_failsafe = True
            self._gcs_failsafe()
        blind = v.armed and v.in_air and not v.gps_ok and self.mode.position
        if blind and self.fw != LAND_MODE and int(p["FS_EKF_ACTION"]) != 0:
            self.other_failsafe = True
            self._failsafe_mode(LAND_MODE)
            v.say(CRITICAL, EKF_FAILSAFE.format("LAND"))
        battery = self.battery_state()
        if v.armed and battery is not self._battery_seen:
            self._battery_seen = battery
            if battery is not BatteryState.OK:
                critical = battery is BatteryState.CRITICAL
                act = int(p["BATT_FS_CRT_ACT" if critical else "BATT_FS_LOW_ACT"])
                word = "critical" if critical else "low"
                v.say(CRITICAL if critical else WARNING, f"Battery 1 is {word}")
                if act == BATTERY_TERMINATE:
                    self._disarm()
                elif act in BATTERY_FAILSAFE_MODES and v.in_air:
                    self.other_failsafe = True
                    self._failsafe_mode(BATTERY_FAILSAFE_MODES[act])

    def after_step(self) -> None:
        v = self.v
        g = v.guidance
        if v.mode is Mode.TAKEOFF and v.in_air and g.takeoff_reached(v.state):
            v.set_mode(Mode.HOLD, target=g.takeoff_hold_point(v.state))  # and stays GUIDED
        if not v.armed or v.in_air:
            return
        delay = v.params["DISARM_DELAY"]
        if delay <= 0 or v.mode is Mode.TAKEOFF:
            return
        since = v.landed_at if v.took_off else v.armed_at
        if v.t - since >= delay:
            self._disarm()
