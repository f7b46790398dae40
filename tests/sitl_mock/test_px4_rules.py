"""PX4's rules (:mod:`sitl_mock.px4`): on the vehicle alone in simulated time, then as a raw
pymavlink ground station sees them over UDP."""

from __future__ import annotations

import math
import struct
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import (
    CMD_COMPONENT_ARM_DISARM,
    CMD_DO_SET_MODE,
    CMD_NAV_LAND,
    CMD_NAV_TAKEOFF,
    PARAM_INT32,
    PARAM_REAL32,
    LandedState,
    Mode,
    Result,
)
from sitl_mock.px4 import PX4
from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.vehicle import Vehicle, VehicleConfig
from tests.sitl_mock.mock_helpers import LAND_MODE, OFFBOARD_MODE, Client, raw_takeoff
from tests.sitl_mock.vehicle_helpers import (
    HOME,
    airborne,
    arm,
    armed,
    in_offboard,
    landed,
    mode,
    offboard,
    run,
    sp_vel,
)


def test_px4_custom_modes() -> None:
    ap = Vehicle(1, HOME).autopilot
    assert ap.custom_mode(Mode.OFFBOARD) == 6 << 16
    assert ap.custom_mode(Mode.TAKEOFF) == (4 << 16) | (2 << 24)
    assert ap.custom_mode(Mode.HOLD) == (4 << 16) | (3 << 24)
    assert ap.custom_mode(Mode.RTL) == (4 << 16) | (5 << 24)
    assert ap.custom_mode(Mode.LAND) == (4 << 16) | (6 << 24)
    assert isinstance(ap, PX4) and ap.mav_autopilot == mavlink.MAV_AUTOPILOT_PX4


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


def test_speed_limit_parameters_drive_the_airframe() -> None:
    v = in_offboard()
    assert v.params["MPC_XY_VEL_MAX"] == v.airframe.max_speed_xy, "params show the airframe"
    assert v.set_param("MPC_XY_VEL_MAX", 4.0)
    run(v, 3.0, lambda x: sp_vel(x, 10.0, 0.0, 0.0))
    assert v.state.vel[0] == pytest.approx(4.0, rel=1e-3)
    assert not v.set_param("NO_SUCH_PARAM", 1.0)


def test_set_mode_message_is_do_set_mode_unpacked() -> None:
    v = in_offboard()
    assert v.autopilot.set_mode(1, (4 << 16) | (3 << 24)) is Result.ACCEPTED
    assert mode(v) is Mode.HOLD
    assert v.autopilot.set_mode(1, 2 << 16) is Result.TEMPORARILY_REJECTED, "ALTCTL needs an RC"
    assert v.autopilot.set_mode(0, (4 << 16) | (6 << 24)) is Result.UNSUPPORTED
    assert mode(v) is Mode.HOLD


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_do_set_mode_with_non_finite_params_is_denied(bad: float) -> None:
    v = airborne()
    for p in ((bad, 4, 3), (1, bad, 3), (1, 4, bad)):
        assert v.command(CMD_DO_SET_MODE, (*p, 0, 0, 0, 0)) is Result.DENIED
    assert v.mode is Mode.HOLD


def test_integer_parameters_travel_bytewise() -> None:
    ap = Vehicle(1, HOME).autopilot
    wire = ap.encode_param(4.0, PARAM_INT32)
    assert struct.unpack("<i", struct.pack("<f", wire))[0] == 4
    assert ap.decode_param(wire, PARAM_INT32) == 4.0
    assert ap.encode_param(0.5, PARAM_REAL32) == 0.5 == ap.decode_param(0.5, PARAM_REAL32)
    assert math.isnan(ap.decode_param(1e39, PARAM_INT32)), "no float32 carries it"


def test_fast_config_takes_the_flavours_fast_params() -> None:
    cfg = VehicleConfig.fast(MIS_TAKEOFF_ALT=7.0)
    assert cfg.autopilot is PX4
    assert cfg.params == {**PX4.fast_params, "MIS_TAKEOFF_ALT": 7.0}
    v = Vehicle(3, HOME, config=cfg)
    assert v.params["MIS_TAKEOFF_ALT"] == 7.0 and v.params["MAV_SYS_ID"] == 3.0
    assert v.params["MPC_Z_VEL_MAX_UP"] == cfg.airframe.max_climb, "params show the airframe"


# ------------------------------------------------------------------ over UDP


@pytest.mark.timeout(30)
def test_offboard_refused_without_stream_then_loss_failsafe(
    mock_fleet: FleetFactory, raw_client: Client
) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet)
    # the failsafe parameters through the parameter protocol (COM_OBL_RC_ACT is an int32,
    # sent bytewise as PX4 does)
    as_float = struct.unpack("<f", struct.pack("<i", 4))[0]
    c.send(c.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", as_float, mavlink.MAV_PARAM_TYPE_INT32))
    pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 4
    c.send(c.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 0.5, mavlink.MAV_PARAM_TYPE_REAL32))
    c.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T" and m.param_value == 0.5)

    assert c.set_mode(1, 6) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    c.stream(1, (0.0, 0.0, 0.0), rate=1.5, seconds=2.0)  # below 2 Hz
    assert c.set_mode(1, 6) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert fleet.state(1).mode is Mode.HOLD
    c.stream(1, (0.0, 0.0, 0.0), rate=10.0, seconds=0.5)
    t_stop = c.last_setpoint
    mark = len(c.received)
    assert c.set_mode(1, 6) == mavlink.MAV_RESULT_ACCEPTED
    c.wait_for("HEARTBEAT", lambda m: m.custom_mode == OFFBOARD_MODE, 1, since=mark)
    c.wait_for("HEARTBEAT", lambda m: m.custom_mode == LAND_MODE, 3)
    lag = time.monotonic() - t_stop
    # one 50 Hz tick of slack below; scheduling on a busy machine above
    assert 0.48 <= lag <= 1.0, f"LAND {lag:.2f} s after the last setpoint, COM_OF_LOSS_T 0.5"
    assert any("offboard setpoints lost" in t for t in fleet.state(1).statustexts)
    assert any(m.get_type() == "STATUSTEXT" and "offboard" in m.text for m in c.received)


@pytest.mark.timeout(30)
def test_resent_commands_are_idempotent(mock_fleet: FleetFactory, raw_client: Client) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet)
    alt = -fleet.state(1).params["MIS_TAKEOFF_ALT"]
    for _ in range(3):  # MAVSDK resends with confirmation 0: same answer, same effect
        assert c.command(1, 400, 1.0) == 0
        assert c.command(1, 176, 1.0, 4.0, 3.0) == 0
    assert fleet.state(1).mode is Mode.HOLD
    c.poll(1.0)
    assert fleet.state(1).position_ned[2] == pytest.approx(alt, abs=0.05)
    for _ in range(2):
        assert c.command(1, 21) == 0
    assert fleet.state(1).mode is Mode.LAND
    assert c.command(1, 400, 0.0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # in the air
