"""The velocity barrier: the flight's last line of defence, at the level of setpoints.

The planner's collision guard plans steps of ``planner.step`` on ideal kinematics; a real
vehicle follows its velocity setpoint late (dead time), slowly (a first-order lag) and with
limited deceleration, and the autopilots differ (docs/design.md §5: PX4 ~0.1 s + 0.75 s,
ArduCopter 0.33 s + 0.45 s and 2.5 m/s²). So the flight keeps its own margin, planned with
each vehicle's :class:`Lag`.

The barrier knows where each vehicle's velocity is going: :class:`Motion` runs the lag model
on the setpoints actually sent (the autopilots' own velocity estimates can be off by
decimetres a second, so they are not used), and predicts each vehicle to the moment a new
setpoint takes effect (its dead time later). From there, with gap g beyond the keep-out
distance and approach speed v toward it, the vehicle can still stop if
h = g − S(v) ≥ 0, S(v) = v·τ + v² / (2 a) its stopping distance. The new setpoint's
approach c is bounded so that h decays no faster than h / τ (a control barrier function
on the lag dynamics v̇ = (c − v) / τ):

    c ≤ v + τ (h / τ − v) / (τ + v / a)

which is negative — back off — once h is. Obstacles keep vehicle_radius + OBSTACLE_MARGIN;
two vehicles keep min_separation + SEPARATION_MARGIN, each taking half of the gap (all of
it when the other is not commanded). The constraints are met by the least change to the
setpoints (:func:`~apf_mav.core.projection.project_halfspaces`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from apf_mav.core import geometry
from apf_mav.core.geometry import FloatArray, Obstacles
from apf_mav.core.projection import project_halfspaces

__all__ = [
    "BARRIER_PASSES",
    "DEFAULT_LAG",
    "LATE_TICK_S",
    "OBSTACLE_MARGIN",
    "SEPARATION_MARGIN",
    "TICK_LATENESS_S",
    "Lag",
    "Motion",
    "approach_bound",
    "safety_barrier",
]

OBSTACLE_MARGIN = 0.3
SEPARATION_MARGIN = 0.3
#: Sweeps of the projection over the barrier's constraints.
BARRIER_PASSES = 4
#: A barrier constraint short by no more than this (m/s) counts as met.
BARRIER_TOLERANCE = 1e-9
#: Obstacles and vehicles are looked at out to keep + the fleet's stopping distance at its
#: fastest setpoint + this (m).
REACH_MARGIN = 2.0
#: Two vehicles closer than this (m) have no direction between them: the normal is taken
#: over a distance this long instead.
SAME_POINT = 1e-9
#: A setpoint may be in force this much longer than one tick (s): a tick late by more than
#: this trips the flight's watchdog, which zeroes every velocity. The barrier plans for the
#: travel that lateness allows, so a busy machine's late ticks do not eat the margin.
TICK_LATENESS_S = 0.2
#: A tick this much later (s) than one period after the last is late: the barrier's model
#: of the vehicles' velocities is run on for the extra time (:meth:`Motion.later`).
LATE_TICK_S = 0.01


@dataclass(frozen=True)
class Lag:
    """How a vehicle's velocity follows a velocity setpoint: the setpoint takes effect after
    ``dead_time`` s, then the velocity closes on it as a first-order lag of ``tau`` s with
    at most ``accel`` m/s² (each autopilot gives its measured one, apf_mav.mavlink)."""

    dead_time: float
    tau: float
    accel: float

    def stopping_distance(self, speed: float) -> float:
        """Distance (m) covered at ``speed`` m/s after a zero setpoint, until at rest (an
        upper bound: the lag's tail as if at full speed, plus braking at ``accel``)."""
        return speed * (self.dead_time + self.tau) + speed * speed / (2.0 * self.accel)


#: The response assumed for a vehicle whose autopilot is not known: the slower of the two
#: measured (ArduCopter's dead time, PX4's lag, the lower deceleration).
DEFAULT_LAG = Lag(dead_time=0.33, tau=0.75, accel=2.5)


@dataclass(frozen=True)
class Motion:
    """The barrier's model of n vehicles' velocities, run on the setpoints sent.

    Attributes
    ----------
    velocity : (n, 3) m/s, the model's velocity of each vehicle now
    pending : (k, n, 3) the last k setpoints sent, oldest first (those within a vehicle's
        dead time have not taken effect yet)
    delay : (n,) each vehicle's dead time in ticks
    tau, accel : (n,) s, m/s²
    period : s, one tick
    """

    velocity: FloatArray
    pending: FloatArray
    delay: np.ndarray
    tau: FloatArray
    accel: FloatArray
    period: float

    @classmethod
    def start(cls, lags: Sequence[Lag], period: float) -> Motion:
        """Vehicles at rest with nothing sent yet, following setpoints as ``lags`` say, one
        setpoint every ``period`` s."""
        n = len(lags)
        delay = np.array([round(g.dead_time / period) for g in lags], dtype=np.intp)
        k = int(delay.max(initial=0)) + 1
        return cls(
            velocity=np.zeros((n, 3)),
            pending=np.zeros((k, n, 3)),
            delay=delay,
            tau=np.array([g.tau for g in lags], dtype=float),
            accel=np.array([g.accel for g in lags], dtype=float),
            period=period,
        )

    def _step(
        self, velocity: FloatArray, target: FloatArray, dt: float | None = None
    ) -> FloatArray:
        """One tick (or ``dt`` s) of the lag toward ``target`` (n, 3), acceleration-limited."""
        dt = self.period if dt is None else dt
        return _lag_step(velocity, target, np.minimum(dt / self.tau, 1.0)[:, None], self.accel * dt)

    def _effective(self, age: int | np.ndarray) -> FloatArray:
        """(n, 3) the setpoint in effect ``age`` ticks from now: the one sent delay − age
        ticks ago (``age`` ≤ delay), taken from the pending ones; for ``age`` an array of
        m ages, (m, n, 3)."""
        k = len(self.pending)
        rows = np.clip(k - 1 - self.delay + np.asarray(age)[..., None], 0, k - 1)
        out: FloatArray = self.pending[rows, np.arange(len(self.delay))]
        return out

    def sent(self, setpoints: FloatArray) -> Motion:
        """The model one tick later, ``setpoints`` (n, 3) having been sent now."""
        pending = np.concatenate([self.pending[1:], setpoints[None]], axis=0)
        after = Motion(pending=pending, velocity=self.velocity, delay=self.delay,
                       tau=self.tau, accel=self.accel, period=self.period)  # fmt: skip
        return Motion(
            velocity=after._step(self.velocity, after._effective(0)),
            pending=pending,
            delay=self.delay,
            tau=self.tau,
            accel=self.accel,
            period=self.period,
        )

    def later(self, seconds: float) -> Motion:
        """The model ``seconds`` further on with nothing new sent: a late tick, whose wait
        the vehicles spent closing on the setpoint in effect (the flight calls it when a
        tick starts more than :data:`LATE_TICK_S` after its period)."""
        if seconds <= 0.0:
            return self
        return replace(self, velocity=self._step(self.velocity, self._effective(0), seconds))

    def ahead(self) -> tuple[FloatArray, FloatArray]:
        """Each vehicle when a setpoint sent now takes effect (its dead time on): (n, 3)
        displacement from now and (n, 3) velocity then."""
        velocity = self.velocity
        moved = np.zeros_like(velocity)
        longest = int(self.delay.max(initial=0))
        if longest == 0:
            return moved, velocity
        # every tick's gain and cap, and the setpoint each vehicle will be following then
        gain = np.minimum(self.period / self.tau, 1.0)[:, None]
        cap = self.accel * self.period
        targets = self._effective(np.arange(1, longest + 1))  # (longest, n, 3)
        alike = bool((self.delay == longest).all())
        for age in range(longest):
            nxt = _lag_step(velocity, targets[age], gain, cap)
            if alike:
                velocity = nxt
                moved += velocity
            else:  # a vehicle past its own dead time is where its setpoint takes effect
                still = (age < self.delay)[:, None]
                velocity = np.where(still, nxt, velocity)
                moved += np.where(still, velocity, 0.0)
        moved *= self.period
        return moved, velocity


def _lag_step(velocity: FloatArray, target: FloatArray, gain: FloatArray, cap: FloatArray
              ) -> FloatArray:  # fmt: skip
    """One step of the first-order lag toward ``target`` (n, 3): the change is ``gain``
    (n, 1) of the way there, at most ``cap`` (n,) long."""
    dv = (target - velocity) * gain
    mag = np.sqrt(np.einsum("ij,ij->i", dv, dv))
    scale = np.minimum(cap / np.maximum(mag, SAME_POINT), 1.0)
    out: FloatArray = velocity + dv * scale[:, None]
    return out


def approach_bound(
    gap: FloatArray, approach: FloatArray, tau: FloatArray, accel: FloatArray
) -> FloatArray:
    """The fastest approach (m/s) a new setpoint may command, ``gap`` m beyond the keep-out
    distance while approaching at ``approach`` m/s (see the module docs)."""
    v = np.maximum(approach, 0.0)
    h = gap - (v * tau + v * v / (2.0 * accel))
    out: FloatArray = approach + tau * (h / tau - approach) / (tau + v / accel)
    return out


def safety_barrier(
    v: FloatArray,
    positions: FloatArray,
    obstacles: Obstacles,
    vehicle_radius: float,
    min_separation: float,
    motion: Motion,
    active: np.ndarray | None = None,
) -> FloatArray:
    """The least change to ENU velocity setpoints (n, 3) that keeps every vehicle able to
    stop before its keep-out distance to every obstacle and every other vehicle.

    ``motion`` is the model of where each vehicle's velocity is going; ``active`` (n,)
    marks the vehicles commanded, the others are only kept away from.
    """
    n = len(positions)
    on = np.ones(n, dtype=bool) if active is None else active
    moved, ahead = motion.ahead()
    there = positions + moved
    speed = float(np.max(np.linalg.norm(np.vstack([v, ahead]), axis=1), initial=0.0))
    stop = float(
        np.max(speed * motion.tau + speed * speed / (2.0 * motion.accel), initial=0.0)
    )
    idx: list[np.ndarray] = []  # per constraint: the vehicle, its unit normal, the least v·n
    units: list[FloatArray] = []
    least: list[FloatArray] = []

    def add(who: np.ndarray, normal: FloatArray, gap: FloatArray) -> None:
        approach = -np.einsum("ij,ij->i", ahead[who], normal)
        # A late tick holds the setpoint longer: the gap that travel may take is not there.
        gap = gap - np.maximum(approach, 0.0) * TICK_LATENESS_S
        bound = approach_bound(gap, approach, motion.tau[who], motion.accel[who])
        idx.append(who)
        units.append(normal)
        least.append(-bound)

    keep_o = vehicle_radius + OBSTACLE_MARGIN
    if len(obstacles):
        pi, pj = geometry.dense_pairs(n, len(obstacles))
        dist, normal = geometry.clearance(there, obstacles, pi, pj)
        near = (dist < keep_o + stop + REACH_MARGIN) & on[pi]
        add(pi[near], normal[near], dist[near] - keep_o)
    keep_s = min_separation + SEPARATION_MARGIN
    if n > 1:
        diff = there[:, None, :] - there[None, :, :]
        d = np.linalg.norm(diff, axis=2)
        ii, kk = np.nonzero(np.triu(d < keep_s + 2.0 * stop + REACH_MARGIN, 1))
        if len(ii):
            u = diff[ii, kk] / np.maximum(d[ii, kk], SAME_POINT)[:, None]
            share = np.where(on[ii] & on[kk], 0.5, 1.0)  # each takes half if both fly
            gap = share * (d[ii, kk] - keep_s)
            for a, sign, mask in ((ii, 1.0, on[ii]), (kk, -1.0, on[kk])):
                add(a[mask], sign * u[mask], gap[mask])
    if not idx:
        return v
    rows = np.concatenate(idx)
    if len(rows) == 0:
        return v
    return project_halfspaces(
        v,
        rows,
        np.concatenate(units),
        np.concatenate(least),
        passes=BARRIER_PASSES,
        tolerance=BARRIER_TOLERANCE,
    )
