"""The pure parts of the flight: frames, setpoint shaping and limits, quirks, the .tlog."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from apf_mav.flight import (
    ACCEL_LIMIT,
    BARRIER_TIME_S,
    enforce_limits,
    safety_barrier,
    velocity_commands,
    yaw_degrees,
)
from apf_mav.geometry import Obstacles
from apf_mav.link import ARDUPILOT, PX4, autopilot_for, enu_to_ned, ned_to_enu
from apf_mav.mission import FlightConfig
from apf_mav.planner import Commands
from apf_mav.tlog import TlogWriter, read_tlog


@pytest.mark.timeout(10)
def test_enu_ned_both_ways() -> None:
    assert enu_to_ned((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)  # east 1, north 2, up 3
    assert ned_to_enu((2.0, 1.0, -3.0)) == (1.0, 2.0, 3.0)
    rng = np.random.default_rng(1234)
    for v in rng.normal(size=(20, 3)):
        assert ned_to_enu(enu_to_ned(v)) == pytest.approx(tuple(v))
        assert enu_to_ned(ned_to_enu(v)) == pytest.approx(tuple(v))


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


@pytest.mark.timeout(10)
def test_autopilot_quirks_from_heartbeat() -> None:
    assert autopilot_for(12) is PX4 and autopilot_for(3) is ARDUPILOT and autopilot_for(0) is PX4
    assert PX4.mode_name(6 << 16) == "OFFBOARD"
    assert PX4.mode_name((4 << 16) | (3 << 24)) == "HOLD"
    assert PX4.mode_name((4 << 16) | (6 << 24)) == "LAND"
    assert ARDUPILOT.mode_name(4) == "GUIDED"
    params = dict((n, v) for n, v, _ in PX4.failsafe_params(FlightConfig(on_abort="hold"),
                                                             (0.0, 0.0), 0.0))  # fmt: skip
    assert params["COM_OBL_RC_ACT"] == 5 and params["NAV_DLL_ACT"] == 1
    land = dict((n, v) for n, v, _ in PX4.failsafe_params(FlightConfig(), (0.0, 0.0), 0.0))
    assert land["COM_OBL_RC_ACT"] == 4 and land["NAV_DLL_ACT"] == 3
    assert land["GF_MAX_HOR_DIST"] >= math.hypot(120, 120)


@pytest.mark.timeout(10)
def test_tlog_roundtrip_and_mavutil_reads_it(tmp_path: Path) -> None:
    path = tmp_path / "f.tlog"
    with TlogWriter(path, 245) as log:
        fields = {"lat": 473977420, "lon": 85455940, "alt": 488000, "relative_alt": 0,
                  "time_boot_ms": 1020, "vx": 1, "vy": 2, "vz": 3, "hdg": 0}  # fmt: skip
        assert log.write_fields(1_000_000, 2, 1, "GLOBAL_POSITION_INT", fields)
        assert log.write_fields(1_000_001, 2, 1, "STATUSTEXT", {"severity": 6, "text": "hi"})
        assert not log.write_fields(1_000_002, 2, 1, "NO_SUCH_MESSAGE", {})
        log.setpoint(2, (1.0, 2.0, -0.5), 0.25)
        log.debug_vect("apf2", 1.0, 2.0, 3.0)
        log.named_value("min_sep", 2.5)
        log.statustext("x" * 120)
    got = list(read_tlog(path))
    kinds = [(m.get_type(), m.get_srcSystem()) for _, m in got]
    assert kinds[:2] == [("GLOBAL_POSITION_INT", 2), ("STATUSTEXT", 2)]
    assert ("SET_POSITION_TARGET_LOCAL_NED", 245) in kinds
    assert sum(k == ("STATUSTEXT", 245) for k in kinds) == 3  # 120 characters: 3 chunks
    assert got[0][0] == 1_000_000 and got[0][1].lat == 473977420 and got[0][1].vz == 3
    sp = next(m for _, m in got if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED")
    assert (sp.vx, sp.vy, sp.vz, sp.type_mask, sp.target_system) == (1.0, 2.0, -0.5, 0x9C7, 2)
    conn = mavutil.mavlink_connection(str(path))  # what mavlogdump.py uses
    try:
        seen = []
        while (m := conn.recv_match()) is not None:
            seen.append(m.get_type())
    finally:
        conn.close()
    assert seen.count("GLOBAL_POSITION_INT") == 1 and "DEBUG_VECT" in seen


def test_referee_contacts_make_a_one_line_problem() -> None:
    from apf_mav.flight import _referee_contacts

    clean = {"collisions": 0, "errors": [], "vehicles": [{"system_id": 1, "contacts": []}]}
    assert _referee_contacts(clean) == ""
    assert _referee_contacts(None) == ""
    hit = {
        "collisions": 1,
        "errors": [],
        "vehicles": [
            {
                "system_id": 4,
                "contacts": [
                    {
                        "time": 27.5,
                        "system_id": 4,
                        "other": "obstacle 0 (cylinder)",
                        "distance": 0.1974,
                        "position": [12.0, 12.6, 22.3],
                    }
                ],
            }
        ],
    }
    line = _referee_contacts(hit)
    assert line == ("1 problem(s): system 4 touched obstacle 0 (cylinder) (0.197 m) at t = 27.5 s")
    assert "\n" not in line
