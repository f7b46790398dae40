"""One simulated multicopter: its state, and a pure ``step(dt)`` that composes its firmware's
rules with its guidance.

The vehicle knows nothing about sockets or wall clocks. :mod:`sitl_mock.link` turns MAVLink
into calls on it (commands and modes go to :attr:`Vehicle.autopilot`, setpoints to
:meth:`Vehicle.set_position_target`, parameters to :meth:`Vehicle.set_param`) and reads its
state back into telemetry; the fleet drives :meth:`Vehicle.step` with the real elapsed time.
Tests drive it directly at any speed.

Each step: the flavour's failsafes (:meth:`~sitl_mock.autopilot.Autopilot.check_failsafes`),
the current mode's velocity command (:class:`~sitl_mock.guidance.Guidance`), the point-mass
dynamics, the land detector, then the flavour's mode completions and auto-disarm
(:meth:`~sitl_mock.autopilot.Autopilot.after_step`). Which flavour is chosen per vehicle by
:attr:`VehicleConfig.autopilot` (PX4 by default, :mod:`sitl_mock.px4`).

Where the mock is simpler than a real vehicle, on purpose: the estimator is perfect apart
from the optional seeded noise; GPS loss means no position at all; the battery drains
linearly with armed time.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from sitl_mock import dynamics
from sitl_mock.autopilot import PARAM_INT32, Autopilot, BatteryState, LandedState, Mode, Result
from sitl_mock.dynamics import AirframeParams, PointMass
from sitl_mock.geo import EnuFrame
from sitl_mock.guidance import Guidance, Setpoint
from sitl_mock.px4 import PX4

__all__ = [
    "LandedState",
    "Mode",
    "Result",
    "Vehicle",
    "VehicleConfig",
    "VehicleSnapshot",
]

#: Height (m) above which an armed vehicle counts as airborne.
TAKEOFF_DETECT_HEIGHT = 0.1
#: Battery levels the low/critical faults force (below PX4's BAT_LOW_THR / BAT_CRIT_THR).
BATTERY_LOW_LEVEL = 0.12
BATTERY_CRITICAL_LEVEL = 0.06
#: Guards the battery's drain rate against a zero endurance.
MIN_ENDURANCE = 1e-9
#: How many recent statustexts a vehicle remembers for snapshots.
HISTORY_LEN = 200
#: The range of an int32 parameter.
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


@dataclass(frozen=True)
class VehicleConfig:
    """How a mock vehicle behaves; ``params`` overrides the flavour's parameter defaults."""

    airframe: AirframeParams = field(default_factory=AirframeParams)
    params: Mapping[str, float] = field(default_factory=dict)
    ready_delay: float = 1.0
    """Seconds from boot until the estimator reports healthy (PX4 SITL: several seconds)."""
    battery_endurance: float = 1200.0
    """Seconds of armed time from full to empty."""
    position_noise: float = 0.0
    """Standard deviation (m) of the noise on reported positions."""
    seed: int = 0
    autopilot: type[Autopilot] = PX4
    """The firmware whose rules the vehicle follows."""

    @classmethod
    def fast(cls, **params: float) -> VehicleConfig:
        """A sped-up PX4 vehicle for tests: quick climbs, descents and auto-disarm; ``params``
        override PX4 parameters. (Another flavour: :meth:`fast_for`.)"""
        return cls.fast_for(PX4, **params)

    @classmethod
    def fast_for(cls, autopilot: type[Autopilot], /, **params: float) -> VehicleConfig:
        """:meth:`fast` for ``autopilot``: the sped-up airframe with the flavour's own
        :attr:`~sitl_mock.autopilot.Autopilot.fast_params`, then ``params``."""
        return cls(
            airframe=AirframeParams(tau=0.2, max_accel=10.0, max_climb=6.0, max_descent=6.0),
            params={**autopilot.fast_params, **params},
            ready_delay=0.2,
            autopilot=autopilot,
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


class Vehicle:
    """One simulated multicopter.

    Parameters
    ----------
    system_id : MAVLink system id.
    home : geodetic home (lat°, lon°, alt m AMSL); local NED is relative to it.
    home_enu : the home's ENU position in the fleet's world frame (for the referee).
    config : behaviour knobs, and the firmware flavour.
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
        self._rng = random.Random(self.config.seed * 1000003 + system_id)
        self._noise = (0.0, 0.0, 0.0)
        self.state = PointMass()
        self.t = 0.0
        self.mode = Mode.HOLD
        self.armed = False
        self.in_air = False
        self.took_off = False
        """Whether the vehicle has left the ground since it was armed."""
        self.armed_at = 0.0
        self.landed_at = 0.0
        self._armed_time = 0.0
        self.flight_time = 0.0
        self.distance = 0.0
        # inputs: when the last two setpoints and the last data-link heartbeat arrived
        self.setpoint_prev_t = -math.inf
        self.setpoint_last_t = -math.inf
        self.datalink_last_t: float | None = None
        """When a heartbeat from another system last arrived (None: never)."""
        # failsafe inputs (faults write these)
        self.gps_ok = True
        self.never_healthy = False
        self.deny_arming = False
        self.reject_offboard = False
        self.battery_fault: str | None = None  # None | "low" | "critical"
        self.statustexts: list[tuple[int, str]] = []
        """(MAV_SEVERITY, text) waiting for the link to send."""
        self.history: deque[str] = deque(maxlen=HISTORY_LEN)
        """Every statustext, for assertions."""
        # the firmware, its parameters, and the guidance they set
        self.autopilot: Autopilot = self.config.autopilot(self)
        self.param_types: dict[str, int] = {
            k: t for k, (_, t) in self.autopilot.param_defaults.items()
        }
        self.params: dict[str, float] = self.autopilot.initial_params()
        self.guidance = Guidance(self.autopilot.guidance_params())
        for name, value in self.config.params.items():
            self.set_param(name, value)

    # ---------------------------------------------------------------- parameters
    def set_param(self, name: str, value: float) -> bool:
        """Set a known parameter (int32s are rounded and saturated); False for an unknown
        name."""
        ptype = self.param_types.get(name)
        if ptype is None:
            return False
        if ptype == PARAM_INT32:
            stored = float(min(max(round(value), INT32_MIN), INT32_MAX))
        else:
            stored = float(value)
        self.params[name] = stored
        self.autopilot.param_changed(name, stored)
        self.guidance.params = self.autopilot.guidance_params()
        return True

    # ---------------------------------------------------------------- queries
    @property
    def healthy(self) -> bool:
        return self.t >= self.config.ready_delay and not self.never_healthy

    @property
    def battery(self) -> float:
        """Remaining charge, 0..1."""
        level = max(0.0, 1.0 - self._armed_time / max(self.config.battery_endurance, MIN_ENDURANCE))
        if self.battery_fault == "low":
            level = min(level, BATTERY_LOW_LEVEL)
        elif self.battery_fault == "critical":
            level = min(level, BATTERY_CRITICAL_LEVEL)
        return level

    def battery_critical(self) -> bool:
        return self.autopilot.battery_state() is BatteryState.CRITICAL

    def armable(self) -> bool:
        """The flavour's prearm checks."""
        return self.autopilot.armable()

    @property
    def custom_mode(self) -> int:
        return self.autopilot.custom_mode(self.mode)

    @property
    def landed_state(self) -> LandedState:
        if not self.in_air:
            if self.armed and self.mode is Mode.TAKEOFF:
                return LandedState.TAKEOFF
            return LandedState.ON_GROUND
        if self.mode is Mode.TAKEOFF:
            return LandedState.TAKEOFF
        if self.guidance.landing(self.mode):
            return LandedState.LANDING
        return LandedState.IN_AIR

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

    # ---------------------------------------------------------------- transitions
    def say(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (MAV_SEVERITY: 2 critical, 4 warning, 6 info)."""
        self.statustexts.append((severity, text))
        self.history.append(text)

    def set_mode(self, mode: Mode, *, target: Sequence[float] | None = None) -> None:
        """Enter ``mode`` (its guidance targets are set on entry; re-entering changes
        nothing) and, with ``target``, hold at that local NED point instead."""
        if mode is not self.mode:
            self.mode = mode
            self.guidance.enter(mode, self.state, self.airframe, self.in_air)
        if target is not None:
            self.guidance.hold = [float(target[0]), float(target[1]), float(target[2])]

    def arm(self) -> None:
        self.armed = True
        self.armed_at = self.t
        self.took_off = False

    def disarm(self) -> None:
        self.armed = False

    # ---------------------------------------------------------------- inputs
    def command(self, cmd: int, p: tuple[float, ...], *, is_int: bool = False) -> Result:
        """Execute a MAV_CMD with params ``p`` (7 values; COMMAND_INT x/y as given)."""
        return self.autopilot.command(cmd, p, is_int=is_int)

    def note_heartbeat_from_other(self) -> None:
        """A heartbeat from another system (the data link) arrived."""
        self.datalink_last_t = self.t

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
        """SET_POSITION_TARGET_LOCAL_NED; False (and nothing stored) for an unsupported frame
        (see :meth:`sitl_mock.guidance.Setpoint.from_target`)."""
        sp = Setpoint.from_target(frame, type_mask, pos, vel, acc, yaw, yaw_rate, self.state)
        if sp is None:
            return False
        self.guidance.setpoint = sp
        self.setpoint_prev_t, self.setpoint_last_t = self.setpoint_last_t, self.t
        return True

    # ---------------------------------------------------------------- the step
    def step(self, dt: float) -> None:
        """Advance the vehicle by ``dt`` seconds of simulated time."""
        if dt <= 0.0:
            return
        self.t += dt
        sigma = self.config.position_noise
        if sigma > 0.0:  # one estimate per step: every position message agrees
            g = self._rng.gauss
            self._noise = (g(0.0, sigma), g(0.0, sigma), g(0.0, sigma))
        ap = self.autopilot
        ap.check_failsafes()
        s = self.state
        vel_cmd, yaw_cmd, yaw_rate_cmd = self.guidance.command(
            self.mode, self.armed, self.in_air, s, self.airframe
        )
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
        self._detect_land(vel_cmd)
        if self.in_air:
            self.flight_time += dt
            self.distance += math.sqrt(
                (s.pos[0] - n0) ** 2 + (s.pos[1] - e0) ** 2 + (s.pos[2] - d0) ** 2
            )
        ap.after_step()

    def _detect_land(self, vel_cmd: list[float] | None) -> None:
        """Takeoff above :data:`TAKEOFF_DETECT_HEIGHT` while armed; touchdown while not
        climbing."""
        s = self.state
        if not self.in_air:
            if self.armed and s.height() > TAKEOFF_DETECT_HEIGHT:
                self.in_air = True
                self.took_off = True
        elif s.on_ground() and (vel_cmd is None or vel_cmd[2] >= 0.0):
            self.in_air = False
            self.landed_at = self.t
            s.vel[0] = s.vel[1] = s.vel[2] = 0.0
            self.say(6, "Landing detected")
