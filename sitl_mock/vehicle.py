"""One simulated multicopter: its state, and a pure ``step(dt)`` that composes its firmware's
rules with its guidance.

The vehicle knows nothing about sockets or wall clocks. :mod:`sitl_mock.link` turns MAVLink
into calls on it (commands and modes go to :attr:`Vehicle.autopilot`, setpoints to
:meth:`Vehicle.set_position_target`, parameters to :meth:`Vehicle.set_param`, heartbeats to
:meth:`Vehicle.note_heartbeat`) and reads its state back into telemetry; the fleet drives
:meth:`Vehicle.step` with the real elapsed time. Tests drive it directly at any speed.

Each step: the flavour's boot milestones, timeouts and failsafes
(:meth:`~sitl_mock.autopilot.Autopilot.check_failsafes`), the current mode's velocity command
(:class:`~sitl_mock.guidance.Guidance`), the point-mass dynamics, the land detector (landed
:meth:`~sitl_mock.autopilot.Autopilot.land_detect_delay` after touchdown), then the flavour's
mode completions and auto-disarm (:meth:`~sitl_mock.autopilot.Autopilot.after_step`). Which
flavour is chosen per vehicle by :attr:`VehicleConfig.autopilot` (PX4 by default,
:mod:`sitl_mock.px4`; ArduCopter, :mod:`sitl_mock.ardupilot`; by name: :data:`AUTOPILOTS`).

The local NED frame is fixed at the spawn point (the estimator's origin); home starts there
(PX4: a little below the ground, as measured) and moves to wherever the vehicle arms, as on
both firmwares.

Where the mock is simpler than a real vehicle, on purpose: the estimator is perfect apart
from the optional seeded noise (no velocity bias, no hover wander); GPS loss means no
position at all; the battery drains linearly with armed time.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from sitl_mock import dynamics
from sitl_mock.ardupilot import ArduCopter
from sitl_mock.autopilot import (
    INT_PARAM_RANGES,
    Autopilot,
    BatteryState,
    LandedState,
    Mode,
    Result,
)
from sitl_mock.dynamics import AirframeParams, PointMass
from sitl_mock.geo import EnuFrame
from sitl_mock.guidance import Guidance, Setpoint
from sitl_mock.px4 import PX4

__all__ = [
    "AUTOPILOTS",
    "FAST_AIRFRAME",
    "LandedState",
    "Mode",
    "Result",
    "Vehicle",
    "VehicleConfig",
    "VehicleSnapshot",
    "autopilot_named",
]

#: The autopilot flavours by name (``--autopilot NAME``, ``MockFleet.start(autopilot=...)``).
AUTOPILOTS: Mapping[str, type[Autopilot]] = {"px4": PX4, "ardupilot": ArduCopter}
#: Height (m) above which an armed vehicle counts as airborne.
TAKEOFF_DETECT_HEIGHT = 0.1
#: Battery levels the low/critical faults force (below both flavours' low/critical thresholds).
BATTERY_LOW_LEVEL = 0.12
BATTERY_CRITICAL_LEVEL = 0.06
#: Guards the battery's drain rate against a zero endurance.
MIN_ENDURANCE = 1e-9
#: How many recent statustexts a vehicle remembers for snapshots.
HISTORY_LEN = 200
#: The airframe of :meth:`VehicleConfig.fast`: quick, no dead time.
FAST_AIRFRAME = AirframeParams(tau=0.2, max_accel=10.0, max_climb=6.0, max_descent=6.0)
#: :meth:`VehicleConfig.fast`'s boot (s until the vehicle can arm) and its scale of the
#: firmware's own delays.
FAST_READY_DELAY = 0.2
FAST_DELAY_SCALE = 0.1
#: MAV_SEVERITY of statustexts.
SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_INFO = 6


def autopilot_named(name: str) -> type[Autopilot]:
    """The flavour called ``name`` (:data:`AUTOPILOTS`); ValueError naming the choices."""
    try:
        return AUTOPILOTS[name.strip().lower()]
    except KeyError:
        raise ValueError(
            f"unknown autopilot {name!r}: expected one of {', '.join(AUTOPILOTS)}"
        ) from None


@dataclass(frozen=True)
class VehicleConfig:
    """How a mock vehicle behaves; ``params`` overrides the flavour's parameter defaults."""

    airframe: AirframeParams | None = None
    """The airframe (None: the flavour's measured one,
    :attr:`~sitl_mock.autopilot.Autopilot.default_airframe`)."""
    params: Mapping[str, float] = field(default_factory=dict)
    ready_delay: float | None = None
    """Seconds from boot until the vehicle can arm and fly (None: the flavour's measured boot,
    PX4 ~4 s); the flavour's other boot milestones (home, GPS, the prearm bit) keep their
    proportions to it."""
    battery_endurance: float = 1200.0
    """Seconds of armed time from full to empty."""
    position_noise: float = 0.0
    """Standard deviation (m) of the noise on reported positions."""
    seed: int = 0
    autopilot: type[Autopilot] = PX4
    """The firmware whose rules the vehicle follows."""
    delay_scale: float = 1.0
    """Scales the firmware's own delays that no parameter sets (the land detector, the
    take-off's spin-up, ArduCopter's LAND pause): 1 as measured, less for quick tests."""
    param_race: bool = True
    """Model the firmware's known parameter races (PX4: a MIS_TAKEOFF_ALT written, or other
    parameters written, less than a second before NAV_TAKEOFF is not seen by the navigator)."""
    text_latency: float = 0.0
    """Seconds from the firmware saying something to its STATUSTEXT going out. 0 is SITL on
    a quiet machine; on a loaded one PX4 can be slower than half a second: in CI, a PX4 asked
    to run its pre-arm checks had said nothing 0.5 s later."""

    @classmethod
    def fast(cls, **params: float) -> VehicleConfig:
        """A sped-up PX4 vehicle for tests: quick climbs, descents, boot, land detection and
        auto-disarm; ``params`` override PX4 parameters. (Another flavour: :meth:`fast_for`.)"""
        return cls.fast_for(PX4, **params)

    @classmethod
    def fast_for(cls, autopilot: type[Autopilot], /, **params: float) -> VehicleConfig:
        """:meth:`fast` for ``autopilot``: the sped-up airframe, boot and delays, with the
        flavour's own :attr:`~sitl_mock.autopilot.Autopilot.fast_params`, then ``params``."""
        return cls(
            airframe=FAST_AIRFRAME,
            params={**autopilot.fast_params, **params},
            ready_delay=FAST_READY_DELAY,
            autopilot=autopilot,
            delay_scale=FAST_DELAY_SCALE,
        )

    def boot_schedule(self) -> dict[str, float]:
        """Seconds from boot of each of the flavour's boot milestones, :attr:`ready_delay`
        applied."""
        times = self.autopilot.boot_times
        if self.ready_delay is None:
            return dict(times)
        ready = times[self.autopilot.ready_milestone]
        k = self.ready_delay / ready if ready > 0 else 0.0
        return {name: t * k for name, t in times.items()}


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
    autopilot: str = "px4"
    """The flavour's name."""
    autopilot_mode: str = ""
    """The firmware's name of its mode ("AUTO.LOITER", "BRAKE")."""
    custom_mode: int = 0
    system_status: int = 0


class Vehicle:
    """One simulated multicopter.

    Parameters
    ----------
    system_id : MAVLink system id.
    home : geodetic spawn point (lat°, lon°, alt m AMSL): the local NED frame's origin, and
        home until the vehicle arms elsewhere.
    home_enu : the spawn point's ENU position in the fleet's world frame (for the referee).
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
        self.airframe = self.config.airframe or self.config.autopilot.default_airframe
        self.origin = home
        """The local NED frame's origin (geodetic): the spawn point."""
        self.home_frame = EnuFrame(*home)
        self.home_enu = home_enu
        self.home_ned: list[float] = [0.0, 0.0, 0.0]
        """Home in local NED (where the vehicle last armed)."""
        self.home_offset_down = 0.0
        """How far (m) the reported home sits below :attr:`home_ned` (PX4 before arming)."""
        self.home_version = 0
        """Counts home's moves (a new HOME_POSITION goes out on each)."""
        self.boot = self.config.boot_schedule()
        """Seconds from boot of each of the flavour's boot milestones."""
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
        self.touchdown_at: float | None = None
        """When the vehicle touched the ground while the land detector has not yet said so."""
        self._armed_time = 0.0
        self.flight_time = 0.0
        self.distance = 0.0
        # inputs: when the last two setpoints arrived
        self.setpoint_prev_t = -math.inf
        self.setpoint_last_t = -math.inf
        # failsafe inputs (faults write these)
        self.gps_ok = True
        self.never_healthy = False
        self.deny_arming = False
        self.reject_offboard = False
        self.battery_fault: str | None = None  # None | "low" | "critical"
        self.statustexts: list[tuple[int, str]] = []
        """(MAV_SEVERITY, text) waiting for the link to send."""
        self._texts_due: deque[tuple[float, int, str]] = deque()
        """(time due, MAV_SEVERITY, text) said, not yet out (VehicleConfig.text_latency)."""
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
    def set_param(self, name: str, value: float, *, remote: bool = False) -> bool:
        """Set a known parameter (integers truncated and saturated to their type, as a C cast
        does); False for an unknown name. ``remote``: by PARAM_SET (the flavour may care)."""
        ptype = self.param_types.get(name)
        if ptype is None:
            return False
        limits = INT_PARAM_RANGES.get(ptype)
        if limits is not None:
            lo, hi = limits
            whole = math.trunc(value) if math.isfinite(value) else (hi if value > 0 else lo)
            stored = float(min(max(whole, lo), hi))
        else:
            stored = float(value)
        self.params[name] = stored
        self.autopilot.param_changed(name, stored, remote=remote)
        self.guidance.params = self.autopilot.guidance_params()
        return True

    # ---------------------------------------------------------------- queries
    def booted(self, milestone: str) -> bool:
        """Whether the flavour's boot milestone ``milestone`` has passed."""
        return self.t >= self.boot[milestone]

    @property
    def healthy(self) -> bool:
        """Booted far enough to arm and fly (the flavour's ready milestone), sensors fine."""
        return self.booted(self.autopilot.ready_milestone) and not self.never_healthy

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
        return self.autopilot.custom_mode()

    @property
    def home(self) -> tuple[float, float, float]:
        """Home, geodetic (lat°, lon°, alt m AMSL), as HOME_POSITION reports it."""
        h = self.home_ned
        return self.geodetic((h[0], h[1], h[2] + self.home_offset_down))

    @property
    def landed_state(self) -> LandedState:
        """ON_GROUND until the vehicle is off the ground; TAKEOFF while a take-off climbs;
        LANDING while landing, until the land detector says landed."""
        if not self.in_air:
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

    def relative_alt(self, ned: tuple[float, float, float]) -> float:
        """Height (m) of local NED point ``ned`` above the reported home."""
        return self.home_ned[2] + self.home_offset_down - ned[2]

    def geodetic(self, ned: tuple[float, float, float]) -> tuple[float, float, float]:
        """Local NED (relative to the origin) to (lat°, lon°, alt m)."""
        return self.home_frame.to_geodetic(ned[1], ned[0], -ned[2])

    def snapshot(self) -> VehicleSnapshot:
        s = self.state
        ap = self.autopilot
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
            autopilot=ap.name,
            autopilot_mode=ap.mode_name(),
            custom_mode=ap.custom_mode(),
            system_status=ap.system_status(),
        )

    # ---------------------------------------------------------------- transitions
    def say(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (MAV_SEVERITY: 2 critical, 4 warning, 6 info); it goes out
        :attr:`VehicleConfig.text_latency` later."""
        self.history.append(text)
        if self.config.text_latency > 0.0:
            self._texts_due.append((self.t + self.config.text_latency, severity, text))
        else:
            self.statustexts.append((severity, text))

    def set_mode(self, mode: Mode, *, target: Sequence[float] | None = None) -> None:
        """Fly ``mode`` (its guidance targets are set on entry; re-entering changes nothing)
        and, with ``target``, hold at that local NED point instead."""
        if mode is not self.mode:
            self.mode = mode
            self.guidance.enter(mode, self.state, self.airframe, self.in_air, self.t)
        if target is not None:
            self.guidance.hold = [float(target[0]), float(target[1]), float(target[2])]

    def reset_home(self) -> None:
        """Home is where the vehicle is now (both firmwares do this when arming)."""
        p = self.state.pos
        self.home_ned = [p[0], p[1], p[2]]
        self.home_offset_down = 0.0
        self.guidance.home = [p[0], p[1], p[2]]
        self.home_version += 1

    def arm(self) -> None:
        self.armed = True
        self.armed_at = self.t
        self.took_off = False
        self.reset_home()
        if self.mode is Mode.TAKEOFF:
            self.guidance.takeoff_t0 = self.t  # the climb's clock starts with the motors

    def disarm(self) -> None:
        self.armed = False

    # ---------------------------------------------------------------- inputs
    def command(self, cmd: int, p: tuple[float, ...], *, is_int: bool = False) -> Result:
        """Execute a MAV_CMD with params ``p`` (7 values; COMMAND_INT x/y as given)."""
        return self.autopilot.command(cmd, p, is_int=is_int)

    def note_heartbeat(self, system_id: int, mav_type: int) -> None:
        """A HEARTBEAT from system ``system_id`` of MAV_TYPE ``mav_type`` arrived."""
        self.autopilot.heartbeat_from(system_id, mav_type)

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
        (see :meth:`sitl_mock.guidance.Setpoint.from_target`) or when the flavour does not
        take setpoints now (ArduCopter outside GUIDED)."""
        sp = Setpoint.from_target(frame, type_mask, pos, vel, acc, yaw, yaw_rate, self.state)
        if sp is None or not self.autopilot.take_setpoint():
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
        due = self._texts_due
        while due and due[0][0] <= self.t:
            _, severity, text = due.popleft()
            self.statustexts.append((severity, text))
        sigma = self.config.position_noise
        if sigma > 0.0:  # one estimate per step: every position message agrees
            g = self._rng.gauss
            self._noise = (g(0.0, sigma), g(0.0, sigma), g(0.0, sigma))
        ap = self.autopilot
        ap.check_failsafes()
        s = self.state
        vel_cmd, yaw_cmd, yaw_rate_cmd = self.guidance.command(
            self.mode, self.armed, self.in_air, s, self.airframe, self.t
        )
        n0, e0, d0 = s.pos
        dynamics.step(
            s,
            self.airframe,
            None if vel_cmd is None else (vel_cmd[0], vel_cmd[1], vel_cmd[2]),
            yaw_cmd,
            yaw_rate_cmd,
            dt,
            delayed=self.mode is Mode.OFFBOARD,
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
        """Airborne above :data:`TAKEOFF_DETECT_HEIGHT` while armed, or when a take-off has
        run the flavour's :attr:`~sitl_mock.guidance.GuidanceParams.takeoff_detect`; landed
        once the vehicle has stood on the ground, not climbing and not taking off, for the
        flavour's land-detector delay (a disarmed vehicle at once)."""
        s = self.state
        taking_off = self.mode is Mode.TAKEOFF and self.armed
        if not self.in_air:
            lifting = taking_off and self.guidance.takeoff_detected(self.t)
            if self.armed and (s.height() > TAKEOFF_DETECT_HEIGHT or lifting):
                self.in_air = True
                self.took_off = True
                self.touchdown_at = None
                self.autopilot.takeoff_detected()
            return
        if taking_off or not (s.on_ground() and (vel_cmd is None or vel_cmd[2] >= 0.0)):
            self.touchdown_at = None
            return
        s.vel[0] = s.vel[1] = 0.0
        if self.touchdown_at is None:
            self.touchdown_at = self.t
        delay = 0.0 if not self.armed else self.autopilot.land_detect_delay()
        if self.t - self.touchdown_at + dynamics.CLOCK_EPS < delay:
            return
        self.in_air = False
        self.touchdown_at = None
        self.landed_at = self.t
        s.vel[0] = s.vel[1] = s.vel[2] = 0.0
        self.autopilot.landing_detected()
