"""A PX4-flavoured multicopter: flight modes, failsafes and a pure ``step(dt)``.

The vehicle knows nothing about sockets or wall clocks. :mod:`sitl_mock.link` turns MAVLink
into calls on it (:meth:`Vehicle.command`, :meth:`Vehicle.set_position_target`, the parameter
table) and reads its state back into telemetry; the fleet drives :meth:`Vehicle.step` with the
real elapsed time. Tests drive it directly at any speed.

PX4 behaviour reproduced (see DESIGN.md §5):

- ``custom_mode = main << 16 | sub << 24``; OFFBOARD main 6; AUTO main 4 with sub TAKEOFF 2,
  LOITER (HOLD) 3, MISSION 4, RTL 5, LAND 6.
- OFFBOARD is refused (TEMPORARILY_REJECTED, as PX4's commander answers) unless setpoints
  stream above 2 Hz: the last two arrived less than 0.5 s apart and the last one less than
  0.5 s ago. In OFFBOARD, no setpoint for ``COM_OF_LOSS_T`` s triggers ``COM_OBL_RC_ACT``.
- Arming is refused while unhealthy, without GPS, with a critical battery or in the air.
  Auto-disarm ``COM_DISARM_LAND`` s after landing, ``COM_DISARM_PRFLT`` s after arming if it
  never took off.
- Data-link loss (no heartbeat from any other system for ``COM_DL_LOSS_T`` s) triggers
  ``NAV_DLL_ACT``; battery critical triggers ``COM_LOW_BAT_ACT``; GPS loss in the air triggers
  a descent (LAND); a geofence breach (``GF_MAX_HOR_DIST`` / ``GF_MAX_VER_DIST``) triggers
  ``GF_ACTION``.
- Manual modes (POSCTL, ALTCTL, MANUAL, STABILIZED, ACRO) need an RC, which the mock has not:
  they are refused. MISSION is refused (no mission is ever uploaded).

Where the mock is simpler than PX4, on purpose:

- COM_OBL_RC_ACT 0-2 (position, altitude, manual) need an RC; without one the mock holds.
- One position loop (:data:`POS_GAIN`, a √(2·A·d) braking profile) instead of PX4's cascaded
  MPC_* controllers; HOLD and LAND brake to the stopping point, as PX4's loiter does.
- Landing is detected at touchdown (PX4's land detector takes about a second more); the
  estimator is perfect apart from the optional seeded noise; GPS loss means no position at all.
- Home is where the vehicle was spawned and does not move when arming.
"""

from __future__ import annotations

import enum
import math
import random
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from sitl_mock import dynamics
from sitl_mock.dynamics import AirframeParams, PointMass
from sitl_mock.geo import EnuFrame

__all__ = [
    "PARAM_DEFAULTS",
    "LandedState",
    "Mode",
    "Result",
    "Vehicle",
    "VehicleConfig",
    "VehicleSnapshot",
]

# MAV_RESULT values.
ACCEPTED = 0
TEMPORARILY_REJECTED = 1
DENIED = 2
UNSUPPORTED = 3
FAILED = 4

# MAV_CMD values the vehicle itself handles (the link handles the message-protocol ones).
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_SET_MODE = 176
CMD_DO_CHANGE_SPEED = 178
CMD_DO_FLIGHTTERMINATION = 185
CMD_DO_REPOSITION = 192
CMD_PREFLIGHT_REBOOT_SHUTDOWN = 246
CMD_COMPONENT_ARM_DISARM = 400
FORCE_MAGIC = 21196.0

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

#: Setpoints must arrive at intervals below this (s), i.e. above 2 Hz, for OFFBOARD.
OFFBOARD_STREAM_MAX_GAP = 0.5
#: Height (m) above which an armed vehicle counts as airborne.
TAKEOFF_DETECT_HEIGHT = 0.1
#: Takeoff ends within this many metres of the takeoff altitude.
TAKEOFF_DONE_TOL = 0.1
#: Gain (1/s) of the position loop near its target, and the share of the acceleration limit
#: used to brake toward a position. Not PX4's cascaded MPC_*_P gains: a point mass with one
#: velocity lag needs a single loop, tuned to arrive without overshoot.
POS_GAIN = 2.0
BRAKE_SHARE = 0.5
#: Battery levels the low/critical faults force (below BAT_LOW_THR / BAT_CRIT_THR).
BATTERY_LOW_LEVEL = 0.12
BATTERY_CRITICAL_LEVEL = 0.06

#: A HOLD entered while descending never targets below this height (m).
MIN_HOLD_HEIGHT = 0.5
#: How many recent statustexts a vehicle remembers for snapshots.
HISTORY_LEN = 200

# MAV_TYPE_* for PARAM_VALUE.
PARAM_INT32 = 6
PARAM_REAL32 = 9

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
_AIRFRAME_PARAMS = {
    "MPC_XY_VEL_MAX": "max_speed_xy",
    "MPC_Z_VEL_MAX_UP": "max_climb",
    "MPC_Z_VEL_MAX_DN": "max_descent",
    "MPC_ACC_HOR_MAX": "max_accel",
}


class Result(enum.IntEnum):
    """MAV_RESULT, as COMMAND_ACK carries it."""

    ACCEPTED = ACCEPTED
    TEMPORARILY_REJECTED = TEMPORARILY_REJECTED
    DENIED = DENIED
    UNSUPPORTED = UNSUPPORTED
    FAILED = FAILED


class Mode(enum.Enum):
    """The PX4 modes the mock flies, valued (main, sub)."""

    HOLD = (PX4_MAIN_AUTO, PX4_SUB_LOITER)
    TAKEOFF = (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF)
    LAND = (PX4_MAIN_AUTO, PX4_SUB_LAND)
    RTL = (PX4_MAIN_AUTO, PX4_SUB_RTL)
    OFFBOARD = (PX4_MAIN_OFFBOARD, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True)
class VehicleConfig:
    """How a mock vehicle behaves; ``params`` overrides PX4 parameter defaults."""

    airframe: AirframeParams = field(default_factory=AirframeParams)
    params: Mapping[str, float] = field(default_factory=dict)
    ready_delay: float = 1.0
    """Seconds from boot until the estimator reports healthy (PX4 SITL: several seconds)."""
    battery_endurance: float = 1200.0
    """Seconds of armed time from full to empty."""
    position_noise: float = 0.0
    """Standard deviation (m) of the noise on reported positions."""
    seed: int = 0

    @classmethod
    def fast(cls, **params: float) -> VehicleConfig:
        """A sped-up vehicle for tests: quick climbs, descents and auto-disarm."""
        p: dict[str, float] = {
            "MPC_TKO_SPEED": 5.0,
            "MPC_LAND_SPEED": 5.0,
            "COM_DISARM_LAND": 0.5,
            "MIS_TAKEOFF_ALT": 5.0,
        }
        p.update(params)
        return cls(
            airframe=AirframeParams(tau=0.2, max_accel=10.0, max_climb=6.0, max_descent=6.0),
            params=p,
            ready_delay=0.2,
        )


@dataclass(frozen=True)
class VehicleSnapshot:
    """A consistent copy of a vehicle's state, safe to read from another thread."""

    system_id: int
    time: float
    mode: Mode
    armed: bool
    landed_state: LandedState
    in_air: bool
    position_ned: tuple[float, float, float]
    velocity_ned: tuple[float, float, float]
    yaw: float
    world_enu: tuple[float, float, float]
    home: tuple[float, float, float]
    battery: float
    healthy: bool
    gps_ok: bool
    flight_time: float
    distance: float
    params: Mapping[str, float]
    statustexts: tuple[str, ...]


def _finite(x: float) -> bool:
    return math.isfinite(x)


class Vehicle:
    """One simulated PX4 multicopter.

    Parameters
    ----------
    system_id : MAVLink system id.
    home : geodetic home (lat°, lon°, alt m AMSL); local NED is relative to it.
    home_enu : the home's ENU position in the fleet's world frame (for the referee).
    config : behaviour knobs.
    """

    def __init__(
        self,
        system_id: int,
        home: tuple[float, float, float],
        home_enu: tuple[float, float, float] = (0.0, 0.0, 0.0),
        config: VehicleConfig | None = None,
    ) -> None:
        self.system_id = system_id
        self.config = config or VehicleConfig()
        self.airframe = self.config.airframe
        self.home = home
        self.home_frame = EnuFrame(*home)
        self.home_enu = home_enu
        self.param_types: dict[str, int] = {k: t for k, (_, t) in PARAM_DEFAULTS.items()}
        self.params: dict[str, float] = {k: float(v) for k, (v, _) in PARAM_DEFAULTS.items()}
        self.params["MAV_SYS_ID"] = float(system_id)
        af = self.airframe
        for name, value in (
            ("MPC_XY_VEL_MAX", af.max_speed_xy),
            ("MPC_Z_VEL_MAX_UP", af.max_climb),
            ("MPC_Z_VEL_MAX_DN", af.max_descent),
            ("MPC_ACC_HOR_MAX", af.max_accel),
        ):
            self.params[name] = float(value)
        for name, value in self.config.params.items():
            self.set_param(name, value)
        self._rng = random.Random(self.config.seed * 1000003 + system_id)
        self._noise = (0.0, 0.0, 0.0)
        self.state = PointMass()
        self.t = 0.0
        self.mode = Mode.HOLD
        self.armed = False
        self.in_air = False
        self._took_off = False
        self._armed_at = 0.0
        self._landed_at = 0.0
        self._armed_time = 0.0
        self.flight_time = 0.0
        self.distance = 0.0
        # mode targets
        self._hold_target = [0.0, 0.0, 0.0]
        self._takeoff_alt = 0.0
        self._rtl_phase = "climb"
        self._rtl_alt = 0.0
        self._cruise = self.params["MPC_XY_CRUISE"]
        # offboard setpoint: per-axis position / velocity / acceleration, or None
        self._sp_pos: list[float | None] = [None, None, None]
        self._sp_vel: list[float | None] = [None, None, None]
        self._sp_acc: list[float | None] = [None, None, None]
        self._sp_yaw: float | None = None
        self._sp_yaw_rate: float | None = None
        self._sp_prev_t = -math.inf
        self._sp_last_t = -math.inf
        # failsafe inputs (faults write these)
        self.gps_ok = True
        self.never_healthy = False
        self.deny_arming = False
        self.reject_offboard = False
        self.battery_fault: str | None = None  # None | "low" | "critical"
        self._gcs_last_t: float | None = None
        self._dl_lost = False
        self._gf_breached = False
        self._bat_level_seen = "ok"
        self.statustexts: list[tuple[int, str]] = []
        """(MAV_SEVERITY, text) waiting for the link to send."""
        self.history: deque[str] = deque(maxlen=HISTORY_LEN)
        """Every statustext, for assertions."""

    # ---------------------------------------------------------------- parameters
    def set_param(self, name: str, value: float) -> bool:
        """Set a known parameter (ints are rounded); False for an unknown name."""
        if name not in self.param_types:
            return False
        if self.param_types[name] == PARAM_INT32:
            value = float(round(value))
        self.params[name] = float(value)
        if name == "MPC_XY_CRUISE":
            self._cruise = float(value)
        field_name = _AIRFRAME_PARAMS.get(name)
        if field_name is not None and value > 0:
            limits: dict[str, Any] = {field_name: float(value)}
            self.airframe = replace(self.airframe, **limits)
        return True

    # ---------------------------------------------------------------- queries
    @property
    def healthy(self) -> bool:
        return self.t >= self.config.ready_delay and not self.never_healthy

    @property
    def battery(self) -> float:
        """Remaining charge, 0..1."""
        level = max(0.0, 1.0 - self._armed_time / max(self.config.battery_endurance, 1e-9))
        if self.battery_fault == "low":
            level = min(level, BATTERY_LOW_LEVEL)
        elif self.battery_fault == "critical":
            level = min(level, BATTERY_CRITICAL_LEVEL)
        return level

    def battery_critical(self) -> bool:
        return self.battery <= self.params["BAT_CRIT_THR"]

    def armable(self) -> bool:
        """PX4's prearm checks as the mock models them."""
        return self.healthy and self.gps_ok and not self.battery_critical() and not self.in_air

    @property
    def custom_mode(self) -> int:
        return self.mode.custom_mode

    @property
    def landed_state(self) -> LandedState:
        if not self.in_air:
            if self.armed and self.mode is Mode.TAKEOFF:
                return LandedState.TAKEOFF
            return LandedState.ON_GROUND
        if self.mode is Mode.TAKEOFF:
            return LandedState.TAKEOFF
        if self.mode is Mode.LAND or (self.mode is Mode.RTL and self._rtl_phase == "land"):
            return LandedState.LANDING
        return LandedState.IN_AIR

    def offboard_stream_ok(self) -> bool:
        """True while setpoints arrive above 2 Hz."""
        return (
            self.t - self._sp_last_t < OFFBOARD_STREAM_MAX_GAP
            and self._sp_last_t - self._sp_prev_t < OFFBOARD_STREAM_MAX_GAP
        )

    def world_enu(self) -> tuple[float, float, float]:
        """True position in the fleet's ENU world frame (metres)."""
        n, e, d = self.state.pos
        h = self.home_enu
        return (h[0] + e, h[1] + n, h[2] - d)

    def reported_position(self) -> tuple[float, float, float]:
        """Local NED position as the estimator reports it (with noise, if configured)."""
        n, e, d = self.state.pos
        w = self._noise
        return (n + w[0], e + w[1], d + w[2])

    def geodetic(self, ned: tuple[float, float, float]) -> tuple[float, float, float]:
        """Local NED (relative to home) to (lat°, lon°, alt m)."""
        return self.home_frame.to_geodetic(ned[1], ned[0], -ned[2])

    def snapshot(self) -> VehicleSnapshot:
        s = self.state
        return VehicleSnapshot(
            system_id=self.system_id,
            time=self.t,
            mode=self.mode,
            armed=self.armed,
            landed_state=self.landed_state,
            in_air=self.in_air,
            position_ned=(s.pos[0], s.pos[1], s.pos[2]),
            velocity_ned=(s.vel[0], s.vel[1], s.vel[2]),
            yaw=s.yaw,
            world_enu=self.world_enu(),
            home=self.home,
            battery=self.battery,
            healthy=self.healthy,
            gps_ok=self.gps_ok,
            flight_time=self.flight_time,
            distance=self.distance,
            params=dict(self.params),
            statustexts=tuple(self.history),
        )

    # ---------------------------------------------------------------- events
    def say(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (MAV_SEVERITY: 2 critical, 4 warning, 6 info)."""
        self.statustexts.append((severity, text))
        self.history.append(text)

    def _set_mode(self, mode: Mode) -> None:
        if mode is self.mode:
            return
        self.mode = mode
        p = self.state.pos
        if mode is Mode.HOLD or mode is Mode.LAND:
            self._hold_target = self.stopping_point()
        elif mode is Mode.RTL:
            self._rtl_phase = "climb"
            self._rtl_alt = max(self.params["RTL_RETURN_ALT"], self.state.height())
            self._hold_target = [p[0], p[1], p[2]]
        elif mode is Mode.TAKEOFF:
            self._hold_target = [p[0], p[1], p[2]]

    def stopping_point(self) -> list[float]:
        """Where braking from the current velocity ends (PX4 holds there, not where the
        switch happened): the velocity lag plus v²/2A on the braking profile."""
        p, v = self.state.pos, self.state.vel
        if not self.in_air:
            return [p[0], p[1], p[2]]
        a = BRAKE_SHARE * self.airframe.max_accel
        tau = self.airframe.tau
        out = [p[i] + v[i] * tau + v[i] * abs(v[i]) / (2.0 * a) for i in range(3)]
        out[2] = min(out[2], self.state.ground_down - MIN_HOLD_HEIGHT)  # hold, not land
        return out

    def _arm(self) -> None:
        self.armed = True
        self._armed_at = self.t
        self._took_off = False
        self.say(6, "Armed by external command")

    def _disarm(self, reason: str) -> None:
        self.armed = False
        self.say(6, f"Disarmed by {reason}")

    def _failsafe(self, action: str, why: str) -> None:
        """Run a failsafe: action in {hold, land, rtl, terminate, disarm, warn}."""
        self.say(2 if action != "warn" else 4, f"Failsafe: {why}, {action}")
        if action == "warn" or not self.armed:
            if action in ("hold", "land", "rtl") and self.mode is Mode.OFFBOARD:
                self._set_mode(Mode.HOLD)
            return
        if action in ("terminate", "disarm"):
            self._disarm("failsafe")
            return
        if not self.gps_ok and action in ("hold", "rtl"):
            action = "land"  # no position: descend
        if not self.in_air and action in ("hold", "land", "rtl"):
            self._set_mode(Mode.HOLD)
            return
        self._set_mode({"hold": Mode.HOLD, "land": Mode.LAND, "rtl": Mode.RTL}[action])

    # ---------------------------------------------------------------- inputs
    def note_heartbeat_from_other(self) -> None:
        """A heartbeat from another system (the data link) arrived."""
        self._gcs_last_t = self.t
        self._dl_lost = False

    def set_position_target(
        self,
        frame: int,
        type_mask: int,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
        acc: tuple[float, float, float],
        yaw: float,
        yaw_rate: float,
    ) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED; False (and nothing stored) for an unsupported frame.

        Frames: LOCAL_NED 1, LOCAL_OFFSET_NED 7, BODY_NED 8, BODY_OFFSET_NED 9. BODY frames
        rotate x/y by the current heading; OFFSET frames make positions relative to the
        current position; both are applied on arrival, as PX4 does.
        """
        if frame not in (1, 7, 8, 9):
            return False
        body = frame in (8, 9)
        offset = frame in (7, 8, 9)
        c, s = math.cos(self.state.yaw), math.sin(self.state.yaw)

        def pick(vals: tuple[float, float, float], bit: int) -> list[float | None]:
            out: list[float | None] = []
            for i in range(3):
                v = vals[i]
                out.append(None if (type_mask & (bit << i)) or not _finite(v) else float(v))
            return out

        p = pick(pos, 1)
        v = pick(vel, 8)
        a = pick(acc, 64)
        if body:
            for vec in (p, v, a):
                if vec[0] is not None or vec[1] is not None:
                    x = vec[0] or 0.0
                    y = vec[1] or 0.0
                    vec[0], vec[1] = c * x - s * y, s * x + c * y
        if offset:
            cur = self.state.pos
            p = [None if p[i] is None else cur[i] + p[i] for i in range(3)]  # type: ignore[operator]
        self._sp_pos, self._sp_vel, self._sp_acc = p, v, a
        self._sp_yaw = None if (type_mask & 1024) or not _finite(yaw) else float(yaw)
        self._sp_yaw_rate = None if (type_mask & 2048) or not _finite(yaw_rate) else float(yaw_rate)
        self._sp_prev_t, self._sp_last_t = self._sp_last_t, self.t
        return True

    def command(self, cmd: int, p: tuple[float, ...], *, is_int: bool = False) -> Result:
        """Execute a MAV_CMD with params ``p`` (7 values; COMMAND_INT x/y as given)."""
        if cmd == CMD_COMPONENT_ARM_DISARM:
            return self._cmd_arm(p[0] > 0.5, p[1] == FORCE_MAGIC)
        if cmd == CMD_NAV_TAKEOFF:
            return self._cmd_takeoff(p[6])
        if cmd == CMD_NAV_LAND:
            return self._cmd_mode(Mode.LAND)
        if cmd == CMD_NAV_RETURN_TO_LAUNCH:
            return self._cmd_mode(Mode.RTL)
        if cmd == CMD_DO_SET_MODE:
            return self._cmd_set_mode(int(p[0]), int(p[1]), int(p[2]))
        if cmd == CMD_DO_CHANGE_SPEED:
            if _finite(p[1]) and p[1] > 0:
                self._cruise = float(p[1])
            return Result.ACCEPTED
        if cmd == CMD_DO_REPOSITION:
            return self._cmd_reposition(p, is_int)
        if cmd == CMD_DO_FLIGHTTERMINATION:
            if p[0] > 0.5 and self.armed:
                self._disarm("flight termination")
                return Result.ACCEPTED
            return Result.DENIED
        if cmd == CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            return Result.DENIED if self.armed else Result.UNSUPPORTED
        return Result.UNSUPPORTED

    def _cmd_arm(self, arm: bool, force: bool) -> Result:
        if arm:
            if self.armed:
                return Result.ACCEPTED
            if not force and (self.deny_arming or not self.armable()):
                why = "arming denied" if self.deny_arming else "preflight checks failed"
                self.say(2, f"Arming denied: {why}")
                return Result.TEMPORARILY_REJECTED
            self._arm()
            return Result.ACCEPTED
        if not self.armed:
            return Result.ACCEPTED
        if self.in_air and not force:
            self.say(2, "Disarming denied: not landed")
            return Result.TEMPORARILY_REJECTED
        self._disarm("external command")
        return Result.ACCEPTED

    def _cmd_takeoff(self, alt_amsl: float) -> Result:
        if not self.armed:
            self.say(2, "Takeoff denied: disarmed")
            return Result.TEMPORARILY_REJECTED
        if not self.gps_ok:
            return Result.TEMPORARILY_REJECTED
        if self.mode is Mode.TAKEOFF:
            return Result.ACCEPTED
        rel = alt_amsl - self.home[2] if _finite(alt_amsl) else self.params["MIS_TAKEOFF_ALT"]
        self._takeoff_alt = max(rel, 0.5)
        self._set_mode(Mode.TAKEOFF)
        return Result.ACCEPTED

    def _cmd_mode(self, mode: Mode) -> Result:
        if mode is self.mode:
            return Result.ACCEPTED
        if mode in (Mode.HOLD, Mode.RTL) and not self.gps_ok:
            return Result.TEMPORARILY_REJECTED
        if mode is Mode.OFFBOARD:
            if not self.gps_ok:
                self.say(2, "Switching to Offboard denied: no local position")
                return Result.TEMPORARILY_REJECTED
            if self.reject_offboard:
                self.say(2, "Switching to Offboard is currently not available")
                return Result.TEMPORARILY_REJECTED
            if not self.offboard_stream_ok():
                self.say(2, "Switching to Offboard is currently not available: no setpoints")
                return Result.TEMPORARILY_REJECTED
        if mode is Mode.TAKEOFF:
            return self._cmd_takeoff(math.nan)
        self._set_mode(mode)
        return Result.ACCEPTED

    def _cmd_set_mode(self, base: int, main: int, sub: int) -> Result:
        if not base & 1:  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            return Result.UNSUPPORTED
        if main == PX4_MAIN_OFFBOARD:
            return self._cmd_mode(Mode.OFFBOARD)
        if main == PX4_MAIN_AUTO:
            table = {
                PX4_SUB_LOITER: Mode.HOLD,
                PX4_SUB_TAKEOFF: Mode.TAKEOFF,
                PX4_SUB_LAND: Mode.LAND,
                PX4_SUB_RTL: Mode.RTL,
            }
            if sub in table:
                return self._cmd_mode(table[sub])
            if sub == PX4_SUB_MISSION:
                self.say(2, "Mission mode denied: no mission")
            return Result.TEMPORARILY_REJECTED
        if main in (
            PX4_MAIN_MANUAL,
            PX4_MAIN_ALTCTL,
            PX4_MAIN_POSCTL,
            PX4_MAIN_ACRO,
            PX4_MAIN_STABILIZED,
        ):
            self.say(2, "Mode denied: no RC")
            return Result.TEMPORARILY_REJECTED
        return Result.DENIED

    def _cmd_reposition(self, p: tuple[float, ...], is_int: bool) -> Result:
        if not (self.armed and self.in_air and self.gps_ok):
            return Result.TEMPORARILY_REJECTED
        lat, lon, alt = p[4], p[5], p[6]
        if is_int:
            lat, lon = lat * 1e-7, lon * 1e-7
        if not (_finite(lat) and _finite(lon)):
            return Result.DENIED
        cur = self.state.pos
        e, n, u = self.home_frame.from_geodetic(lat, lon, alt if _finite(alt) else self.home[2])
        self._set_mode(Mode.HOLD)
        self._hold_target = [n, e, -u if _finite(alt) else cur[2]]
        if _finite(p[0]) and p[0] > 0:
            self._cruise = float(p[0])
        return Result.ACCEPTED

    # ---------------------------------------------------------------- the step
    def _toward(self, target: list[float], speed_xy: float, speed_z: float) -> list[float]:
        """Velocity command toward ``target``: cruise, brake on a √(2·A·d) profile, then a
        proportional finish (gain :data:`POS_GAIN`); horizontal and vertical separately."""
        pos = self.state.pos
        brake = 2.0 * BRAKE_SHARE * self.airframe.max_accel
        dx, dy, dz = target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]
        h = math.hypot(dx, dy)
        vx = vy = 0.0
        if h > 0.0:
            sh = min(speed_xy, math.sqrt(brake * h), POS_GAIN * h)
            vx, vy = dx / h * sh, dy / h * sh
        az = abs(dz)
        vz = math.copysign(min(speed_z, math.sqrt(brake * az), POS_GAIN * az), dz)
        return [vx, vy, vz]

    def _offboard_cmd(self) -> list[float]:
        pos, vel = self.state.pos, self.state.vel
        tau = self.airframe.tau
        out = [0.0, 0.0, 0.0]
        for i in range(3):
            sp_p, sp_v, sp_a = self._sp_pos[i], self._sp_vel[i], self._sp_acc[i]
            c = 0.0
            if sp_v is not None:
                c += sp_v
            if sp_p is not None:
                c += POS_GAIN * (sp_p - pos[i])
            if sp_p is None and sp_v is None and sp_a is not None:
                c = vel[i] + sp_a * tau
            out[i] = c
        return out

    def _check_failsafes(self) -> None:
        p = self.params
        if self.mode is Mode.OFFBOARD and self.t - self._sp_last_t > p["COM_OF_LOSS_T"]:
            act = {3: "rtl", 4: "land", 6: "terminate", 7: "disarm"}.get(
                int(p["COM_OBL_RC_ACT"]), "hold"
            )
            self._failsafe(act, "offboard setpoints lost")
        if (
            self.armed
            and self.in_air
            and not self._dl_lost
            and self._gcs_last_t is not None
            and int(p["NAV_DLL_ACT"]) != 0
            and self.t - self._gcs_last_t > p["COM_DL_LOSS_T"]
        ):
            self._dl_lost = True
            act = {1: "hold", 2: "rtl", 3: "land", 5: "terminate", 6: "disarm"}.get(
                int(p["NAV_DLL_ACT"]), "hold"
            )
            self._failsafe(act, "data link lost")
        level = self.battery
        state = (
            "critical"
            if level <= p["BAT_CRIT_THR"]
            else "low"
            if level <= p["BAT_LOW_THR"]
            else "ok"
        )
        if state != self._bat_level_seen:
            if state == "low":
                self.say(4, f"Low battery level: {level * 100:.0f}% remaining")
            elif state == "critical":
                act = {2: "land", 3: "rtl"}.get(int(p["COM_LOW_BAT_ACT"]), "warn")
                self._failsafe(act, f"critical battery {level * 100:.0f}%")
            self._bat_level_seen = state
        if (
            not self.gps_ok
            and self.armed
            and self.in_air
            and self.mode in (Mode.HOLD, Mode.OFFBOARD, Mode.RTL, Mode.TAKEOFF)
        ):
            self._failsafe("land", "no global position")
        if self.armed and self.in_air and int(p["GF_ACTION"]) != 0:
            n, e, _ = self.state.pos
            hmax, vmax = p["GF_MAX_HOR_DIST"], p["GF_MAX_VER_DIST"]
            out = (hmax > 0 and math.hypot(n, e) > hmax) or (
                vmax > 0 and self.state.height() > vmax
            )
            if out and not self._gf_breached:
                act = {2: "hold", 3: "rtl", 4: "terminate", 5: "land"}.get(
                    int(p["GF_ACTION"]), "warn"
                )
                self._failsafe(act, "geofence breached")
            self._gf_breached = bool(out)

    def _mode_cmd(self) -> tuple[list[float] | None, float | None, float | None]:
        """(velocity command, yaw, yaw rate) for the current mode."""
        if not self.armed:
            return None, None, None
        p = self.params
        af = self.airframe
        pos = self.state.pos
        mode = self.mode
        if mode is Mode.OFFBOARD:
            return self._offboard_cmd(), self._sp_yaw, self._sp_yaw_rate
        if not self.in_air and mode is not Mode.TAKEOFF:
            return [0.0, 0.0, 0.0], None, None  # armed on the ground: idle
        if mode is Mode.HOLD:
            return self._toward(self._hold_target, self._cruise, af.max_climb), None, None
        if mode is Mode.TAKEOFF:
            tgt = [self._hold_target[0], self._hold_target[1], -self._takeoff_alt]
            v = self._toward(tgt, self._cruise, p["MPC_TKO_SPEED"])
            v[2] = min(v[2], -0.3) if pos[2] > tgt[2] + TAKEOFF_DONE_TOL else v[2]
            return v, None, None
        if mode is Mode.LAND:
            v = self._toward(self._hold_target, self._cruise, af.max_descent)
            v[2] = p["MPC_LAND_SPEED"]
            return v, None, None
        # RTL
        if self._rtl_phase == "climb":
            tgt = [self._hold_target[0], self._hold_target[1], -self._rtl_alt]
            if abs(pos[2] - tgt[2]) < 0.3:
                self._rtl_phase = "return"
            return self._toward(tgt, self._cruise, af.max_climb), None, None
        if self._rtl_phase == "return":
            tgt = [0.0, 0.0, -self._rtl_alt]
            if math.hypot(pos[0], pos[1]) < 0.3:
                self._rtl_phase = "land"
            return self._toward(tgt, self._cruise, af.max_climb), None, None
        v = self._toward([0.0, 0.0, pos[2]], self._cruise, af.max_descent)
        v[2] = p["MPC_LAND_SPEED"]
        return v, None, None

    def step(self, dt: float) -> None:
        """Advance the vehicle by ``dt`` seconds of simulated time."""
        if dt <= 0.0:
            return
        self.t += dt
        sigma = self.config.position_noise
        if sigma > 0.0:  # one estimate per step: every position message agrees
            g = self._rng.gauss
            self._noise = (g(0.0, sigma), g(0.0, sigma), g(0.0, sigma))
        self._check_failsafes()
        vel_cmd, yaw_cmd, yaw_rate_cmd = self._mode_cmd()
        s = self.state
        n0, e0, d0 = s.pos
        dynamics.step(
            s,
            self.airframe,
            None if vel_cmd is None else (vel_cmd[0], vel_cmd[1], vel_cmd[2]),
            yaw_cmd,
            yaw_rate_cmd,
            dt,
        )
        if self.armed:
            self._armed_time += dt
        h = s.height()
        if not self.in_air:
            if self.armed and h > TAKEOFF_DETECT_HEIGHT:
                self.in_air = True
                self._took_off = True
        elif s.on_ground() and (vel_cmd is None or vel_cmd[2] >= 0.0):
            self.in_air = False
            self._landed_at = self.t
            s.vel[0] = s.vel[1] = s.vel[2] = 0.0
            self.say(6, "Landing detected")
        if self.in_air:
            self.flight_time += dt
            self.distance += math.sqrt(
                (s.pos[0] - n0) ** 2 + (s.pos[1] - e0) ** 2 + (s.pos[2] - d0) ** 2
            )
        # mode completion
        if (
            self.mode is Mode.TAKEOFF
            and self.in_air
            and s.pos[2] <= -self._takeoff_alt + TAKEOFF_DONE_TOL
        ):
            # hold at the takeoff altitude (not short of it), or where it is if above
            z = min(s.pos[2], -self._takeoff_alt)
            target = [self._hold_target[0], self._hold_target[1], z]
            self._set_mode(Mode.HOLD)
            self._hold_target = target  # hold at the takeoff altitude, not short of it
        # auto-disarm
        if self.armed and not self.in_air:
            if self._took_off:
                limit = self.params["COM_DISARM_LAND"]
                if limit > 0 and self.t - self._landed_at >= limit:
                    self._disarm("auto disarm on land")
            else:
                limit = self.params["COM_DISARM_PRFLT"]
                if limit > 0 and self.mode is not Mode.TAKEOFF and self.t - self._armed_at >= limit:
                    self._disarm("auto preflight disarming")
