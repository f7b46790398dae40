"""PX4's rules: commands, arming, the mode machine and its numbers, failsafes, parameters.

:class:`PX4` implements :class:`sitl_mock.autopilot.Autopilot` for one vehicle. What it
reproduces (the facts measured on PX4 SITL are in ``docs/design.md`` §5):

- ``custom_mode = main << 16 | sub << 24``; OFFBOARD main 6; AUTO main 4 with sub TAKEOFF 2,
  LOITER (HOLD) 3, MISSION 4, RTL 5, LAND 6. HEARTBEAT autopilot MAV_AUTOPILOT_PX4;
  integer parameters travel bytewise inside PARAM_VALUE's float (PARAM_ENCODE_BYTEWISE).
- OFFBOARD is refused (TEMPORARILY_REJECTED, as PX4's commander answers) unless setpoints
  stream above 2 Hz: the last two arrived less than 0.5 s apart and the last one less than
  0.5 s ago. In OFFBOARD, no setpoint for ``COM_OF_LOSS_T`` s triggers ``COM_OBL_RC_ACT``.
- Arming is refused while unhealthy, without GPS, with a critical battery or in the air.
  Auto-disarm ``COM_DISARM_LAND`` s after landing, ``COM_DISARM_PRFLT`` s after arming if it
  never took off. A finished TAKEOFF switches to HOLD (AUTO.LOITER).
- Data-link loss (no heartbeat from any other system for ``COM_DL_LOSS_T`` s) triggers
  ``NAV_DLL_ACT``; battery critical triggers ``COM_LOW_BAT_ACT``; GPS loss in the air triggers
  a descent (LAND); a geofence breach (``GF_MAX_HOR_DIST`` / ``GF_MAX_VER_DIST``) triggers
  ``GF_ACTION``.
- Manual modes (POSCTL, ALTCTL, MANUAL, STABILIZED, ACRO) need an RC, which the mock has not:
  they are refused. MISSION is refused (no mission is ever uploaded).

Where the mock is simpler than PX4, on purpose:

- COM_OBL_RC_ACT 0-2 (position, altitude, manual) need an RC; without one the mock holds.
- Landing is detected at touchdown (PX4's land detector takes about a second more).
- Home is where the vehicle was spawned and does not move when arming.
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
    PARAM_INT32,
    PARAM_REAL32,
    BatteryState,
    Mode,
    Result,
)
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
#: Main modes that need an RC.
PX4_MANUAL_MAINS = (
    PX4_MAIN_MANUAL,
    PX4_MAIN_ALTCTL,
    PX4_MAIN_POSCTL,
    PX4_MAIN_ACRO,
    PX4_MAIN_STABILIZED,
)

#: The mock's modes as PX4's (main, sub).
MODES: Mapping[Mode, tuple[int, int]] = {
    Mode.HOLD: (PX4_MAIN_AUTO, PX4_SUB_LOITER),
    Mode.TAKEOFF: (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF),
    Mode.LAND: (PX4_MAIN_AUTO, PX4_SUB_LAND),
    Mode.RTL: (PX4_MAIN_AUTO, PX4_SUB_RTL),
    Mode.OFFBOARD: (PX4_MAIN_OFFBOARD, 0),
}
_AUTO_SUBS = {sub: mode for mode, (main, sub) in MODES.items() if main == PX4_MAIN_AUTO}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's HEARTBEAT.custom_mode for a main and sub mode."""
    return (main << 16) | (sub << 24)


_CUSTOM_MODES = {mode: px4_custom_mode(*ms) for mode, ms in MODES.items()}

#: param2 of COMPONENT_ARM_DISARM that forces arming or disarming past the checks.
FORCE_MAGIC = 21196.0
#: Setpoints must arrive at intervals below this (s), i.e. above 2 Hz, for OFFBOARD.
OFFBOARD_STREAM_MAX_GAP = 0.5
#: TAKEOFF never climbs to less than this height (m), whatever altitude it is given.
MIN_TAKEOFF_ALT = 0.5

#: name -> (default, MAV_PARAM_TYPE). PX4 defaults unless noted.
PARAM_DEFAULTS: dict[str, tuple[float, int]] = {
    "MIS_TAKEOFF_ALT": (2.5, PARAM_REAL32),
    "COM_OF_LOSS_T": (1.0, PARAM_REAL32),
    "COM_OBL_RC_ACT": (0, PARAM_INT32),
    "NAV_DLL_ACT": (0, PARAM_INT32),
    "COM_DL_LOSS_T": (10, PARAM_INT32),
    "COM_DISARM_LAND": (2.0, PARAM_REAL32),
    "COM_DISARM_PRFLT": (10.0, PARAM_REAL32),
    "COM_LOW_BAT_ACT": (0, PARAM_INT32),
    "BAT_LOW_THR": (0.15, PARAM_REAL32),
    "BAT_CRIT_THR": (0.07, PARAM_REAL32),
    "BAT_EMERGEN_THR": (0.05, PARAM_REAL32),
    "GF_ACTION": (1, PARAM_INT32),
    "GF_MAX_HOR_DIST": (0.0, PARAM_REAL32),
    "GF_MAX_VER_DIST": (0.0, PARAM_REAL32),
    "RTL_RETURN_ALT": (60.0, PARAM_REAL32),
    "MPC_XY_CRUISE": (5.0, PARAM_REAL32),
    "MPC_TKO_SPEED": (1.5, PARAM_REAL32),
    "MPC_LAND_SPEED": (0.7, PARAM_REAL32),
    "MAV_SYS_ID": (1, PARAM_INT32),
    # the airframe's limits (defaults replaced by the configured airframe's own)
    "MPC_XY_VEL_MAX": (12.0, PARAM_REAL32),
    "MPC_Z_VEL_MAX_UP": (3.0, PARAM_REAL32),
    "MPC_Z_VEL_MAX_DN": (1.5, PARAM_REAL32),
    "MPC_ACC_HOR_MAX": (5.0, PARAM_REAL32),
    # accepted and reported, no effect on the mock (no RC, no mission, no terrain)
    "RTL_DESCEND_ALT": (30.0, PARAM_REAL32),
    "RTL_LAND_DELAY": (0.0, PARAM_REAL32),
    "COM_RC_IN_MODE": (0, PARAM_INT32),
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
    "MPC_LAND_SPEED": 5.0,
    "COM_DISARM_LAND": 0.5,
    "MIS_TAKEOFF_ALT": 5.0,
}

#: COM_OBL_RC_ACT -> failsafe action (0-2 need an RC: the mock holds).
OFFBOARD_LOSS_ACTIONS = {3: "rtl", 4: "land", 6: "terminate", 7: "disarm"}
#: NAV_DLL_ACT -> failsafe action.
DATA_LINK_LOSS_ACTIONS = {1: "hold", 2: "rtl", 3: "land", 5: "terminate", 6: "disarm"}
#: COM_LOW_BAT_ACT -> action on a critical battery.
LOW_BATTERY_ACTIONS = {2: "land", 3: "rtl"}
#: GF_ACTION -> action on a geofence breach.
GEOFENCE_ACTIONS = {2: "hold", 3: "rtl", 4: "terminate", 5: "land"}
#: Failsafe action -> the mode it flies.
_ACTION_MODES = {"hold": Mode.HOLD, "land": Mode.LAND, "rtl": Mode.RTL}

#: PX4 v1.15.0, FIRMWARE_VERSION_TYPE_OFFICIAL.
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255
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


def _int_param(x: float) -> int | None:
    """A command parameter that carries an integer; None where it cannot."""
    return int(x) if math.isfinite(x) else None


class PX4:
    """PX4's rules for one vehicle (see the module docstring)."""

    name: ClassVar[str] = "px4"
    mav_autopilot: ClassVar[int] = M.MAV_AUTOPILOT_PX4
    capabilities: ClassVar[int] = CAPABILITIES
    flight_sw_version: ClassVar[int] = FLIGHT_SW_VERSION
    param_defaults: ClassVar[Mapping[str, tuple[float, int]]] = PARAM_DEFAULTS
    fast_params: ClassVar[Mapping[str, float]] = FAST_PARAMS

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        # failsafe latches: each fires once per occurrence
        self._dl_lost_for: float | None = None
        """The last data-link heartbeat time the data-link failsafe has fired for."""
        self._gf_breached = False
        self._battery_seen = BatteryState.OK

    # ---------------------------------------------------------------- parameters
    def initial_params(self) -> dict[str, float]:
        v = self.v
        out = {k: float(d) for k, (d, _) in PARAM_DEFAULTS.items()}
        out["MAV_SYS_ID"] = float(v.system_id)
        for name, field_name in AIRFRAME_PARAMS.items():
            out[name] = float(getattr(v.airframe, field_name))
        return out

    def param_changed(self, name: str, value: float) -> None:
        v = self.v
        if name == "MPC_XY_CRUISE":
            v.guidance.cruise = value
        field_name = AIRFRAME_PARAMS.get(name)
        if field_name is not None and value > 0:
            limits: dict[str, Any] = {field_name: value}
            v.airframe = replace(v.airframe, **limits)

    def guidance_params(self) -> GuidanceParams:
        p = self.v.params
        return GuidanceParams(
            cruise_speed=p["MPC_XY_CRUISE"],
            takeoff_speed=p["MPC_TKO_SPEED"],
            land_speed=p["MPC_LAND_SPEED"],
            return_alt=p["RTL_RETURN_ALT"],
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

    # ---------------------------------------------------------------- modes
    def custom_mode(self, mode: Mode) -> int:
        return _CUSTOM_MODES[mode]

    def set_mode(self, base_mode: int, custom_mode: int) -> Result:
        """SET_MODE: the same as DO_SET_MODE with the main and sub mode unpacked."""
        return self._cmd_set_mode(base_mode, (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    # ---------------------------------------------------------------- commands
    def command(self, cmd: int, p: tuple[float, ...], *, is_int: bool) -> Result:
        v = self.v
        if cmd == CMD_COMPONENT_ARM_DISARM:
            return self._cmd_arm(p[0] > 0.5, p[1] == FORCE_MAGIC)
        if cmd == CMD_NAV_TAKEOFF:
            return self._cmd_takeoff(p[6])
        if cmd == CMD_NAV_LAND:
            return self._cmd_mode(Mode.LAND)
        if cmd == CMD_NAV_RETURN_TO_LAUNCH:
            return self._cmd_mode(Mode.RTL)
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
                self._disarm("flight termination")
                return Result.ACCEPTED
            return Result.DENIED
        if cmd == CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            return Result.DENIED if v.armed else Result.UNSUPPORTED
        return Result.UNSUPPORTED

    def _cmd_arm(self, arm: bool, force: bool) -> Result:
        v = self.v
        if arm:
            if v.armed:
                return Result.ACCEPTED
            if not force and (v.deny_arming or not self.armable()):
                why = "arming denied" if v.deny_arming else "preflight checks failed"
                v.say(2, f"Arming denied: {why}")
                return Result.TEMPORARILY_REJECTED
            v.arm()
            v.say(6, "Armed by external command")
            return Result.ACCEPTED
        if not v.armed:
            return Result.ACCEPTED
        if v.in_air and not force:
            v.say(2, "Disarming denied: not landed")
            return Result.TEMPORARILY_REJECTED
        self._disarm("external command")
        return Result.ACCEPTED

    def _cmd_takeoff(self, alt_amsl: float) -> Result:
        v = self.v
        if not v.armed:
            v.say(2, "Takeoff denied: disarmed")
            return Result.TEMPORARILY_REJECTED
        if not v.gps_ok:
            return Result.TEMPORARILY_REJECTED
        if v.mode is Mode.TAKEOFF:
            return Result.ACCEPTED
        rel = alt_amsl - v.home[2] if math.isfinite(alt_amsl) else v.params["MIS_TAKEOFF_ALT"]
        v.guidance.takeoff_alt = max(rel, MIN_TAKEOFF_ALT)
        v.set_mode(Mode.TAKEOFF)
        return Result.ACCEPTED

    def offboard_stream_ok(self) -> bool:
        """True while setpoints arrive above 2 Hz."""
        v = self.v
        return (
            v.t - v.setpoint_last_t < OFFBOARD_STREAM_MAX_GAP
            and v.setpoint_last_t - v.setpoint_prev_t < OFFBOARD_STREAM_MAX_GAP
        )

    def _cmd_mode(self, mode: Mode) -> Result:
        v = self.v
        if mode is v.mode:
            return Result.ACCEPTED
        if mode in (Mode.HOLD, Mode.RTL) and not v.gps_ok:
            return Result.TEMPORARILY_REJECTED
        if mode is Mode.OFFBOARD:
            if not v.gps_ok:
                v.say(2, "Switching to Offboard denied: no local position")
                return Result.TEMPORARILY_REJECTED
            if v.reject_offboard:
                v.say(2, "Switching to Offboard is currently not available")
                return Result.TEMPORARILY_REJECTED
            if not self.offboard_stream_ok():
                v.say(2, "Switching to Offboard is currently not available: no setpoints")
                return Result.TEMPORARILY_REJECTED
        if mode is Mode.TAKEOFF:
            return self._cmd_takeoff(math.nan)
        v.set_mode(mode)
        return Result.ACCEPTED

    def _cmd_set_mode(self, base: int, main: int, sub: int) -> Result:
        if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Result.UNSUPPORTED
        if main == PX4_MAIN_OFFBOARD:
            return self._cmd_mode(Mode.OFFBOARD)
        if main == PX4_MAIN_AUTO:
            if sub in _AUTO_SUBS:
                return self._cmd_mode(_AUTO_SUBS[sub])
            if sub == PX4_SUB_MISSION:
                self.v.say(2, "Mission mode denied: no mission")
            return Result.TEMPORARILY_REJECTED
        if main in PX4_MANUAL_MAINS:
            self.v.say(2, "Mode denied: no RC")
            return Result.TEMPORARILY_REJECTED
        return Result.DENIED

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
        e, n, u = v.home_frame.from_geodetic(lat, lon, alt if has_alt else v.home[2])
        v.set_mode(Mode.HOLD, target=[n, e, -u if has_alt else cur[2]])
        if math.isfinite(p[0]) and p[0] > 0:
            v.guidance.cruise = float(p[0])
        return Result.ACCEPTED

    # ---------------------------------------------------------------- checks
    def armable(self) -> bool:
        """PX4's prearm checks as the mock models them."""
        v = self.v
        return (
            v.healthy
            and v.gps_ok
            and self.battery_state() is not BatteryState.CRITICAL
            and not v.in_air
        )

    def battery_state(self) -> BatteryState:
        level, p = self.v.battery, self.v.params
        if level <= p["BAT_CRIT_THR"]:
            return BatteryState.CRITICAL
        if level <= p["BAT_LOW_THR"]:
            return BatteryState.LOW
        return BatteryState.OK

    def check_failsafes(self) -> None:
        v = self.v
        p = v.params
        if v.mode is Mode.OFFBOARD and v.t - v.setpoint_last_t > p["COM_OF_LOSS_T"]:
            act = OFFBOARD_LOSS_ACTIONS.get(int(p["COM_OBL_RC_ACT"]), "hold")
            self._failsafe(act, "offboard setpoints lost")
        heard = v.datalink_last_t
        if v.armed and v.in_air and heard is not None and heard != self._dl_lost_for:
            dll = int(p["NAV_DLL_ACT"])
            if dll != 0 and v.t - heard > p["COM_DL_LOSS_T"]:
                self._dl_lost_for = heard
                self._failsafe(DATA_LINK_LOSS_ACTIONS.get(dll, "hold"), "data link lost")
        battery = self.battery_state()
        if battery is not self._battery_seen:
            level = v.battery
            if battery is BatteryState.LOW:
                v.say(4, f"Low battery level: {level * 100:.0f}% remaining")
            elif battery is BatteryState.CRITICAL:
                act = LOW_BATTERY_ACTIONS.get(int(p["COM_LOW_BAT_ACT"]), "warn")
                self._failsafe(act, f"critical battery {level * 100:.0f}%")
            self._battery_seen = battery
        if (
            not v.gps_ok
            and v.armed
            and v.in_air
            and v.mode in (Mode.HOLD, Mode.OFFBOARD, Mode.RTL, Mode.TAKEOFF)
        ):
            self._failsafe("land", "no global position")
        if v.armed and v.in_air and int(p["GF_ACTION"]) != 0:
            n, e, _ = v.state.pos
            hmax, vmax = p["GF_MAX_HOR_DIST"], p["GF_MAX_VER_DIST"]
            out = (hmax > 0 and math.hypot(n, e) > hmax) or (vmax > 0 and v.state.height() > vmax)
            if out and not self._gf_breached:
                act = GEOFENCE_ACTIONS.get(int(p["GF_ACTION"]), "warn")
                self._failsafe(act, "geofence breached")
            self._gf_breached = bool(out)

    def after_step(self) -> None:
        v = self.v
        if v.mode is Mode.TAKEOFF and v.in_air and v.guidance.takeoff_reached(v.state):
            v.set_mode(Mode.HOLD, target=v.guidance.takeoff_hold_point(v.state))
        if v.armed and not v.in_air:
            if v.took_off:
                limit = v.params["COM_DISARM_LAND"]
                if limit > 0 and v.t - v.landed_at >= limit:
                    self._disarm("auto disarm on land")
            else:
                limit = v.params["COM_DISARM_PRFLT"]
                if limit > 0 and v.mode is not Mode.TAKEOFF and v.t - v.armed_at >= limit:
                    self._disarm("auto preflight disarming")

    # ---------------------------------------------------------------- actions
    def _disarm(self, reason: str) -> None:
        self.v.disarm()
        self.v.say(6, f"Disarmed by {reason}")

    def _failsafe(self, action: str, why: str) -> None:
        """Run a failsafe: action in {hold, land, rtl, terminate, disarm, warn}."""
        v = self.v
        v.say(2 if action != "warn" else 4, f"Failsafe: {why}, {action}")
        if action == "warn" or not v.armed:
            if action in _ACTION_MODES and v.mode is Mode.OFFBOARD:
                v.set_mode(Mode.HOLD)
            return
        if action in ("terminate", "disarm"):
            self._disarm("failsafe")
            return
        if not v.gps_ok and action in ("hold", "rtl"):
            action = "land"  # no position: descend
        if not v.in_air:
            v.set_mode(Mode.HOLD)
            return
        v.set_mode(_ACTION_MODES[action])
