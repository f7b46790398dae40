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

which is negative — back off — once h is. Obstacles keep vehicle_radius + OBSTACLE_MARGIN.
Two vehicles keep min_separation + SEPARATION_MARGIN:

- both commanded, their setpoints sent by this process, and following them alike (one
  dead time, lag and deceleration): one constraint on their *relative* motion, v and c
  the pair's approach and their two setpoints' difference, over the whole gap less
  JOINT_MARGIN, met by moving both setpoints (a column flying at one speed does not
  close, so it is not slowed);
- otherwise each commanded one takes the other as standing still, within half of the
  gap (all of it when the other is not commanded: holding). A peer that another
  companion commands (``fly --vehicle``) is never held jointly: the two halves of a joint
  correction are computed from two views the radio has made differ, so they need not add
  up.

The constraints are met by the least change to the setpoints
(:func:`~apf_mav.core.projection.project_halfspaces`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from apf_mav.core import geometry
from apf_mav.core.geometry import FloatArray, IntArray, Obstacles
from apf_mav.core.jit import as_kernel_array as _c
from apf_mav.core.jit import kernel
from apf_mav.core.projection import project_halfspaces

__all__ = [
    "BARRIER_PASSES",
    "DEFAULT_LAG",
    "JOINT_MARGIN",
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
#: What a pair flown jointly keeps beyond SEPARATION_MARGIN (m): the relative rule credits
#: the other's motion, which cost up to 0.13 m of the margin in a crowd crossing at random.
JOINT_MARGIN = 0.3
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
    response : (n,) one number per distinct response (dead time, lag, deceleration):
        vehicles with the same number follow setpoints alike, sent by this process, and
        only two such can be held jointly (a vehicle whose setpoints another companion
        sends has a number of its own, −1 − its index)
    """

    velocity: FloatArray
    pending: FloatArray
    delay: np.ndarray
    tau: FloatArray
    accel: FloatArray
    period: float
    response: IntArray

    @classmethod
    def start(
        cls, lags: Sequence[Lag], period: float, sent_here: Sequence[bool] | None = None
    ) -> Motion:
        """Vehicles at rest with nothing sent yet, following setpoints as ``lags`` say, one
        setpoint every ``period`` s; ``sent_here`` (all if not given): the vehicles whose
        setpoints this process sends."""
        n = len(lags)
        delay = np.array([round(g.dead_time / period) for g in lags], dtype=np.intp)
        k = int(delay.max(initial=0)) + 1
        tau = np.array([g.tau for g in lags], dtype=float)
        accel = np.array([g.accel for g in lags], dtype=float)
        alike = np.unique(np.column_stack([delay, tau, accel]), axis=0, return_inverse=True)[1]
        here = np.ones(n, dtype=bool) if sent_here is None else np.array(sent_here, dtype=bool)
        return cls(
            velocity=np.zeros((n, 3)),
            pending=np.zeros((k, n, 3)),
            delay=delay,
            tau=tau,
            accel=accel,
            period=period,
            response=np.where(here, alike.reshape(-1), -1 - np.arange(n)).astype(np.intp),
        )

    def _step(
        self, velocity: FloatArray, target: FloatArray, dt: float | None = None
    ) -> FloatArray:
        """One tick (or ``dt`` s) of the lag toward ``target`` (n, 3), acceleration-limited."""
        dt = self.period if dt is None else dt
        gain = np.minimum(dt / self.tau, 1.0)
        ones = np.ones(len(velocity), dtype=np.intp)
        return _lag_steps(_c(velocity), _c(target[None]), ones, gain, self.accel * dt)[0]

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
        after = replace(self, pending=pending)
        return replace(after, velocity=after._step(self.velocity, after._effective(0)))

    def later(self, seconds: float) -> Motion:
        """The model ``seconds`` further on with nothing new sent: a late tick, whose wait
        the vehicles spent closing on the setpoint in effect (the flight calls it when a
        tick starts more than :data:`LATE_TICK_S` after its period)."""
        if seconds <= 0.0:
            return self
        return replace(self, velocity=self._step(self.velocity, self._effective(0), seconds))

    def with_tau(self, tau: FloatArray) -> Motion:
        """The model with each vehicle's lag ``tau`` (n,) s: the fitted one
        (:class:`~apf_mav.control.response.ResponseFit`), its velocity kept."""
        return replace(self, tau=np.array(tau, dtype=float))

    def ahead(self) -> tuple[FloatArray, FloatArray]:
        """Each vehicle when a setpoint sent now takes effect (its dead time on): (n, 3)
        displacement from now and (n, 3) velocity then."""
        longest = int(self.delay.max(initial=0))
        if longest == 0:
            return np.zeros_like(self.velocity), self.velocity
        # the setpoint each vehicle will be following at each tick of its dead time
        targets = self._effective(np.arange(1, longest + 1))  # (longest, n, 3)
        gain = np.minimum(self.period / self.tau, 1.0)
        velocity, moved = _lag_steps(
            _c(self.velocity), _c(targets), _c(self.delay, np.intp), gain,
            self.accel * self.period,
        )  # fmt: skip
        return moved * self.period, velocity


@kernel(
    "Tuple((float64[:, ::1], float64[:, ::1]))"
    "(float64[:, ::1], float64[:, :, ::1], intp[::1], float64[::1], float64[::1])"
)
def _lag_steps(
    velocity: FloatArray, targets: FloatArray, steps: IntArray, gain: FloatArray,
    cap: FloatArray,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Each vehicle i's velocity (n, 3) after ``steps[i]`` ticks of the first-order lag
    toward ``targets[t, i]`` (tick t), each tick's change ``gain[i]`` of the way there but
    at most ``cap[i]`` long; and the sum (n, 3) of its velocities after each tick."""
    v = velocity.copy()
    total = np.zeros_like(v)
    for i in range(len(v)):
        for t in range(steps[i]):
            d0 = (targets[t, i, 0] - v[i, 0]) * gain[i]
            d1 = (targets[t, i, 1] - v[i, 1]) * gain[i]
            d2 = (targets[t, i, 2] - v[i, 2]) * gain[i]
            mag = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            scale = min(cap[i] / max(mag, SAME_POINT), 1.0)
            v[i, 0] += d0 * scale
            v[i, 1] += d1 * scale
            v[i, 2] += d2 * scale
            total[i, 0] += v[i, 0]
            total[i, 1] += v[i, 1]
            total[i, 2] += v[i, 2]
    return v, total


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
    who: list[IntArray] = []  # per constraint: the vehicle, its unit normal, its gap
    units: list[FloatArray] = []
    gaps: list[FloatArray] = []
    keep_o = vehicle_radius + OBSTACLE_MARGIN
    if len(obstacles):
        pi, pj = geometry.dense_pairs(n, len(obstacles))
        dist, normal = geometry.clearance(there, obstacles, pi, pj)
        near = (dist < keep_o + stop + REACH_MARGIN) & on[pi]
        who.append(pi[near])
        units.append(normal[near])
        gaps.append(dist[near] - keep_o)
    others: list[IntArray] = [np.full(len(w), -1, dtype=np.intp) for w in who]
    if n > 1:
        keep_s = min_separation + SEPARATION_MARGIN
        w, o, u, g = _vehicle_pairs(_c(there), _c(on, np.bool_), motion.response,
                                    keep_s, keep_s + 2.0 * stop + REACH_MARGIN)  # fmt: skip
        who.append(w)
        others.append(o)
        units.append(u)
        gaps.append(g)
    rows = np.concatenate(who) if who else np.zeros(0, dtype=np.intp)
    if len(rows) == 0:
        return v
    other = np.concatenate(others)
    normal, gap = np.concatenate(units), np.concatenate(gaps)
    # the approach along each normal: of the vehicle, or of the pair (the other's velocity
    # subtracted) for a joint constraint
    relative = ahead[rows] - np.where((other >= 0)[:, None], ahead[other], 0.0)
    approach = -np.einsum("ij,ij->i", relative, normal)
    # A late tick holds the setpoint longer: the gap that travel may take is not there.
    gap = gap - np.maximum(approach, 0.0) * TICK_LATENESS_S
    # A pair held jointly follows alike (one response), each with its fitted lag: the
    # slower of the two plans the pair (a constraint of one vehicle: its own).
    tau = np.maximum(motion.tau[rows], motion.tau[np.where(other >= 0, other, rows)])
    bound = approach_bound(gap, approach, tau, motion.accel[rows])
    return project_halfspaces(
        v, rows, normal, -bound, passes=BARRIER_PASSES, tolerance=BARRIER_TOLERANCE,
        others=other,
    )  # fmt: skip


@kernel(
    "Tuple((intp[::1], intp[::1], float64[:, ::1], float64[::1]))"
    "(float64[:, ::1], boolean[::1], intp[::1], float64, float64)"
)
def _vehicle_pairs(
    there: FloatArray, on: np.ndarray, response: IntArray, keep: float, reach: float
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:  # fmt: skip
    """The constraints between the vehicles at ``there`` (n, 3) closer than ``reach``, for
    each pair (i < k, in row order):

    - both commanded, with one ``response`` (the same lag): one joint constraint on their
      relative motion, on i with k as the other, the normal away from k and all of the gap
      beyond ``keep`` + :data:`JOINT_MARGIN` (the two are moved together);
    - else one on i if ``on[i]``, then, after every pair's first, one on k if ``on[k]``:
      the other taken as standing still, each with half the gap when both are commanded
      (all of it when the other is not).

    Returns per constraint the vehicle, the other (−1: none), the unit normal away from
    the other and the gap."""
    n = len(there)
    first = np.empty(n * (n - 1) // 2, dtype=np.intp)
    second = np.empty_like(first)
    dist = np.empty(len(first))
    p = 0
    for i in range(n):
        for k in range(i + 1, n):
            d0 = there[i, 0] - there[k, 0]
            d1 = there[i, 1] - there[k, 1]
            d2 = there[i, 2] - there[k, 2]
            d = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if d < reach:
                first[p], second[p], dist[p] = i, k, d
                p += 1
    joint = np.empty(p, dtype=np.bool_)
    count = 0
    for q in range(p):
        i, k = first[q], second[q]
        joint[q] = on[i] and on[k] and response[i] == response[k]
        count += 1 if joint[q] else int(on[i]) + int(on[k])
    who = np.empty(count, dtype=np.intp)
    other = np.full(count, -1, dtype=np.intp)
    normal = np.empty((count, 3))
    gap = np.empty(count)
    c = 0
    for side in range(2):
        sign = 1.0 if side == 0 else -1.0
        for q in range(p):
            i, k = first[q], second[q]
            if joint[q] and side == 1:
                continue
            me = i if side == 0 else k
            if not on[me]:
                continue
            share = 0.5 if on[i] and on[k] else 1.0
            inv = sign / max(dist[q], SAME_POINT)
            who[c] = me
            if joint[q]:
                other[c] = k
            normal[c, 0] = (there[i, 0] - there[k, 0]) * inv
            normal[c, 1] = (there[i, 1] - there[k, 1]) * inv
            normal[c, 2] = (there[i, 2] - there[k, 2]) * inv
            gap[c] = dist[q] - keep - JOINT_MARGIN if joint[q] else share * (dist[q] - keep)
            c += 1
    return who, other, normal, gap
