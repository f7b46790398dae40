"""The vehicle model on its own: pure steps, no sockets, no wall clock."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from sitl_mock.dynamics import AirframeParams, PointMass, step
from sitl_mock.vehicle import (
    CMD_COMPONENT_ARM_DISARM,
    CMD_DO_SET_MODE,
    CMD_NAV_LAND,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    LandedState,
    Mode,
    Result,
    Vehicle,
    VehicleConfig,
)

HOME = (47.397742, 8.545594, 488.0)
DT = 0.02
VEL_MASK = 0x9C7  # what MAVSDK's set_velocity_ned sends
POS_MASK = 0xDF8  # position only, yaw ignored... (0xDF8 = ignore vel, acc, yaw rate)


def run(v: Vehicle, seconds: float, each: Callable[[Vehicle], object] | None = None) -> None:
    for _ in range(round(seconds / DT)):
        if each is not None:
            each(v)
        v.step(DT)


def sp_vel(v: Vehicle, vn: float, ve: float, vd: float, frame: int = 1, yaw: float = 0.0) -> None:
    v.set_position_target(frame, VEL_MASK, (0, 0, 0), (vn, ve, vd), (0, 0, 0), yaw, 0.0)


def mode(v: Vehicle) -> Mode:
    """Read through a call: mypy would narrow the attribute across steps."""
    return v.mode


def landed(v: Vehicle) -> LandedState:
    return v.landed_state


def armed(v: Vehicle) -> bool:
    return v.armed


def arm(v: Vehicle) -> Result:
    return v.command(CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0))


def offboard(v: Vehicle) -> Result:
    return v.command(CMD_DO_SET_MODE, (1, 6, 0, 0, 0, 0, 0))


def airborne(**params: float) -> Vehicle:
    """A fast vehicle hovering at MIS_TAKEOFF_ALT in HOLD."""
    v = Vehicle(1, HOME, config=VehicleConfig.fast(**params))
    run(v, 0.3)
    assert arm(v) is Result.ACCEPTED
    assert v.command(CMD_NAV_TAKEOFF, (0, 0, 0, 0, math.nan, math.nan, math.nan)) is Result.ACCEPTED
    run(v, 4.0)
    assert v.mode is Mode.HOLD and v.in_air
    return v


def in_offboard(vel: tuple[float, float, float] = (0.0, 0.0, 0.0), **params: float) -> Vehicle:
    v = airborne(**params)
    run(v, 0.5, lambda x: sp_vel(x, *vel))
    assert offboard(v) is Result.ACCEPTED
    assert v.mode is Mode.OFFBOARD
    return v


def test_px4_custom_modes() -> None:
    assert Mode.OFFBOARD.custom_mode == 6 << 16
    assert Mode.TAKEOFF.custom_mode == (4 << 16) | (2 << 24)
    assert Mode.HOLD.custom_mode == (4 << 16) | (3 << 24)
    assert Mode.RTL.custom_mode == (4 << 16) | (5 << 24)
    assert Mode.LAND.custom_mode == (4 << 16) | (6 << 24)


def test_takeoff_reaches_mis_takeoff_alt_then_holds() -> None:
    v = airborne(MIS_TAKEOFF_ALT=7.0)
    run(v, 1.0)
    assert v.state.height() == pytest.approx(7.0, abs=0.05)
    assert v.landed_state is LandedState.IN_AIR


def test_takeoff_refused_when_disarmed_and_arm_refused_before_ready() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    assert arm(v) is Result.TEMPORARILY_REJECTED  # estimator not ready at t = 0
    run(v, 0.3)
    assert v.command(CMD_NAV_TAKEOFF, (0,) * 6 + (math.nan,)) is Result.TEMPORARILY_REJECTED
    assert arm(v) is Result.ACCEPTED
    assert arm(v) is Result.ACCEPTED, "arming twice is idempotent"


def test_offboard_refused_without_stream_and_with_slow_stream() -> None:
    v = airborne()
    assert offboard(v) is Result.TEMPORARILY_REJECTED
    sp_vel(v, 1, 0, 0)
    assert offboard(v) is Result.TEMPORARILY_REJECTED, "a single setpoint is not a stream"
    for _ in range(3):  # 1.5 Hz: below PX4's 2 Hz
        sp_vel(v, 1, 0, 0)
        run(v, 0.66)
    assert offboard(v) is Result.TEMPORARILY_REJECTED
    run(v, 0.5, lambda x: sp_vel(x, 1, 0, 0))  # 50 Hz
    assert offboard(v) is Result.ACCEPTED
    assert offboard(v) is Result.ACCEPTED, "idempotent"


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
    run(v, 8.0, lambda x: x.set_position_target(1, 0xFF8, target, (0, 0, 0), (0, 0, 0), 0, 0))
    assert v.state.pos == pytest.approx(list(target), abs=0.05)
    # velocity north with position-held altitude: mask ignores x/y position, z velocity
    mask = 0b111_100_011  # ignore x, y position, z velocity and accelerations
    run(
        v, 2.0, lambda x: x.set_position_target(1, mask, (0, 0, -8.0), (1.0, 0, 0), (0, 0, 0), 0, 0)
    )
    assert v.state.vel[0] == pytest.approx(1.0, abs=0.02)
    assert v.state.pos[2] < -7.0


@pytest.mark.parametrize(
    ("action", "mode"),
    [(0, Mode.HOLD), (3, Mode.RTL), (4, Mode.LAND), (5, Mode.HOLD)],
)
def test_setpoint_loss_triggers_com_obl_rc_act(action: int, mode: Mode) -> None:
    v = in_offboard(COM_OBL_RC_ACT=action, COM_OF_LOSS_T=0.5)
    run(v, 0.4)
    assert v.mode is Mode.OFFBOARD, "within COM_OF_LOSS_T nothing happens"
    run(v, 0.2)
    assert v.mode is mode
    assert any("offboard setpoints lost" in t for t in v.history)


def test_land_then_auto_disarm_after_com_disarm_land() -> None:
    v = airborne(COM_DISARM_LAND=1.0)
    assert v.command(CMD_NAV_LAND, (0,) * 7) is Result.ACCEPTED
    run(v, 0.2)
    assert landed(v) is LandedState.LANDING
    touchdown: list[float] = []
    run(v, 3.0, lambda x: touchdown.append(x.t) if not x.in_air and not touchdown else None)
    assert touchdown
    assert landed(v) is LandedState.ON_GROUND and not armed(v)
    assert v.state.pos[2] == 0.0


def test_disarm_refused_in_air_unless_forced() -> None:
    v = airborne()
    assert v.command(CMD_COMPONENT_ARM_DISARM, (0,) * 7) is Result.TEMPORARILY_REJECTED
    assert armed(v)
    assert v.command(CMD_COMPONENT_ARM_DISARM, (0, 21196, 0, 0, 0, 0, 0)) is Result.ACCEPTED
    run(v, 3.0)
    assert not armed(v) and v.state.on_ground(), "a killed vehicle falls"


def test_preflight_auto_disarm() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast(COM_DISARM_PRFLT=1.0))
    run(v, 0.3)
    arm(v)
    run(v, 0.9)
    assert v.armed
    run(v, 0.2)
    assert not v.armed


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


def test_manual_and_mission_modes_refused() -> None:
    v = airborne()
    for main, sub in ((1, 0), (2, 0), (3, 0), (7, 0), (4, 4)):
        assert v.command(CMD_DO_SET_MODE, (1, main, sub, 0, 0, 0, 0)) is Result.TEMPORARILY_REJECTED
    assert v.command(CMD_DO_SET_MODE, (0, 6, 0, 0, 0, 0, 0)) is Result.UNSUPPORTED
    assert v.command(31337, (0,) * 7) is Result.UNSUPPORTED
    assert v.mode is Mode.HOLD


def test_data_link_loss_nav_dll_act() -> None:
    v = airborne(NAV_DLL_ACT=3, COM_DL_LOSS_T=2)
    v.note_heartbeat_from_other()
    run(v, 1.5)
    assert mode(v) is Mode.HOLD
    run(v, 1.0)
    assert mode(v) is Mode.LAND


def test_geofence_breach_gf_action() -> None:
    v = in_offboard(GF_ACTION=3, GF_MAX_HOR_DIST=5.0, RTL_RETURN_ALT=5.0)
    run(v, 5.0, lambda x: sp_vel(x, 3.0, 0.0, 0.0) if x.mode is Mode.OFFBOARD else None)
    assert v.mode is Mode.RTL
    assert any("geofence" in t for t in v.history)


def test_wind_drift_and_noise_are_seeded() -> None:
    af = AirframeParams(wind_ned=(0.0, 4.0, 0.0), wind_susceptibility=0.1)
    a = Vehicle(1, HOME, config=VehicleConfig(airframe=af, position_noise=0.3, seed=7))
    b = Vehicle(1, HOME, config=VehicleConfig(airframe=af, position_noise=0.3, seed=7))
    seq_a, seq_b = [], []
    for _ in range(5):
        a.step(DT)
        b.step(DT)
        seq_a.append(a.reported_position())
        seq_b.append(b.reported_position())
    assert seq_a == seq_b and len(set(seq_a)) == 5, "seeded, fresh each step"
    assert a.reported_position() == seq_a[-1], "one estimate per step"
    spread = [p[0] - a.state.pos[0] for p in seq_a]
    assert max(abs(x) for x in spread) < 5 * 0.3
    s = PointMass(pos=[0.0, 0.0, -10.0])
    for _ in range(200):
        step(s, af, (0.0, 0.0, 0.0), None, None, DT)
    assert s.vel[1] == pytest.approx(0.4, rel=1e-3), "10 % of the wind is left as drift"


def test_ground_contact_no_sinking() -> None:
    s = PointMass()
    for _ in range(50):
        step(s, AirframeParams(), (1.0, 0.0, 2.0), None, None, DT)
    assert s.pos[2] == 0.0 and s.vel == [0.0, 0.0, 0.0]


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


def test_speed_limit_parameters_drive_the_airframe() -> None:
    v = in_offboard()
    assert v.params["MPC_XY_VEL_MAX"] == v.airframe.max_speed_xy, "params show the airframe"
    assert v.set_param("MPC_XY_VEL_MAX", 4.0)
    run(v, 3.0, lambda x: sp_vel(x, 10.0, 0.0, 0.0))
    assert v.state.vel[0] == pytest.approx(4.0, rel=1e-3)
    assert not v.set_param("NO_SUCH_PARAM", 1.0)


def test_takeoff_when_already_higher_holds_there() -> None:
    v = in_offboard()
    run(v, 2.0, lambda x: sp_vel(x, 0.0, 0.0, -3.0))
    high = v.state.pos[2]
    assert high < -8.0
    assert v.command(CMD_NAV_TAKEOFF, (0,) * 6 + (math.nan,)) is Result.ACCEPTED
    run(v, 3.0)
    assert mode(v) is Mode.HOLD
    assert v.state.pos[2] < high + 0.1, "no descent to MIS_TAKEOFF_ALT"
