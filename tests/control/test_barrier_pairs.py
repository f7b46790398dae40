"""The separation barrier between vehicles, closed loop. Two commanded vehicles that follow
their setpoints alike are held jointly, on their relative motion, with JOINT_MARGIN more
room; any other pair as before, each keeping its stopping distance within half the gap as
if the other stood still. min_separation holds when the one ahead brakes hard, when two meet
head-on, when the one ahead is stopped by a cylinder, and in a crowd crossing at random; a
column at one speed is not slowed.

An earlier reciprocal rule split each pair's budget between the two in advance, and in the
crowd crossing below brought two vehicles with PX4's lag to 0.65 m: a vehicle pushed by
one neighbour and held by another got constraints no setpoint met. The joint constraint
moves both vehicles of the pair in one projection instead, so there is always a setpoint
that meets them; what its credit for the other's motion costs in the crowd (0.13 m at
worst, seeds 0–39) is what JOINT_MARGIN pays for."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from apf_mav.control.barrier import (
    JOINT_MARGIN,
    SEPARATION_MARGIN,
    Lag,
    Motion,
    safety_barrier,
)
from apf_mav.core.geometry import FloatArray, Obstacles
from tests.control.airframes import COPTER, MOCK, PX4, Cylinder

LAGS = {"px4": PX4, "arducopter": COPTER, "mock": MOCK}
MIN_SEPARATION = 1.5
RADIUS = 0.2

#: The nominal setpoints of each 20 Hz tick, from the tick's time (s) and the positions.
Nominal = Callable[[float, FloatArray], FloatArray]


def _fly(
    lags: list[Lag],
    start: FloatArray,
    nominal: Nominal,
    seconds: float,
    obstacles: Obstacles | None = None,
    active: np.ndarray | None = None,
    sent_here: list[bool] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Vehicles with the ``lags`` response (dead time, first-order lag, acceleration limit,
    simulated at 100 Hz, the barrier planning with the same lags at 20 Hz); the least
    distance between each pair over the flight (n, n) and each vehicle's path (n,)."""
    obs = Obstacles.from_specs([]) if obstacles is None else obstacles
    period, dt = 0.05, 0.01
    n = len(lags)
    x = np.array(start, dtype=float)
    v = np.zeros((n, 3))
    queues: list[list[FloatArray]] = [[] for _ in range(n)]
    motion = Motion.start(lags, period, sent_here)
    cmd = np.zeros((n, 3))
    least = np.full((n, n), np.inf)
    path = np.zeros(n)
    per_tick = round(period / dt)
    for k in range(round(seconds / dt)):
        if k % per_tick == 0:
            want = nominal(k * dt, x)
            cmd = safety_barrier(want, x, obs, RADIUS, MIN_SEPARATION, motion, active)
            motion = motion.sent(cmd)
        for i, lag in enumerate(lags):
            queues[i].append(cmd[i])
            delay = round(lag.dead_time / dt)
            target = queues[i].pop(0) if len(queues[i]) > delay else np.zeros(3)
            dv = (target - v[i]) / lag.tau * dt
            mag = float(np.linalg.norm(dv))
            cap = lag.accel * dt
            v[i] = v[i] + (dv * cap / mag if mag > cap else dv)
        step = v * dt
        x = x + step
        path += np.linalg.norm(step, axis=1)
        d = np.linalg.norm(x[:, None] - x[None], axis=2)
        np.fill_diagonal(d, np.inf)
        least = np.minimum(least, d)
    return least, path


def _along(t: float, x: FloatArray) -> FloatArray:
    """Both vehicles asked for 5 m/s east, all the time."""
    return np.tile([5.0, 0.0, 0.0], (2, 1))


def _column(spacing: float) -> FloatArray:
    """Two vehicles in a column along east, ``spacing`` m apart, the first one ahead."""
    return np.array([[spacing, 0.0, 5.0], [0.0, 0.0, 5.0]])


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    "lead,behind",
    [(PX4, PX4), (COPTER, COPTER), (MOCK, MOCK), (MOCK, COPTER), (COPTER, MOCK),
     (COPTER, Lag(0.33, 0.35, 3.0))],
    ids=["px4", "arducopter", "mock", "mock-ahead-arducopter-behind",
         "arducopter-ahead-mock-behind", "unlike-lags-one-dead-time"],
)  # fmt: skip
def test_the_one_ahead_stopping_dead_does_not_bring_the_one_behind_in(
    lead: Lag, behind: Lag
) -> None:
    """Both asked for 5 m/s in a column 3 m apart, then the one ahead to stop dead while
    the one behind is still asked for 5 m/s: the barrier brakes it short of the keep-out
    distance, with like and unlike airframes."""
    def stop_ahead(t: float, x: FloatArray) -> FloatArray:
        out = np.tile([5.0, 0.0, 0.0], (2, 1))
        if t >= 4.0:
            out[0] = 0.0
        return out

    least, path = _fly([lead, behind], _column(3.0), stop_ahead, 12.0)
    assert least[0, 1] >= MIN_SEPARATION + SEPARATION_MARGIN - 0.05, least[0, 1]
    assert path[1] > 10.0  # it flew


@pytest.mark.timeout(30)
@pytest.mark.parametrize("lag", list(LAGS.values()), ids=list(LAGS))
def test_a_column_at_one_speed_is_not_slowed(lag: Lag) -> None:
    """Both asked for 5 m/s in a column 3 m apart: the one behind keeps the pace, since
    the pair does not close (standing-still halves had it fly 57–72 % as far)."""
    least, path = _fly([lag, lag], _column(3.0), _along, 10.0)
    assert path[1] == pytest.approx(path[0], rel=0.01), path
    assert path[0] > 40.0 and least[0, 1] >= 3.0 - 0.01, (path, least[0, 1])


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    "lags,sent_here",
    [([MOCK, COPTER], None), ([PX4, PX4], [False, True])],
    ids=["unlike-airframes", "the-one-ahead-another-companions"],
)
def test_a_column_not_held_jointly_falls_back(
    lags: list[Lag], sent_here: list[bool] | None
) -> None:
    """The column again, its pair not held jointly: a mock vehicle ahead of an ArduCopter
    (different dead times), or the one ahead commanded by another companion (its setpoints
    computed here, not sent). The one behind keeps its own stopping distance within half
    the gap and falls back."""
    least, path = _fly(lags, _column(3.0), _along, 10.0, sent_here=sent_here)
    assert path[1] < 0.8 * path[0], path
    assert least[0, 1] >= 3.0 - 0.01


@pytest.mark.timeout(30)
@pytest.mark.parametrize("lag", list(LAGS.values()), ids=list(LAGS))
def test_head_on_both_stop_at_the_keep_out_distance(lag: Lag) -> None:
    """Face to face 20 m apart, each asked for 5 m/s at the other: they stop at
    min_separation + SEPARATION_MARGIN + JOINT_MARGIN (a pair flown jointly), within
    centimetres."""
    start = np.array([[0.0, 0.0, 5.0], [20.0, 0.0, 5.0]])

    def at_each_other(t: float, x: FloatArray) -> FloatArray:
        return np.array([[5.0, 0.0, 0.0], [-5.0, 0.0, 0.0]])

    least, _ = _fly([lag, lag], start, at_each_other, 10.0)
    keep = MIN_SEPARATION + SEPARATION_MARGIN + JOINT_MARGIN
    assert keep - 0.05 < least[0, 1] < keep + 0.2, least[0, 1]


@pytest.mark.timeout(30)
@pytest.mark.parametrize("lag", [PX4, COPTER], ids=["px4", "arducopter"])
def test_a_cylinder_stopping_the_one_ahead_keeps_both_margins(lag: Lag) -> None:
    """The column at 5 m/s straight at a cylinder, both still asked for 5 m/s: the one
    ahead stops at the cylinder's keep-out, the one behind at the pair's."""
    obstacles = Obstacles.from_specs([Cylinder()])

    start = _column(3.0) - np.array([40.0, 0.0, 0.0])
    least, _ = _fly([lag, lag], start, _along, 14.0, obstacles)
    assert least[0, 1] >= MIN_SEPARATION + SEPARATION_MARGIN - 0.1, least[0, 1]


@pytest.mark.timeout(30)
def test_a_vehicle_not_commanded_is_kept_off_as_if_standing_still() -> None:
    """The one ahead is not commanded (holding, another companion's): the one behind, at
    5 m/s, keeps all of the gap to it, though it flies away."""
    active = np.array([False, True])
    _, path = _fly([PX4, PX4], _column(3.0), _along, 6.0, active=active)
    assert path[0] > 20.0 and path[1] < 0.7 * path[0], path


@pytest.mark.timeout(60)
@pytest.mark.parametrize("lag", list(LAGS.values()), ids=list(LAGS))
@pytest.mark.parametrize("seed", [6, 21, 23, 8, 28, 39])
def test_a_crowd_crossing_at_random_keeps_min_separation(seed: int, lag: Lag) -> None:
    """Ten vehicles alike, scattered over 30 m × 30 m, each asked for 5 m/s straight at
    another one's start: paths cross everywhere at once, and nobody comes within the
    keep-out distance (seeds 6, 21 and 23 took the split reciprocal rule to 0.65–1.34 m;
    8, 28 and 39 took the joint rule without JOINT_MARGIN to 1.67–1.75 m)."""
    rng = np.random.default_rng(seed)
    n = 10
    start = np.column_stack([rng.uniform(-15.0, 15.0, (n, 2)), np.full(n, 5.0)])
    targets = start[rng.permutation(n)] + rng.normal(0.0, 1.0, (n, 3)) * [1.0, 1.0, 0.0]

    def crossing(t: float, x: FloatArray) -> FloatArray:
        d = targets - x
        r = np.linalg.norm(d, axis=1, keepdims=True)
        out: FloatArray = d / np.maximum(r, 1e-9) * np.minimum(5.0, r)
        return out

    least, path = _fly([lag] * n, start, crossing, 15.0)
    assert least.min() >= MIN_SEPARATION + SEPARATION_MARGIN - 0.05, least.min()
    assert path.sum() > 5.0 * n  # they flew
