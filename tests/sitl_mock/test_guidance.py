"""What each mode flies (:mod:`sitl_mock.guidance`), on the vehicle alone in simulated time."""

from __future__ import annotations

import math

import pytest

from sitl_mock.autopilot import (
    CMD_DO_SET_MODE,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    LandedState,
    Mode,
    Result,
)
from sitl_mock.dynamics import AirframeParams, PointMass
from sitl_mock.guidance import (
    FRAME_BODY_OFFSET_NED,
    FRAME_LOCAL_OFFSET_NED,
    Setpoint,
    stopping_point,
    toward,
)
from tests.sitl_mock.vehicle_helpers import POS_MASK, airborne, in_offboard, mode, run, sp_vel


def test_takeoff_reaches_mis_takeoff_alt_then_holds() -> None:
    v = airborne(MIS_TAKEOFF_ALT=7.0)
    run(v, 1.0)
    assert v.state.height() == pytest.approx(7.0, abs=0.05)
    assert v.landed_state is LandedState.IN_AIR


def test_velocity_tracking_with_time_constant() -> None:
    v = in_offboard()
    n0 = v.state.pos[0]
    run(v, 3.0, lambda x: sp_vel(x, 2.0, 0.0, 0.0))
    assert v.state.vel[0] == pytest.approx(2.0, rel=1e-3)
    # first-order lag: displacement = v (t - tau (1 - e^{-t/tau})) once accel-limit is left
    tau = v.airframe.tau
    assert v.state.pos[0] - n0 == pytest.approx(2.0 * (3.0 - tau), abs=0.05)


def test_speed_limits() -> None:
    v = in_offboard()
    run(v, 4.0, lambda x: sp_vel(x, 30.0, 30.0, 0.0))
    assert math.hypot(v.state.vel[0], v.state.vel[1]) == pytest.approx(
        v.airframe.max_speed_xy, rel=1e-3
    )
    run(v, 3.0, lambda x: sp_vel(x, 0.0, 0.0, -20.0))
    assert -v.state.vel[2] == pytest.approx(v.airframe.max_climb, rel=1e-3)


def test_body_frame_velocity_rotates_with_heading() -> None:
    v = in_offboard()
    run(v, 3.0, lambda x: sp_vel(x, 0.0, 0.0, 0.0, yaw=math.pi / 2))  # face east
    assert v.state.yaw == pytest.approx(math.pi / 2, abs=1e-3)
    run(v, 3.0, lambda x: x.set_position_target(8, 0xDC7, (0, 0, 0), (1.0, 0, 0), (0, 0, 0), 0, 0))
    assert v.state.vel[1] == pytest.approx(1.0, abs=0.01), "body forward is east"
    assert v.state.vel[0] == pytest.approx(0.0, abs=0.01)


def test_position_setpoint_and_mixed_mask() -> None:
    v = in_offboard()
    target = (4.0, -3.0, -6.0)
    run(v, 8.0, lambda x: x.set_position_target(1, POS_MASK, target, (0, 0, 0), (0, 0, 0), 0, 0))
    assert v.state.pos == pytest.approx(list(target), abs=0.05)
    # velocity north with position-held altitude: mask ignores x/y position, z velocity
    mask = 0b111_100_011  # ignore x, y position, z velocity and accelerations
    run(
        v, 2.0, lambda x: x.set_position_target(1, mask, (0, 0, -8.0), (1.0, 0, 0), (0, 0, 0), 0, 0)
    )
    assert v.state.vel[0] == pytest.approx(1.0, abs=0.02)
    assert v.state.pos[2] < -7.0


def test_hold_stops_at_the_stopping_point_without_backtracking() -> None:
    v = in_offboard()
    run(v, 2.0, lambda x: sp_vel(x, 3.0, 0.0, 0.0))
    n_switch = v.state.pos[0]
    assert v.command(CMD_DO_SET_MODE, (1, 4, 3, 0, 0, 0, 0)) is Result.ACCEPTED
    track: list[float] = []
    run(v, 4.0, lambda x: track.append(x.state.pos[0]))
    assert abs(v.state.vel[0]) < 0.01
    assert track[-1] > n_switch + 0.5, "it brakes forward, as PX4 does"
    assert max(track) - track[-1] < 0.05, "and does not fly back to where HOLD was asked"


def test_rtl_returns_home_and_lands() -> None:
    v = in_offboard(RTL_RETURN_ALT=8.0, COM_DISARM_LAND=0.5)
    run(v, 3.0, lambda x: sp_vel(x, 2.0, 1.0, 0.0))
    assert math.hypot(v.state.pos[0], v.state.pos[1]) > 4.0
    assert v.command(CMD_NAV_RETURN_TO_LAUNCH, (0,) * 7) is Result.ACCEPTED
    peak: list[float] = [0.0]
    run(v, 15.0, lambda x: peak.__setitem__(0, max(peak[0], x.state.height())))
    assert peak[0] == pytest.approx(8.0, abs=0.3)
    assert math.hypot(v.state.pos[0], v.state.pos[1]) < 0.4
    assert not v.in_air and not v.armed


def test_takeoff_when_already_higher_holds_there() -> None:
    v = in_offboard()
    run(v, 2.0, lambda x: sp_vel(x, 0.0, 0.0, -3.0))
    high = v.state.pos[2]
    assert high < -8.0
    assert v.command(CMD_NAV_TAKEOFF, (0,) * 6 + (math.nan,)) is Result.ACCEPTED
    run(v, 3.0)
    assert mode(v) is Mode.HOLD
    assert v.state.pos[2] < high + 0.1, "no descent to MIS_TAKEOFF_ALT"


def test_toward_cruises_then_brakes_without_overshoot() -> None:
    af = AirframeParams()
    s = PointMass(pos=[0.0, 0.0, -5.0])
    far = toward(s, af, [100.0, 0.0, -5.0], 3.0, 1.0)
    assert far == pytest.approx([3.0, 0.0, 0.0]), "cruise far away"
    near = toward(s, af, [0.2, 0.0, -5.0], 3.0, 1.0)
    assert near[0] == pytest.approx(0.4), "proportional finish near the target"
    up = toward(s, af, [0.0, 0.0, -50.0], 3.0, 1.0)
    assert up == pytest.approx([0.0, 0.0, -1.0]), "vertical speed of its own"
    assert toward(s, af, [0.0, 0.0, -5.0], 3.0, 1.0) == [0.0, 0.0, 0.0]


def test_stopping_point_on_the_ground_and_above_it() -> None:
    af = AirframeParams(tau=0.2, max_accel=4.0)
    s = PointMass(pos=[1.0, 2.0, 0.0], vel=[3.0, 0.0, 0.0])
    assert stopping_point(s, af, in_air=False) == [1.0, 2.0, 0.0]
    s.pos[2] = -10.0
    n, e, d = stopping_point(s, af, in_air=True)
    assert n == pytest.approx(1.0 + 3.0 * 0.2 + 9.0 / (2.0 * 0.5 * 4.0))
    assert (e, d) == (2.0, -10.0)
    s.pos[2], s.vel[2] = -0.6, 2.0  # descending fast just above the ground: hold, not land
    assert stopping_point(s, af, in_air=True)[2] == pytest.approx(-0.5)


def test_setpoint_frames_masks_and_offsets() -> None:
    here = PointMass(pos=[1.0, 2.0, -3.0], yaw=math.pi / 2)
    zero = (0.0, 0.0, 0.0)
    assert Setpoint.from_target(6, 0, zero, zero, zero, 0.0, 0.0, here) is None, "frame 6"
    sp = Setpoint.from_target(FRAME_LOCAL_OFFSET_NED, 0xFF8, (1.0, 0, 0), zero, zero, 0, 0, here)
    assert sp is not None and sp.pos == [2.0, 2.0, -3.0] and sp.vel == [None] * 3
    assert sp.yaw is None and sp.yaw_rate is None
    sp = Setpoint.from_target(
        FRAME_BODY_OFFSET_NED, 0x5C7, zero, (1.0, 0.0, math.nan), zero, 0, 0.5, here
    )
    assert sp is not None and sp.pos == [None] * 3
    assert sp.vel[0] == pytest.approx(0.0) and sp.vel[1] == pytest.approx(1.0), "body x is east"
    assert sp.vel[2] is None, "a non-finite value counts as ignored"
    assert sp.yaw is None and sp.yaw_rate == 0.5
