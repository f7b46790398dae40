"""The setpoint law: cruise, slow-down, catch-up, acceleration limit, altitude floor and
geofence, the velocity barrier, yaw."""

from __future__ import annotations

import numpy as np
import pytest

from apf_mav.control.barrier import (
    JOINT_MARGIN,
    LATE_TICK_S,
    TICK_LATENESS_S,
    Lag,
    Motion,
    approach_bound,
    safety_barrier,
)
from apf_mav.control.response import ResponseFit
from apf_mav.control.setpoints import ACCEL_LIMIT, enforce_limits, velocity_commands, yaw_degrees
from apf_mav.core.geometry import Obstacles
from apf_mav.mission import FlightConfig
from apf_mav.planner import Commands
from tests.control.airframes import COPTER, MOCK, PX4, Cylinder


def _cmds(direction: np.ndarray, rho: np.ndarray) -> Commands:
    n = len(rho)
    return Commands(
        direction=direction, step_length=np.minimum(0.1, rho), force=direction,
        potential=np.zeros(n), targets=np.zeros((n, 3)), goal_distance=rho,
        escape=np.zeros(n, dtype=np.intp),
    )  # fmt: skip


@pytest.mark.timeout(10)
def test_setpoints_cruise_slow_down_catch_up_and_accelerate_gently() -> None:
    flight = FlightConfig(geofence=None)
    east = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    pos = np.array([[0.0, 0, 10], [-3.0, 0, 10]])
    cruising = np.array([[3.0, 0, 0], [3.0, 0, 0]])
    v = velocity_commands(_cmds(east, np.array([50.0, 0.2])), pos, cruising, flight, 0.0, 1.0,
                          followers=np.array([False, True]), leader=0)  # fmt: skip
    assert v[0] == pytest.approx([3.0, 0, 0])  # cruise
    # a follower 0.2 m behind its slot: the leader's velocity and 0.2 m/s more to close in
    assert v[1] == pytest.approx([3.2, 0, 0])
    # at its slot while the leader turns north: the leader's velocity, whatever way the
    # slot's direction points (it cannot lag behind, nor overshoot, a slot it sits on)
    north = np.array([[0.0, 3.0, 0], [0.0, 3.0, 0]])
    on = velocity_commands(_cmds(east, np.array([50.0, 0.0])), pos, north, flight, 0.0, 1.0,
                           followers=np.array([False, True]), leader=0)  # fmt: skip
    assert on[1] == pytest.approx([0.0, 3.0, 0])
    # its closing speed is no more than it can brake from at DECEL: √(2 · 1.5 · 5) at 5 m
    behind = velocity_commands(_cmds(east, np.array([50.0, 5.0])), pos, np.zeros((2, 3)),
                               flight, 0.0, 10.0, followers=np.array([False, True]),
                               leader=0)  # fmt: skip
    assert behind[1] == pytest.approx([np.sqrt(15.0), 0, 0])
    far = velocity_commands(_cmds(east, np.array([50.0, 5.0])), pos, cruising, flight, 0.0, 1.0,
                            followers=np.array([False, True]), leader=0)  # fmt: skip
    assert far[1, 0] == pytest.approx(flight.max_speed)  # catching up, capped at max_speed
    near = velocity_commands(_cmds(east, np.array([0.3, 0.0])), pos, np.zeros((2, 3)), flight,
                             0.0, 1.0, followers=None, leader=0)  # fmt: skip
    assert near[0, 0] == pytest.approx(0.3)  # slow-down: FINISH_GAIN × distance
    start = velocity_commands(_cmds(east, np.array([50.0, 50.0])), pos, np.zeros((2, 3)),
                              flight, 0.0, 0.05, followers=None, leader=0)  # fmt: skip
    assert np.linalg.norm(start, axis=1) == pytest.approx([ACCEL_LIMIT * 0.05] * 2)


@pytest.mark.timeout(10)
def test_min_altitude_and_geofence_on_every_command() -> None:
    flight = FlightConfig()  # fence -20..120 × -20..120 × 0..80, min_altitude 1
    pos = np.array([[0.0, 0, 1.5], [0, 0, 0.5], [119.5, 0, 10], [0, -25, 10]])
    down = np.tile([0.0, 0, -3.0], (4, 1))
    out = enforce_limits(down, pos, flight, 0.0)
    assert out[0, 2] == pytest.approx(-0.5)  # may close the 0.5 m to the floor in 1 s
    assert out[1, 2] == pytest.approx(0.5)  # below the floor: climbs back
    east_south = np.tile([3.0, -3.0, 0.0], (4, 1))
    out = enforce_limits(east_south, pos, flight, 0.0)
    assert out[2, 0] == pytest.approx(0.5)
    assert out[3, 1] == pytest.approx(5.0)  # outside the fence: straight back in


@pytest.mark.timeout(10)
def test_barrier_backs_off_inside_the_keep_out_and_lets_the_rest_be() -> None:
    """At rest: 0.4 m from the cylinder (keep 0.5) the setpoint turns outward at
    0.1 m / τ; two vehicles 1.5 m apart (keep 1.8, 2.1 flown jointly) each back off by
    half of that gap; a vehicle far from everything keeps its setpoint."""
    obs = Obstacles.from_specs([Cylinder()])
    pos = np.array([[-1.4, 0.0, 5.0], [-1.4, 5.0, 5.0], [-1.4, 6.5, 5.0], [30.0, 30.0, 5.0]])
    v = np.array([[3.0, 0, 0], [0, 3.0, 0], [0, -3.0, 0], [1.0, 2.0, 0.5]])
    lag = Lag(0.0, 0.5, 3.0)
    out = safety_barrier(v, pos, obs, 0.2, 1.5, Motion.start([lag] * 4, 0.05))
    assert out[0, 0] == pytest.approx(-0.1 / lag.tau)
    half = 0.5 * (0.3 + JOINT_MARGIN) / lag.tau
    assert out[1, 1] == pytest.approx(-half) and out[2, 1] == pytest.approx(half)
    assert out[3] == pytest.approx(v[3])


@pytest.mark.timeout(10)
def test_approach_bound_stops_in_the_gap_and_backs_off_past_it() -> None:
    tau, accel = np.array([0.45]), np.array([2.5])
    # at rest, the bound is the gap's own pace: h / τ
    assert approach_bound(np.array([1.0]), np.array([0.0]), tau, accel) == pytest.approx(1 / 0.45)
    # approaching exactly as fast as still stops in the gap (h = 0): the bound is the
    # command under which h stays 0, ḣ = −v − S'(v)·(c − v)/τ with S'(v) = τ + v/a
    v = 2.0
    gap = v * 0.45 + v * v / 5.0
    c = approach_bound(np.array([gap]), np.array([v]), tau, accel)[0]
    assert -v - (0.45 + v / 2.5) * (c - v) / 0.45 == pytest.approx(0.0, abs=1e-12)
    assert 0 < c < v  # decelerating, not stopping dead
    # faster than that: brake harder; inside the keep-out distance at rest: back off
    faster = approach_bound(np.array([gap]), np.array([v + 0.5]), tau, accel)[0]
    assert faster < c
    assert approach_bound(np.array([-0.3]), np.array([0.0]), tau, accel)[0] == pytest.approx(
        -0.3 / 0.45
    )


@pytest.mark.timeout(10)
def test_the_motion_model_follows_the_lag_and_its_dead_time() -> None:
    m = Motion.start([Lag(0.1, 0.5, 100.0)], 0.05)  # dead time: 2 ticks
    for _ in range(2):
        m = m.sent(np.array([[1.0, 0.0, 0.0]]))
    assert m.velocity[0, 0] == pytest.approx(0.0)  # still dead time
    m = m.sent(np.array([[1.0, 0.0, 0.0]]))
    assert m.velocity[0, 0] == pytest.approx(0.1)  # one tick of the lag: dt / τ
    moved, ahead = m.ahead()
    assert ahead[0, 0] > m.velocity[0, 0] and moved[0, 0] > 0


@pytest.mark.timeout(10)
def test_the_fleet_is_predicted_as_each_vehicle_alone() -> None:
    """Unlike dead times in one fleet: each vehicle's prediction to when its setpoint takes
    effect is the one a model of that vehicle alone makes, from the same setpoints."""
    lags = [Lag(0.33, 0.45, 2.5), Lag(0.0, 0.35, 3.0), Lag(0.1, 0.75, 2.5)]
    rng = np.random.default_rng(3)
    fleet = Motion.start(lags, 0.05)
    alone = [Motion.start([g], 0.05) for g in lags]
    for _ in range(12):
        sent = rng.normal(0.0, 3.0, (3, 3))
        fleet = fleet.sent(sent)
        alone = [m.sent(sent[i : i + 1]) for i, m in enumerate(alone)]
    moved, ahead = fleet.ahead()
    for i, m in enumerate(alone):
        own_moved, own_ahead = m.ahead()
        assert moved[i] == pytest.approx(own_moved[0], abs=1e-12)
        assert ahead[i] == pytest.approx(own_ahead[0], abs=1e-12)
    assert np.abs(moved[0]).sum() > 0 and not np.any(moved[1])  # no dead time: here now


def _fly(
    truth: Lag,
    model: Lag,
    start: float = 10.0,
    speed: float = 5.0,
    late_every: int = 0,
    late_s: float = 0.0,
    fit: bool = False,
) -> float:
    """A vehicle with the ``truth`` response (dead time, first-order lag, acceleration limit,
    simulated at 100 Hz) flies straight at a cylinder at ``speed`` from ``start`` m, the
    barrier planning with ``model`` at 20 Hz; its least clearance. Every ``late_every``-th
    tick comes ``late_s`` late (a busy machine), the model run on for it as the flight
    does. ``fit``: the barrier plans with the lag fitted to the velocities, as the flight
    does (apf_mav.control.response)."""
    obs = Obstacles.from_specs([Cylinder()])
    period, dt = 0.05, 0.01
    x = np.array([[-1.0 - start, 0.0, 5.0]])
    v = np.zeros((1, 3))
    queue: list[np.ndarray] = []
    motion = Motion.start([model], period)
    response = ResponseFit.start([model], period)
    cmd = np.zeros((1, 3))
    least = float("inf")
    tick, next_at, sent_at = 0, 0, None
    for k in range(round(15.0 / dt)):
        if k >= next_at:
            if sent_at is not None and (k - sent_at) * dt - period > LATE_TICK_S:
                motion = motion.later((k - sent_at) * dt - period)
                response = response.later((k - sent_at) * dt - period)
            if fit:
                response = response.observed(v, np.ones(1, dtype=bool))
                motion = motion.with_tau(response.tau)
            cmd = safety_barrier(np.array([[speed, 0.0, 0.0]]), x, obs, 0.2, 1.5, motion)
            motion = motion.sent(cmd)
            response = response.sent(cmd)
            sent_at, tick = k, tick + 1
            wait = period + (late_s if late_every and tick % late_every == 0 else 0.0)
            next_at = k + round(wait / dt)
        queue.append(cmd)
        target = queue.pop(0) if len(queue) > round(truth.dead_time / dt) else np.zeros((1, 3))
        v = v + np.clip((target - v) / truth.tau, -truth.accel, truth.accel) * dt
        x = x + v * dt
        least = min(least, float(-x[0, 0] - 1.0))
    return least


@pytest.mark.timeout(30)
@pytest.mark.parametrize("lag", [PX4, COPTER, MOCK], ids=["px4", "arducopter", "mock"])
def test_a_lagging_airframe_stops_at_the_keep_out_distance(lag: Lag) -> None:
    """Closed loop, the barrier knowing the airframe: straight at a cylinder at 5 m/s from
    10 m, it stops at keep = vehicle_radius + OBSTACLE_MARGIN (0.5 m), within centimetres."""
    least = _fly(lag, lag)
    assert 0.5 - 0.03 < least < 0.5 + 0.1


@pytest.mark.timeout(30)
def test_an_airframe_slower_than_planned_still_keeps_off() -> None:
    """A slower airframe than the model (more dead time, more lag, less deceleration) eats
    into the margin but not into the vehicle; one faster than planned stops early."""
    slower = Lag(0.2, 1.0, 2.0)
    assert _fly(slower, PX4) > 0.2
    assert _fly(MOCK, PX4) > 0.5 - 0.03


@pytest.mark.timeout(30)
def test_an_airframe_slower_than_planned_is_fitted_and_keeps_its_margin() -> None:
    """CI's loaded PX4 SIH (τ 1.15 s, 0.2 s dead time) planned as PX4 on a quiet machine:
    from 25 m at 3 m/s it goes 0.1 m or more into the 0.5 m keep-out; with the lag fitted
    to its velocity on the way in (the extra dead time folded into τ), it stops short of
    the keep-out, by less than 0.3 m."""
    loaded = Lag(0.2, 1.15, 2.5)
    planned = _fly(loaded, PX4, start=25.0, speed=3.0)
    fitted = _fly(loaded, PX4, start=25.0, speed=3.0, fit=True)
    print(f"least clearance planned as PX4 {planned:.3f} m, fitted {fitted:.3f} m")
    assert planned < 0.5 - 0.1
    assert 0.5 - 0.03 < fitted < 0.5 + 0.3


@pytest.mark.timeout(30)
@pytest.mark.parametrize("lag", [PX4, COPTER], ids=["px4", "arducopter"])
def test_late_ticks_do_not_eat_the_keep_out_distance(lag: Lag) -> None:
    """A busy machine: every third tick comes late by almost the watchdog's grace (the
    setpoint before it flown that much longer). The barrier plans for that travel and runs
    its model on through the wait: the vehicle still stops at the keep-out distance."""
    late = TICK_LATENESS_S - 0.02
    least = _fly(lag, lag, late_every=3, late_s=late)
    assert 0.5 - 0.03 < least < 0.5 + 0.3
    # later than the budget (the watchdog's case: it zeroes the setpoints) goes deeper
    assert _fly(lag, lag, late_every=3, late_s=4 * TICK_LATENESS_S) < 0.5 - 0.05


@pytest.mark.timeout(30)
def test_planning_with_the_wrong_lag_goes_deeper() -> None:
    """What the per-autopilot response buys: planned with the mock's quick response,
    ArduCopter's lag takes the vehicle well inside the keep-out distance."""
    assert _fly(COPTER, Lag(0.0, 0.1, 6.0)) < 0.5 - 0.2


@pytest.mark.timeout(10)
def test_yaw_policy() -> None:
    fixed = FlightConfig(yaw="fixed")
    track = FlightConfig(yaw="along_track")
    assert yaw_degrees([1.0, 0, 0], 0.0, fixed) == 0.0
    assert yaw_degrees([1.0, 0, 0], 0.0, track) == pytest.approx(90.0)  # east
    assert yaw_degrees([0.0, 1.0, 0], 0.0, track) == pytest.approx(0.0)  # north
    assert yaw_degrees([0.0, 0.0, 1], 33.0, track) == 33.0  # climbing: keep


@pytest.mark.timeout(10)
def test_feed_forward_none_escaping_the_measured_velocity_of_another_companions_leader() -> None:
    """A follower climbing out of a trap flies straight up, not on with its leader; under a
    leader another companion commands (``fly --vehicle``) the leader's setpoint here is only
    this process's guess: the follower flies on with the leader's measured velocity, or,
    not given one, its speed along the planner's direction."""
    flight = FlightConfig(geofence=None)
    pos = np.array([[0.0, 0, 10], [-3.0, 0, 10]])
    east = np.array([[3.0, 0, 0], [3.0, 0, 0]])
    up = np.array([[1.0, 0, 0], [0.0, 0, 1.0]])
    cmds = _cmds(up, np.array([50.0, 2.0]))
    climbing = Commands(
        direction=cmds.direction, step_length=cmds.step_length, force=cmds.force,
        potential=cmds.potential, targets=cmds.targets, goal_distance=cmds.goal_distance,
        escape=np.array([0, 4], dtype=np.intp),
    )  # fmt: skip
    v = velocity_commands(climbing, pos, east, flight, 0.0, 10.0,
                          followers=np.array([False, True]), leader=0)  # fmt: skip
    assert v[1] == pytest.approx([0.0, 0.0, 3.0 + 2.0])  # |v_leader| + 1/s × 2 m, straight up
    fed = velocity_commands(cmds, pos, east, flight, 0.0, 10.0,
                            followers=np.array([False, True]), leader=0)  # fmt: skip
    assert fed[1] == pytest.approx([3.0, 0.0, 2.0])  # not escaping: the leader's, and up
    elsewhere = Motion.start([MOCK] * 2, 0.05, sent_here=[False, True])
    other = velocity_commands(cmds, pos, east, flight, 0.0, 10.0, followers=np.array([False, True]),
                              leader=0, motion=elsewhere)  # fmt: skip
    assert other[1] == pytest.approx([0.0, 0.0, 3.0 + 2.0])
    measured = velocity_commands(cmds, pos, east, flight, 0.0, 10.0,
                                 followers=np.array([False, True]), leader=0, motion=elsewhere,
                                 leader_velocity=np.array([2.0, 1.0, 0.0]))  # fmt: skip
    assert measured[1] == pytest.approx([2.0, 1.0, 2.0])  # the leader's as measured, and up
    assert measured[0] == pytest.approx(other[0])  # the leader's own setpoint: unchanged
