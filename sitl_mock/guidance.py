"""What the vehicle flies in each mode: the velocity command that takes it to the mode's target.

No firmware rules here (which mode is entered when is the autopilot flavour's business), no
wall clock: :meth:`Guidance.command` is called once per step with the simulated time and the
current kinematic state, and returns a velocity command for :func:`sitl_mock.dynamics.step`.

- HOLD (and MANUAL, the sticks centred) brakes to the stopping point (where braking from the
  current velocity ends, as PX4's loiter and ArduCopter's BRAKE do) and holds it; LAND
  descends there at the land speed (faster high up, after an optional pause).
- TAKEOFF waits the flavour's spin-up, ramps its climb rate up to the take-off speed, and
  approaches the take-off height on the flavour's profile.
- RTL climbs to the return altitude, flies home, then descends like LAND.
- OFFBOARD tracks the last setpoint, axis by axis: velocity feed-forward plus a position
  loop; an acceleration alone becomes a velocity step of one time constant.

Where the mock is simpler than the firmwares, on purpose: one position loop (gain
:func:`pos_gain`, a √(2·A·d) braking profile) instead of PX4's cascaded MPC_* controllers
or ArduCopter's jerk-limited PSC_* ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from sitl_mock.autopilot import Mode
from sitl_mock.dynamics import AirframeParams, PointMass

__all__ = [
    "BRAKE_SHARE",
    "POS_DAMPING",
    "POS_GAIN",
    "TAKEOFF_DONE_TOL",
    "Guidance",
    "GuidanceParams",
    "Setpoint",
    "VelocityCommand",
    "offboard_velocity",
    "pos_gain",
    "stopping_point",
    "toward",
]

#: Highest gain (1/s) of the position loop near its target, and the share of the acceleration
#: limit used to brake toward a position. Not PX4's cascaded MPC_*_P gains: a point mass with
#: one velocity lag needs a single loop, tuned to arrive without overshoot.
POS_GAIN = 2.0
BRAKE_SHARE = 0.5
#: The loop gain times the airframe's lag (time constant + dead time) never exceeds this: a
#: slower airframe gets a softer loop (0.7/0.75 s ≈ PX4's MPC_XY_P 0.95 on PX4's airframe).
POS_DAMPING = 0.7
#: Takeoff ends within this many metres of the takeoff altitude.
TAKEOFF_DONE_TOL = 0.1
#: The slowest climb (m/s) of a takeoff still short of its altitude: the braking profile
#: alone would creep up the last few centimetres.
TAKEOFF_MIN_CLIMB = 0.3
#: A HOLD entered while descending never targets below this height (m).
MIN_HOLD_HEIGHT = 0.5
#: RTL moves on from its climb, and from its return, within this many metres of the target.
RTL_PHASE_TOL = 0.3

#: MAV_FRAME values of SET_POSITION_TARGET_LOCAL_NED the vehicle accepts.
FRAME_LOCAL_NED = 1
FRAME_LOCAL_OFFSET_NED = 7
FRAME_BODY_NED = 8
FRAME_BODY_OFFSET_NED = 9
LOCAL_FRAMES = (FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED)
#: POSITION_TARGET_TYPEMASK bits: x position (y, z follow), x velocity, x acceleration, yaw,
#: yaw rate.
IGNORE_POS = 1
IGNORE_VEL = 8
IGNORE_ACC = 64
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048

RtlPhase = Literal["climb", "return", "land"]
Vec3 = list[float]
#: (NED velocity or None for no thrust, yaw or None, yaw rate or None).
VelocityCommand = tuple[Vec3 | None, float | None, float | None]


@dataclass(frozen=True)
class GuidanceParams:
    """The speeds (m/s), altitudes (m) and profiles the guidance flies with; the flavour reads
    them from its parameters (PX4: MPC_XY_CRUISE, MPC_TKO_SPEED, MPC_LAND_SPEED,
    RTL_RETURN_ALT...; ArduCopter: WPNAV_SPEED, WPNAV_SPEED_UP, LAND_SPEED, RTL_ALT...)."""

    cruise_speed: float
    takeoff_speed: float
    land_speed: float
    return_alt: float
    takeoff_delay: float = 0.0
    """Seconds from the take-off's start (or the arming, if later) until the climb begins."""
    takeoff_ramp: float = 0.0
    """Seconds over which the climb rate then ramps from 0 to :attr:`takeoff_speed`."""
    takeoff_decel: float = math.inf
    """Deceleration (m/s²) of the approach to the take-off height (inf: the airframe's)."""
    takeoff_gain: float = math.inf
    """Gain (1/s) of the last part of that approach (inf: the position loop's)."""
    takeoff_done: float = TAKEOFF_DONE_TOL
    """The take-off is done within this many metres of its height."""
    takeoff_detect: float = 0.0
    """Seconds from the take-off's start until the land detector says the vehicle is off the
    ground (PX4: once the motors have spun up, before it rises; else when it rises)."""
    land_speed_high: float | None = None
    """Descent speed above :attr:`land_alt_high` (None: :attr:`land_speed` all the way)."""
    land_alt_low: float = 0.0
    """At and below this height (m) LAND descends at :attr:`land_speed`..."""
    land_alt_high: float = 0.0
    """...at and above this one at :attr:`land_speed_high`, linearly in between."""

    def descent_speed(self, height: float) -> float:
        """LAND's descent speed (m/s) at ``height`` m above the ground."""
        high = self.land_speed_high
        if high is None or height <= self.land_alt_low:
            return self.land_speed
        if height >= self.land_alt_high:
            return high
        share = (height - self.land_alt_low) / (self.land_alt_high - self.land_alt_low)
        return self.land_speed + share * (high - self.land_speed)


def _axis(v: float, masked: bool) -> float | None:
    return None if masked or not math.isfinite(v) else float(v)


@dataclass
class Setpoint:
    """An offboard setpoint in local NED: per axis a position, velocity and acceleration, or
    None where the setpoint leaves that axis free."""

    pos: list[float | None] = field(default_factory=lambda: [None, None, None])
    vel: list[float | None] = field(default_factory=lambda: [None, None, None])
    acc: list[float | None] = field(default_factory=lambda: [None, None, None])
    yaw: float | None = None
    yaw_rate: float | None = None

    @classmethod
    def from_target(
        cls,
        frame: int,
        type_mask: int,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
        acc: tuple[float, float, float],
        yaw: float,
        yaw_rate: float,
        here: PointMass,
    ) -> Setpoint | None:
        """SET_POSITION_TARGET_LOCAL_NED's fields as a setpoint; None for an unsupported frame.

        BODY frames rotate x/y by the current heading; OFFSET frames make positions relative
        to the current position; both are applied on arrival, as PX4 does. Non-finite values
        count as ignored.
        """
        if frame not in LOCAL_FRAMES:
            return None
        body = frame in (FRAME_BODY_NED, FRAME_BODY_OFFSET_NED)
        offset = frame != FRAME_LOCAL_NED

        def pick(vals: tuple[float, float, float], bit: int) -> list[float | None]:
            return [_axis(vals[i], bool(type_mask & (bit << i))) for i in range(3)]

        p = pick(pos, IGNORE_POS)
        v = pick(vel, IGNORE_VEL)
        a = pick(acc, IGNORE_ACC)
        if body:
            c, s = math.cos(here.yaw), math.sin(here.yaw)
            for vec in (p, v, a):
                if vec[0] is not None or vec[1] is not None:
                    x = vec[0] or 0.0
                    y = vec[1] or 0.0
                    vec[0], vec[1] = c * x - s * y, s * x + c * y
        if offset:
            cur = here.pos
            p = [None if q is None else cur[i] + q for i, q in enumerate(p)]
        return cls(
            p,
            v,
            a,
            _axis(yaw, bool(type_mask & IGNORE_YAW)),
            _axis(yaw_rate, bool(type_mask & IGNORE_YAW_RATE)),
        )


def pos_gain(af: AirframeParams, *, delayed: bool = False) -> float:
    """The position loop's gain (1/s) on airframe ``af``: :data:`POS_GAIN`, softened so that
    gain × lag stays at most :data:`POS_DAMPING`; the lag is the time constant, plus the dead
    time for a loop closed through setpoints (``delayed``: OFFBOARD's)."""
    lag = af.tau + (af.dead_time if delayed else 0.0)
    return min(POS_GAIN, POS_DAMPING / max(lag, POS_DAMPING / POS_GAIN))


def toward(s: PointMass, af: AirframeParams, target: Vec3, speed_xy: float, speed_z: float) -> Vec3:
    """Velocity command toward ``target``: cruise, brake on a √(2·A·d) profile, then a
    proportional finish (gain :func:`pos_gain`); horizontal and vertical separately."""
    pos = s.pos
    brake = 2.0 * BRAKE_SHARE * af.max_accel
    k = pos_gain(af)
    dx, dy, dz = target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]
    h = math.hypot(dx, dy)
    vx = vy = 0.0
    if h > 0.0:
        sh = min(speed_xy, math.sqrt(brake * h), k * h)
        vx, vy = dx / h * sh, dy / h * sh
    az = abs(dz)
    vz = math.copysign(min(speed_z, math.sqrt(brake * az), k * az), dz)
    return [vx, vy, vz]


def stopping_point(s: PointMass, af: AirframeParams, in_air: bool) -> Vec3:
    """Where braking from the current velocity ends (PX4 and ArduCopter hold there, not where
    the switch happened): the velocity lag plus v²/2A on the braking profile; never below
    :data:`MIN_HOLD_HEIGHT`. On the ground: where the vehicle stands."""
    p, v = s.pos, s.vel
    if not in_air:
        return [p[0], p[1], p[2]]
    a = BRAKE_SHARE * af.max_accel
    tau_z = af.tau if af.tau_z is None else af.tau_z
    lag = (af.tau, af.tau, tau_z)
    out = [p[i] + v[i] * lag[i] + v[i] * abs(v[i]) / (2.0 * a) for i in range(3)]
    out[2] = min(out[2], s.ground_down - MIN_HOLD_HEIGHT)  # hold, not land
    return out


def offboard_velocity(s: PointMass, af: AirframeParams, sp: Setpoint) -> Vec3:
    """The velocity command that tracks ``sp``, axis by axis."""
    pos, vel = s.pos, s.vel
    k = pos_gain(af, delayed=True)
    out = [0.0, 0.0, 0.0]
    for i in range(3):
        sp_p, sp_v, sp_a = sp.pos[i], sp.vel[i], sp.acc[i]
        c = 0.0
        if sp_v is not None:
            c += sp_v
        if sp_p is not None:
            c += k * (sp_p - pos[i])
        if sp_p is None and sp_v is None and sp_a is not None:
            c = vel[i] + sp_a * af.tau
        out[i] = c
    return out


class Guidance:
    """The targets of one vehicle's modes, and the velocity command that flies them."""

    def __init__(self, params: GuidanceParams) -> None:
        self.params = params
        self.cruise = params.cruise_speed
        """Horizontal speed of HOLD, TAKEOFF, LAND and RTL (commands may change it)."""
        self.hold: Vec3 = [0.0, 0.0, 0.0]
        """HOLD's and LAND's target; TAKEOFF's and RTL's climb column."""
        self.takeoff_alt = 0.0
        """Height (m) TAKEOFF climbs to."""
        self.takeoff_t0 = 0.0
        """When the take-off's climb clock started (its entry, or the arming if later)."""
        self.land_pause_until = -math.inf
        """LAND holds where it is until this time before it descends."""
        self.rtl_phase: RtlPhase = "climb"
        self.rtl_alt = 0.0
        self.setpoint = Setpoint()
        """OFFBOARD's target."""
        self.home: Vec3 = [0.0, 0.0, 0.0]
        """Home in local NED: where RTL returns to."""

    def enter(self, mode: Mode, s: PointMass, af: AirframeParams, in_air: bool, t: float) -> None:
        """Set ``mode``'s targets as it is entered at time ``t``."""
        p = s.pos
        if mode in (Mode.HOLD, Mode.LAND, Mode.MANUAL):
            self.hold = stopping_point(s, af, in_air)
        elif mode is Mode.RTL:
            self.rtl_phase = "climb"
            self.rtl_alt = max(self.params.return_alt, s.height())
            self.hold = [p[0], p[1], p[2]]
        elif mode is Mode.TAKEOFF:
            self.hold = [p[0], p[1], p[2]]
            self.takeoff_t0 = t

    def landing(self, mode: Mode) -> bool:
        """Whether ``mode`` is descending to land right now."""
        return mode is Mode.LAND or (mode is Mode.RTL and self.rtl_phase == "land")

    def takeoff_detected(self, t: float) -> bool:
        """Whether a take-off started at :attr:`takeoff_t0` counts as airborne at ``t``."""
        return t - self.takeoff_t0 >= self.params.takeoff_detect

    def takeoff_reached(self, s: PointMass) -> bool:
        """Within :attr:`GuidanceParams.takeoff_done` of the take-off height (or above it)."""
        return s.pos[2] - s.ground_down <= -self.takeoff_alt + self.params.takeoff_done

    def takeoff_hold_point(self, s: PointMass) -> Vec3:
        """Where to hold once a takeoff is done: at the takeoff altitude (not short of it), or
        where the vehicle is if it is above."""
        return [self.hold[0], self.hold[1], min(s.pos[2], -self.takeoff_alt)]

    def climb_rate(self, s: PointMass, af: AirframeParams, t: float) -> float:
        """TAKEOFF's climb rate (m/s, up) at time ``t``: nothing during the spin-up, then the
        ramp up to the take-off speed, capped by the approach to the take-off height."""
        gp = self.params
        tau = t - self.takeoff_t0 - gp.takeoff_delay
        if tau < 0.0:
            return 0.0
        cap = gp.takeoff_speed
        if gp.takeoff_ramp > 0.0:
            cap *= min(1.0, tau / gp.takeoff_ramp)
        togo = s.pos[2] - (s.ground_down - self.takeoff_alt)
        if togo <= 0.0:
            return 0.0
        lag = af.tau if af.tau_z is None else af.tau_z  # the firmware's own loop: no dead time
        # what the climb covers before the airframe answers a slower command
        togo = max(togo - max(-s.vel[2], 0.0) * lag, 0.0)
        decel = gp.takeoff_decel if math.isfinite(gp.takeoff_decel) else BRAKE_SHARE * af.max_accel
        gain = min(gp.takeoff_gain, POS_GAIN, POS_DAMPING / max(lag, POS_DAMPING / POS_GAIN))
        approach = max(min(math.sqrt(2.0 * decel * togo), gain * togo), TAKEOFF_MIN_CLIMB)
        return min(cap, approach)

    def command(
        self, mode: Mode, armed: bool, in_air: bool, s: PointMass, af: AirframeParams, t: float
    ) -> VelocityCommand:
        """(velocity command, yaw, yaw rate) for ``mode`` at time ``t``."""
        if not armed:
            return None, None, None
        if mode is Mode.OFFBOARD:
            sp = self.setpoint
            return offboard_velocity(s, af, sp), sp.yaw, sp.yaw_rate
        if not in_air and mode is not Mode.TAKEOFF:
            return [0.0, 0.0, 0.0], None, None  # armed on the ground: idle
        gp = self.params
        pos = s.pos
        if mode is Mode.HOLD or mode is Mode.MANUAL:
            return toward(s, af, self.hold, self.cruise, af.max_climb), None, None
        if mode is Mode.TAKEOFF:
            tgt = [self.hold[0], self.hold[1], pos[2]]
            v = toward(s, af, tgt, self.cruise, gp.takeoff_speed)
            v[2] = -self.climb_rate(s, af, t)
            return v, None, None
        if mode is Mode.LAND:
            v = toward(s, af, self.hold, self.cruise, af.max_descent)
            v[2] = 0.0 if t < self.land_pause_until else gp.descent_speed(s.height())
            return v, None, None
        # RTL
        if self.rtl_phase == "climb":
            tgt = [self.hold[0], self.hold[1], -self.rtl_alt]
            if abs(pos[2] - tgt[2]) < RTL_PHASE_TOL:
                self.rtl_phase = "return"
            return toward(s, af, tgt, self.cruise, af.max_climb), None, None
        if self.rtl_phase == "return":
            tgt = [self.home[0], self.home[1], -self.rtl_alt]
            if math.hypot(pos[0] - self.home[0], pos[1] - self.home[1]) < RTL_PHASE_TOL:
                self.rtl_phase = "land"
            return toward(s, af, tgt, self.cruise, af.max_climb), None, None
        v = toward(s, af, [self.home[0], self.home[1], pos[2]], self.cruise, af.max_descent)
        v[2] = gp.descent_speed(s.height())
        return v, None, None
