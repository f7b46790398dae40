"""Point-mass multicopter dynamics: a pure step with no clock inside.

The vehicle's position controller hands :func:`step` a commanded NED velocity. The airframe
takes it up after a dead time, then tracks it with first-order time constants (one horizontal,
one vertical), an acceleration limit and separate horizontal, climb and descent speed limits
(PX4's MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN; ArduCopter's WPNAV_*). The ground
is the plane ``down = ground_down``; a disarmed vehicle in the air falls (no thrust acts at
once, without the dead time).

Everything is plain floats: at 100 vehicles × 50 Hz a numpy call per vehicle per step would cost
more than the arithmetic it does.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

__all__ = ["GRAVITY", "AirframeParams", "PointMass", "step"]

GRAVITY = 9.80665
#: Below this many metres above the ground, a vehicle counts as touching it.
GROUND_EPS = 0.02
#: A delayed command is due this many seconds early at most: float sums of the step sizes
#: must not push it one step late.
CLOCK_EPS = 1e-9


@dataclass(frozen=True)
class AirframeParams:
    """What the airframe can do (the defaults: a quick generic multicopter; each autopilot
    flavour has its own measured one, :attr:`~sitl_mock.autopilot.Autopilot.default_airframe`).
    """

    tau: float = 0.35
    """Horizontal velocity-tracking time constant, s."""
    tau_z: float | None = None
    """Vertical velocity-tracking time constant, s (None: :attr:`tau`)."""
    dead_time: float = 0.0
    """Seconds from a velocity command to the airframe's first response to it."""
    max_accel: float = 5.0
    """Acceleration limit, m/s²."""
    max_speed_xy: float = 12.0
    """Horizontal speed limit, m/s (MPC_XY_VEL_MAX)."""
    max_climb: float = 3.0
    """Climb-rate limit, m/s (MPC_Z_VEL_MAX_UP)."""
    max_descent: float = 1.5
    """Descent-rate limit, m/s (MPC_Z_VEL_MAX_DN)."""
    max_yaw_rate: float = math.radians(60.0)
    """Yaw-rate limit, rad/s (MPC_YAWRAUTO_MAX)."""
    yaw_tau: float = 0.3
    """Yaw-tracking time constant, s."""
    wind_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Steady wind, m/s NED."""
    wind_susceptibility: float = 0.0
    """Share of the wind the velocity controller leaves as ground drift (0 = fully rejected)."""


@dataclass
class PointMass:
    """Kinematic state in the vehicle's local NED frame (metres, m/s, radians)."""

    pos: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    vel: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    acc: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    yaw: float = 0.0
    yaw_rate: float = 0.0
    ground_down: float = 0.0
    clock: float = 0.0
    """Seconds of simulated time this point mass has been stepped (for the dead time)."""
    pending: deque[tuple[float, tuple[float, float, float]]] = field(default_factory=deque)
    """Velocity commands not yet taken up: (when they take effect, command)."""
    applied: tuple[float, float, float] | None = None
    """The velocity command the airframe is tracking now."""

    def height(self) -> float:
        """Metres above the ground."""
        return self.ground_down - self.pos[2]

    def on_ground(self) -> bool:
        return self.height() <= GROUND_EPS


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def step(
    s: PointMass,
    p: AirframeParams,
    vel_cmd: tuple[float, float, float] | None,
    yaw_cmd: float | None,
    yaw_rate_cmd: float | None,
    dt: float,
    *,
    delayed: bool = True,
) -> None:
    """Advance ``s`` by ``dt`` seconds in place.

    ``vel_cmd`` is the commanded NED velocity, or ``None`` for no thrust (disarmed: the vehicle
    falls if airborne and stays put on the ground). ``yaw_cmd`` (absolute, rad) wins over
    ``yaw_rate_cmd`` (rad/s); with neither the heading is held. ``delayed``: the command comes
    through the setpoint path and is taken up after :attr:`AirframeParams.dead_time` (the
    firmware's own modes command without it).
    """
    if dt <= 0.0:
        return
    s.clock += dt
    vel_cmd = _delayed(s, p, vel_cmd, delayed)
    vx, vy, vz = s.vel
    if vel_cmd is None:
        ax, ay, az = -vx / max(p.tau, dt), -vy / max(p.tau, dt), GRAVITY
        if s.on_ground():
            ax = ay = az = 0.0
            vx = vy = vz = 0.0
    else:
        cx, cy, cz = vel_cmd
        h = math.hypot(cx, cy)
        if h > p.max_speed_xy:
            k = p.max_speed_xy / h
            cx, cy = cx * k, cy * k
        cz = min(max(cz, -p.max_climb), p.max_descent)
        if p.wind_susceptibility:
            w = p.wind_susceptibility
            cx += w * p.wind_ned[0]
            cy += w * p.wind_ned[1]
            cz += w * p.wind_ned[2]
        tau = max(p.tau, dt)
        tau_z = max(p.tau if p.tau_z is None else p.tau_z, dt)
        ax, ay, az = (cx - vx) / tau, (cy - vy) / tau, (cz - vz) / tau_z
        a = math.sqrt(ax * ax + ay * ay + az * az)
        if a > p.max_accel:
            k = p.max_accel / a
            ax, ay, az = ax * k, ay * k, az * k
    vx += ax * dt
    vy += ay * dt
    vz += az * dt
    x, y, z = s.pos
    x += vx * dt
    y += vy * dt
    z += vz * dt
    if z >= s.ground_down:  # ground contact: no sinking, no sliding
        z = s.ground_down
        vz = min(vz, 0.0)
        if vel_cmd is None or vel_cmd[2] >= 0.0:
            vx = vy = 0.0
    s.pos[0], s.pos[1], s.pos[2] = x, y, z
    s.vel[0], s.vel[1], s.vel[2] = vx, vy, vz
    s.acc[0], s.acc[1], s.acc[2] = ax, ay, az

    if yaw_cmd is not None and math.isfinite(yaw_cmd):
        rate = _wrap(yaw_cmd - s.yaw) / max(p.yaw_tau, dt)
    elif yaw_rate_cmd is not None and math.isfinite(yaw_rate_cmd):
        rate = yaw_rate_cmd
    else:
        rate = 0.0
    rate = min(max(rate, -p.max_yaw_rate), p.max_yaw_rate)
    s.yaw_rate = rate
    s.yaw = _wrap(s.yaw + rate * dt)


def _delayed(
    s: PointMass, p: AirframeParams, cmd: tuple[float, float, float] | None, delayed: bool
) -> tuple[float, float, float] | None:
    """The command the airframe tracks now: ``cmd`` from :attr:`AirframeParams.dead_time` ago
    (the last one taken up while a newer one is still on its way); an undelayed command, and
    no thrust, act at once."""
    if cmd is None or not delayed or p.dead_time <= 0.0:
        s.pending.clear()
        s.applied = cmd
        return cmd
    if s.applied is None and not s.pending:
        s.applied = cmd  # thrust from nothing: no earlier command to keep flying
    s.pending.append((s.clock + p.dead_time, cmd))
    while s.pending and s.pending[0][0] <= s.clock + CLOCK_EPS:
        s.applied = s.pending.popleft()[1]
    return s.applied


def attitude(s: PointMass) -> tuple[float, float]:
    """(roll, pitch) in radians that the horizontal acceleration needs (small-angle tilt)."""
    c, sn = math.cos(s.yaw), math.sin(s.yaw)
    a_fwd = c * s.acc[0] + sn * s.acc[1]
    a_right = -sn * s.acc[0] + c * s.acc[1]
    g = GRAVITY - s.acc[2]
    g = max(g, 1.0)
    return math.atan2(a_right, g), math.atan2(-a_fwd, g)
