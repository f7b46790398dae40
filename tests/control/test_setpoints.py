"""The setpoint law: cruise, slow-down, catch-up, acceleration limit, altitude floor and
geofence, the velocity barrier, yaw."""

from __future__ import annotations

import numpy as np
import pytest

from apf_mav.control.barrier import BARRIER_TIME_S, safety_barrier
from apf_mav.control.setpoints import ACCEL_LIMIT, enforce_limits, velocity_commands, yaw_degrees
from apf_mav.core.geometry import Obstacles
from apf_mav.mission import FlightConfig
from apf_mav.planner import Commands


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
    v = velocity_commands(_cmds(east, np.array([50.0, 0.2])), pos, cruising, flight, 0.0, 0.05,
                          followers=np.array([False, True]), leader=0)  # fmt: skip
    assert v[0] == pytest.approx([3.0, 0, 0])  # cruise
    assert 0 < v[1, 0] < 3.0  # a follower near its slot: less than the leader's speed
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
def test_barrier_keeps_off_obstacles_and_neighbours() -> None:
    obs = Obstacles.from_specs([_Cyl()])
    pos = np.array([[-1.4, 0.0, 5.0], [-1.4, 5.0, 5.0], [-1.4, 6.5, 5.0]])
    v = np.array([[3.0, 0, 0], [0, 3.0, 0], [0, -3.0, 0]])
    out = safety_barrier(v, pos, obs, 0.2, 1.5)
    # 0.4 m from the cylinder, keep 0.5: pushed out at 0.1 m / BARRIER_TIME_S
    assert out[0, 0] == pytest.approx(-0.1 / BARRIER_TIME_S)
    # 1.5 m apart, keep 1.8: each backs off at half of 0.3 m / BARRIER_TIME_S
    half = 0.5 * 0.3 / BARRIER_TIME_S
    assert out[1, 1] == pytest.approx(-half) and out[2, 1] == pytest.approx(half)


class _Cyl:
    type = "cylinder"
    center = (0.0, 0.0)
    radius = 1.0
    height = 20.0


@pytest.mark.timeout(10)
def test_yaw_policy() -> None:
    fixed = FlightConfig(yaw="fixed")
    track = FlightConfig(yaw="along_track")
    assert yaw_degrees(np.array([1.0, 0, 0]), 0.0, fixed) == 0.0
    assert yaw_degrees(np.array([1.0, 0, 0]), 0.0, track) == pytest.approx(90.0)  # east
    assert yaw_degrees(np.array([0.0, 1.0, 0]), 0.0, track) == pytest.approx(0.0)  # north
    assert yaw_degrees(np.array([0.0, 0.0, 1]), 33.0, track) == 33.0  # climbing: keep
