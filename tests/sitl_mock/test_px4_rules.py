"""PX4's rules (:mod:`sitl_mock.px4`), each as measured on PX4 v1.16.0 SITL: on the vehicle
alone in simulated time, then as a raw pymavlink ground station sees them over UDP."""

from __future__ import annotations

import math
import struct
import time
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import (
    CMD_COMPONENT_ARM_DISARM,
    CMD_DO_SET_MODE,
    CMD_NAV_LAND,
    CMD_NAV_TAKEOFF,
    CMD_RUN_PREARM_CHECKS,
    PARAM_INT32,
    PARAM_REAL32,
    LandedState,
    Mode,
    Result,
)
from sitl_mock.px4 import PX4, px4_custom_mode
from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.vehicle import Vehicle, VehicleConfig
from tests.sitl_mock.mock_helpers import (
    HOLD_MODE,
    LAND_MODE,
    OFFBOARD_MODE,
    PREARM,
    Client,
    raw_takeoff,
)
from tests.sitl_mock.vehicle_helpers import (
    DT,
    GCS,
    HOME,
    NAN7,
    airborne,
    arm,
    armed,
    custom_mode,
    disarm,
    in_offboard,
    landed,
    mode,
    offboard,
    run,
    run_until,
    set_mode,
    sp_vel,
    texts,
)

ARM_DENIED = "Arming denied: Resolve system health failures first\t"
LOITER = px4_custom_mode(4, 3)
TAKEOFF = px4_custom_mode(4, 2)
POSCTL = px4_custom_mode(3)
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def prearm_bit(v: Vehicle) -> bool:
    return bool(v.autopilot.sensor_bits()[2] & PREARM)


def status(v: Vehicle) -> int:
    return v.autopilot.system_status()


def takeoff(v: Vehicle, alt_amsl: float = math.nan) -> Result:
    return v.command(CMD_NAV_TAKEOFF, (*NAN7[:6], alt_amsl))


# ------------------------------------------------------------------ identity


def test_custom_modes_base_modes_and_version() -> None:
    assert (px4_custom_mode(6), px4_custom_mode(4, 6)) == (OFFBOARD_MODE, LAND_MODE)
    v = airborne()
    ap = v.autopilot
    assert ap.custom_mode() == HOLD_MODE == LOITER and ap.mode_name() == "AUTO.LOITER"
    assert ap.base_mode() == 157, "AUTO, armed"
    run(v, 0.3, lambda x: sp_vel(x, 0, 0, 0))
    assert offboard(v) is Result.ACCEPTED
    assert (ap.custom_mode(), ap.base_mode(), ap.mode_name()) == (OFFBOARD_MODE, 145, "OFFBOARD")
    assert ap.mav_autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert PX4.flight_sw_version >> 8 == (1 << 16) | (16 << 8) | 0, "v1.16.0"
    ground = Vehicle(1, HOME, config=VehicleConfig.fast())
    assert ground.autopilot.base_mode() == 29, "AUTO, disarmed"


# ------------------------------------------------------------------ boot and arming


def test_default_boot_home_then_arming_then_prearm_bit() -> None:
    v = Vehicle(1, HOME)
    assert not v.autopilot.home_known()
    run(v, 2.5)
    assert not v.autopilot.home_known() and status(v) == mavlink.MAV_STATE_UNINIT
    run(v, 0.2)
    assert v.autopilot.home_known(), "HOME_POSITION at ~2.6 s"
    run(v, 1.2)
    assert arm(v) is Result.TEMPORARILY_REJECTED, "refused until ~4 s"
    assert texts(v)[-1] == ARM_DENIED
    run(v, 0.2)
    assert status(v) == mavlink.MAV_STATE_STANDBY and not prearm_bit(v)
    run(v, 3.6)
    assert not prearm_bit(v), "MAVSDK's is_armable lags arming by ~4 s"
    run(v, 0.4)
    assert prearm_bit(v)
    assert arm(v) is Result.ACCEPTED and texts(v)[-1] == "Armed by external command\t"


def test_fast_boot_keeps_the_proportions() -> None:
    cfg = VehicleConfig.fast()
    assert cfg.boot_schedule() == pytest.approx(
        {"home": 0.13, "ready": 0.2, "global_position": 0.25, "prearm": 0.4}
    )
    v = Vehicle(1, HOME, config=cfg)
    run(v, 0.18)
    assert arm(v) is Result.TEMPORARILY_REJECTED
    run(v, 0.04)
    assert arm(v) is Result.ACCEPTED


def test_nav_dll_act_without_a_gcs_heartbeat_refuses_arming() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast(NAV_DLL_ACT=3))
    run(v, 0.5)
    v.note_heartbeat(245, mavlink.MAV_TYPE_GENERIC)  # MAVSDK's manual identity
    v.note_heartbeat(245, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)  # a companion computer
    assert arm(v) is Result.TEMPORARILY_REJECTED
    assert texts(v)[-2:] == [
        "Preflight Fail: No connection to the ground control station",
        ARM_DENIED,
    ], "the specific reason first, then the generic one"
    assert not prearm_bit(v) and status(v) == mavlink.MAV_STATE_UNINIT
    v.note_heartbeat(*GCS)
    assert prearm_bit(v) and arm(v) is Result.ACCEPTED


def test_the_gcs_link_lapses_after_com_dl_loss_t() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast(NAV_DLL_ACT=1, COM_DL_LOSS_T=2))
    run(v, 0.5)
    v.note_heartbeat(*GCS)
    run(v, 1.9)
    assert v.armable()
    run(v, 0.2)
    assert not v.armable(), "no GCS heartbeat for COM_DL_LOSS_T: no data link"


@pytest.mark.parametrize(
    ("param", "value", "line"),
    [
        ("COM_ARM_ODID", 2, "Preflight Fail: Open Drone ID system missing"),
        ("COM_ARMABLE", 0, "Preflight Fail: Vehicle is in safety configuration"),
    ],
)
def test_arming_refused_by_parameter(param: str, value: float, line: str) -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast(**{param: value}))
    run(v, 0.5)
    assert arm(v) is Result.TEMPORARILY_REJECTED
    assert texts(v)[-2:] == [line, ARM_DENIED]
    assert v.command(CMD_RUN_PREARM_CHECKS, (0,) * 7) is Result.ACCEPTED
    assert texts(v)[-1] == line


def test_a_loaded_px4_says_its_checks_late() -> None:
    """text_latency: the text is said at once (history) and goes out that much later."""
    v = Vehicle(1, HOME, config=replace(VehicleConfig.fast(COM_ARMABLE=0), text_latency=0.8))
    run(v, 0.5)
    v.statustexts.clear()
    assert v.command(CMD_RUN_PREARM_CHECKS, (0,) * 7) is Result.ACCEPTED
    assert texts(v)[-1] == "Preflight Fail: Vehicle is in safety configuration"
    run(v, 0.7)
    assert v.statustexts == [], "not out yet"
    run(v, 0.2)
    assert v.statustexts == [(2, "Preflight Fail: Vehicle is in safety configuration")]


def test_a_ground_station_connecting_hears_the_failing_checks_once() -> None:
    """PX4 v1.16 SITL with COM_ARMABLE=0 said "Vehicle is in safety configuration" when the
    controller connected as a ground station, and not again while it waited to arm."""
    v = Vehicle(1, HOME, config=VehicleConfig.fast(COM_ARMABLE=0))
    run(v, 0.5)
    before = len(texts(v))
    v.note_heartbeat(*GCS)
    run(v, 1.0, each=lambda v: v.note_heartbeat(*GCS))
    assert texts(v)[before:] == ["Preflight Fail: Vehicle is in safety configuration"]


def test_disarm_refused_in_air_unless_forced() -> None:
    v = airborne()
    assert disarm(v) is Result.TEMPORARILY_REJECTED
    assert texts(v)[-1] == "Disarming denied: not landed\t"
    assert armed(v)
    assert v.command(CMD_COMPONENT_ARM_DISARM, (0, 21196, 0, 0, 0, 0, 0)) is Result.ACCEPTED
    run(v, 3.0)
    assert not armed(v) and v.state.on_ground(), "a killed vehicle falls"


def test_arming_twice_and_disarming_twice_are_accepted() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    run(v, 0.5)
    assert disarm(v) is Result.ACCEPTED
    assert arm(v) is Result.ACCEPTED and arm(v) is Result.ACCEPTED


def test_preflight_auto_disarm() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast(COM_DISARM_PRFLT=1.0))
    run(v, 0.3)
    arm(v)
    run(v, 0.9)
    assert armed(v)
    run(v, 0.2)
    assert not armed(v) and texts(v)[-1] == "Disarmed by auto preflight disarming\t"


# ------------------------------------------------------------------ modes


def test_takeoff_land_and_hold_are_accepted_disarmed() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    run(v, 0.5)
    assert set_mode(v, 4, 3) is Result.ACCEPTED
    assert v.command(CMD_NAV_LAND, (0,) * 7) is Result.ACCEPTED
    assert custom_mode(v) == LAND_MODE, "the mode is taken on the ground"
    assert arm(v) is Result.TEMPORARILY_REJECTED, "but LAND cannot arm"
    assert takeoff(v) is Result.ACCEPTED
    assert custom_mode(v) == TAKEOFF and not v.in_air
    run(v, 1.0)
    assert v.state.height() == 0.0, "disarmed: it waits"
    assert arm(v) is Result.ACCEPTED
    run(v, 0.5)
    assert v.in_air, "arming in AUTO.TAKEOFF takes off at once"


def test_do_set_mode_is_accepted_but_not_entered_when_it_cannot_run() -> None:
    v = airborne()
    for main, sub in ((6, 0), (3, 0), (2, 0), (1, 0), (7, 0), (4, 4), (4, 9), (9, 0)):
        assert set_mode(v, main, sub) is Result.ACCEPTED, (main, sub)
        assert custom_mode(v) == LOITER, (main, sub)
    assert v.command(CMD_DO_SET_MODE, (0, 0, 0, 0, 0, 0, 0)) is Result.ACCEPTED
    assert set_mode(v, 4, 1) is Result.TEMPORARILY_REJECTED
    assert texts(v)[-1] == "Unsupported auto mode\t"
    assert v.autopilot.set_mode(1, 2 << 16) is Result.ACCEPTED, "SET_MODE: the same rules"
    assert v.autopilot.set_mode(1, LAND_MODE) is Result.ACCEPTED and mode(v) is Mode.LAND
    assert v.command(31337, (0,) * 7) is Result.UNSUPPORTED


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_do_set_mode_with_non_finite_params_is_denied(bad: float) -> None:
    v = airborne()
    for p in ((bad, 4, 3), (1, bad, 3), (1, 4, bad)):
        assert v.command(CMD_DO_SET_MODE, (*p, 0, 0, 0, 0)) is Result.DENIED
    assert v.mode is Mode.HOLD


@pytest.mark.parametrize(
    ("main", "sub", "line", "after"),
    [
        (6, 0, "Preflight Fail: No offboard signal", None),
        (3, 0, "Preflight Fail: No manual control input", None),
        (4, 4, None, LOITER),
        (4, 5, None, LOITER),
    ],
)
def test_modes_taken_on_the_ground_and_what_arming_does_in_them(
    main: int, sub: int, line: str | None, after: int | None
) -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    run(v, 0.5)
    assert set_mode(v, main, sub) is Result.ACCEPTED
    assert custom_mode(v) == px4_custom_mode(main, sub)
    assert status(v) == mavlink.MAV_STATE_UNINIT, "not ready to arm in it"
    if after is None:
        assert arm(v) is Result.TEMPORARILY_REJECTED
        assert texts(v)[-2:] == [line, ARM_DENIED]
    else:
        assert arm(v) is Result.ACCEPTED
        assert custom_mode(v) == after, "MISSION and RTL arm into AUTO.LOITER"


def test_offboard_is_entered_only_with_a_stream_above_2_hz() -> None:
    v = airborne()
    sp_vel(v, 1, 0, 0)
    assert offboard(v) is Result.ACCEPTED and mode(v) is Mode.HOLD, "one setpoint is no stream"
    for _ in range(3):  # 1.5 Hz: below PX4's 2 Hz
        sp_vel(v, 1, 0, 0)
        run(v, 0.66)
    assert offboard(v) is Result.ACCEPTED and mode(v) is Mode.HOLD
    run(v, 0.5, lambda x: sp_vel(x, 1, 0, 0))  # 50 Hz
    assert offboard(v) is Result.ACCEPTED and mode(v) is Mode.OFFBOARD
    assert offboard(v) is Result.ACCEPTED, "idempotent"


# ------------------------------------------------------------------ take-off


def test_takeoff_to_mis_takeoff_alt_on_the_measured_profile() -> None:
    """The default PX4 airframe and parameters to 8 m (measured: 10 / 50 / 90 % at 4.5 / 7.2
    / 9.7 s, AUTO.LOITER at 9.9 s within NAV_MC_ALT_RAD, at most MPC_TKO_SPEED)."""
    v = Vehicle(1, HOME, config=VehicleConfig(params={"MIS_TAKEOFF_ALT": 8.0}))
    run(v, 5.0)
    assert arm(v) is Result.ACCEPTED and takeoff(v) is Result.ACCEPTED
    assert texts(v)[-1] == "Using default takeoff altitude: 8.0 m\t"
    t0, states, climb = v.t, [landed(v)], 0.0
    marks: dict[float | str, float] = {}
    while v.t - t0 < 14.0:
        v.step(DT)
        h, t = v.state.height(), v.t - t0
        climb = max(climb, -v.state.vel[2])
        for share in (0.1, 0.5, 0.9):
            if share not in marks and h >= 8.0 * share:
                marks[share] = t
        if landed(v) is not states[-1]:
            states.append(landed(v))
            marks.setdefault(str(landed(v)), t)
        if h > 0.01:
            marks.setdefault("rises", t)
        if custom_mode(v) == LOITER and "loiter" not in marks:
            marks["loiter"], marks["loiter_h"] = t, h
    assert marks[0.1] == pytest.approx(4.5, abs=0.7)
    assert marks[0.5] == pytest.approx(7.2, abs=0.7)
    assert marks[0.9] == pytest.approx(9.7, abs=0.7)
    assert marks["loiter"] == pytest.approx(9.9, abs=0.7)
    assert 8.0 - 0.8 <= marks["loiter_h"] < 8.0 - 0.6, "LOITER within NAV_MC_ALT_RAD"
    assert climb <= 1.5 + 1e-6
    assert v.state.height() == pytest.approx(8.0, abs=0.05), "LOITER finishes the climb"
    assert states == [LandedState.ON_GROUND, LandedState.TAKEOFF, LandedState.IN_AIR]
    assert marks[str(LandedState.TAKEOFF)] == pytest.approx(1.0, abs=DT), "COM_SPOOLUP_TIME"
    assert marks[str(LandedState.TAKEOFF)] < marks["rises"] - 2.0, "detected before it rises"
    assert "Takeoff detected\t" in texts(v)


def test_a_finite_takeoff_altitude_is_amsl() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    run(v, 0.5)
    arm(v)
    assert takeoff(v, HOME[2] + 3.0) is Result.ACCEPTED
    assert "Using default takeoff altitude" not in texts(v)[-1]
    run(v, 4.0)
    assert v.state.height() == pytest.approx(3.0, abs=0.05)


def test_takeoff_refused_armed_without_position() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    run(v, 0.5)
    arm(v)
    v.gps_ok = False
    assert takeoff(v) is Result.TEMPORARILY_REJECTED
    assert not v.in_air


def race_vehicle(race: bool = True) -> Vehicle:
    """Ready on the ground; MIS_TAKEOFF_ALT 2.5 from its airframe file."""
    v = Vehicle(1, HOME, config=replace(VehicleConfig.fast(MIS_TAKEOFF_ALT=2.5), param_race=race))
    run(v, 0.5)
    return v


@pytest.mark.parametrize(
    ("wait", "race", "height"),
    [(0.5, True, 2.5), (0.9, True, 2.5), (1.1, True, 8.0), (2.0, True, 8.0), (0.1, False, 8.0)],
)
def test_the_navigator_race_a_fresh_mis_takeoff_alt_is_not_seen(
    wait: float, race: bool, height: float
) -> None:
    """MIS_TAKEOFF_ALT written by PARAM_SET less than a second before NAV_TAKEOFF: the climb
    goes to the value from before (the flight code leaves 2 s)."""
    v = race_vehicle(race)
    assert v.set_param("MIS_TAKEOFF_ALT", 8.0, remote=True)
    run(v, wait)
    arm(v)
    assert takeoff(v) is Result.ACCEPTED
    assert texts(v)[-1] == f"Using default takeoff altitude: {height:.1f} m\t"
    run(v, 5.0)
    assert v.state.height() == pytest.approx(height, abs=0.05)


def test_the_navigator_race_other_parameters_in_the_last_second() -> None:
    v = race_vehicle()
    v.set_param("MIS_TAKEOFF_ALT", 6.0, remote=True)
    run(v, 1.5)
    v.set_param("MIS_TAKEOFF_ALT", 8.0, remote=True)
    v.set_param("COM_OF_LOSS_T", 1.5, remote=True)
    run(v, 0.4)
    v.set_param("COM_OBL_RC_ACT", 4, remote=True)
    arm(v)
    takeoff(v)
    assert texts(v)[-1] == "Using default takeoff altitude: 6.0 m\t", "the older value"
    w = race_vehicle()
    w.set_param("MIS_TAKEOFF_ALT", 8.0, remote=True)
    run(w, 1.5)
    w.set_param("COM_OF_LOSS_T", 1.5, remote=True)  # only other parameters in the window
    arm(w)
    takeoff(w)
    assert texts(w)[-1] == "Using default takeoff altitude: 8.0 m\t"


def test_home_sits_below_the_ground_until_arming_moves_it() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    run(v, 0.5)
    assert v.home[2] == pytest.approx(HOME[2] - 0.45, abs=1e-6)
    assert v.relative_alt(v.reported_position()) == pytest.approx(0.45)
    arm(v)
    assert v.home[2] == pytest.approx(HOME[2], abs=1e-6) and v.home_version == 1
    assert v.relative_alt(v.reported_position()) == pytest.approx(0.0)


# ------------------------------------------------------------------ landing


def land_and_watch(v: Vehicle) -> dict[str, float]:
    """LAND; the times of touchdown, land detection and disarm."""
    assert v.command(CMD_NAV_LAND, (0,) * 7) is Result.ACCEPTED
    t0, out = v.t, {}
    while armed(v) and v.t - t0 < 60.0:
        v.step(DT)
        if v.state.on_ground() and "touchdown" not in out:
            out["touchdown"] = v.t - t0
            assert landed(v) is LandedState.LANDING, "LANDING until the land detector says so"
        if not v.in_air and "detected" not in out:
            out["detected"] = v.t - t0
    out["disarmed"] = v.t - t0
    return out


def test_landing_detected_5_s_after_touchdown_disarm_com_disarm_land_later() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig(params={"MIS_TAKEOFF_ALT": 2.5}))
    run(v, 5.0)
    arm(v)
    takeoff(v)
    run(v, 12.0)
    t = land_and_watch(v)
    assert t["detected"] - t["touchdown"] == pytest.approx(5.0, abs=0.05)
    assert t["disarmed"] - t["detected"] == pytest.approx(2.0, abs=0.05)
    assert t["touchdown"] == pytest.approx(10.0 - 5.0, abs=2.0), "measured ~10 s from 2.5 m"
    assert texts(v)[-2:] == ["Landing detected\t", "Disarmed by landing\t"]


def test_after_the_disarm_the_mode_returns_to_the_one_before_the_landing() -> None:
    v = airborne()
    land_and_watch(v)
    assert (custom_mode(v), v.autopilot.base_mode(), status(v)) == (LOITER, 29, 3)
    w = in_offboard()
    land_and_watch(w)
    assert (custom_mode(w), w.autopilot.base_mode(), status(w)) == (OFFBOARD_MODE, 17, 0)


def test_fast_config_lands_quickly() -> None:
    t = land_and_watch(airborne())
    assert t["detected"] - t["touchdown"] == pytest.approx(0.5, abs=0.05)
    assert t["disarmed"] < 3.0


# ------------------------------------------------------------------ failsafes


@pytest.mark.parametrize(
    ("action", "fw", "flies"),
    [
        (4, LAND_MODE, Mode.LAND),
        (5, LOITER, Mode.HOLD),
        (3, px4_custom_mode(4, 5), Mode.RTL),
        (0, POSCTL, Mode.LAND),
        (1, px4_custom_mode(2), Mode.LAND),
    ],
)
def test_offboard_loss_triggers_com_obl_rc_act(action: int, fw: int, flies: Mode) -> None:
    v = in_offboard(COM_OBL_RC_ACT=action, COM_OF_LOSS_T=0.5)
    run(v, 0.56)
    assert v.mode is Mode.OFFBOARD, "within COM_OF_LOSS_T + ~0.1 s nothing happens"
    run(v, 0.06)
    assert (custom_mode(v), mode(v)) == (fw, flies)
    assert texts(v)[-1] == "Failsafe activated\t"
    assert status(v) == mavlink.MAV_STATE_CRITICAL


def test_offboard_loss_disarm_action_disarms_in_the_air() -> None:
    v = in_offboard(COM_OBL_RC_ACT=7, COM_OF_LOSS_T=0.5)
    run(v, 0.7)
    assert not armed(v) and v.in_air
    assert texts(v)[-1] == "Disarmed by failsafe\t"
    run(v, 3.0)
    assert v.state.on_ground() and custom_mode(v) == OFFBOARD_MODE


def test_offboard_loss_hold_lets_a_later_land_through() -> None:
    v = in_offboard(COM_OBL_RC_ACT=5, COM_OF_LOSS_T=0.5)
    run(v, 5.0)
    assert custom_mode(v) == LOITER and status(v) == mavlink.MAV_STATE_CRITICAL
    assert v.command(CMD_NAV_LAND, (0,) * 7) is Result.ACCEPTED
    run_until(v, lambda x: not x.armed, 10.0)
    assert custom_mode(v) == OFFBOARD_MODE, "the user's last mode before LAND: the hold was not"


def test_geofence_default_action_is_hold_and_the_offboard_intention_survives_it() -> None:
    v = in_offboard(GF_MAX_HOR_DIST=5.0, COM_OBL_RC_ACT=4, COM_OF_LOSS_T=0.5)
    assert v.params["GF_ACTION"] == 2
    run_until(v, lambda x: custom_mode(x) != OFFBOARD_MODE, 5.0, lambda x: sp_vel(x, 3, 0, 0))
    assert custom_mode(v) == LOITER, "GF_ACTION 2: hold"
    assert "Geofence: exceeding maximum distance to Home" in texts(v)
    # the client stops streaming outside OFFBOARD: the offboard-loss failsafe still applies
    run(v, 0.7)
    assert custom_mode(v) == LAND_MODE
    # a LAND asked for while still outside the fence ends in hold
    assert v.command(CMD_NAV_LAND, (0,) * 7) is Result.ACCEPTED
    run(v, 0.1)
    assert custom_mode(v) == LOITER


def test_geofence_land_holds_com_fail_act_t_first() -> None:
    v = in_offboard(GF_ACTION=5, GF_MAX_HOR_DIST=5.0, COM_FAIL_ACT_T=2.0)
    run_until(v, lambda x: custom_mode(x) != OFFBOARD_MODE, 5.0, lambda x: sp_vel(x, 3, 0, 0))
    assert custom_mode(v) == LOITER
    assert texts(v)[-1] == "Failsafe activated: entering Hold for 2 seconds\t"
    run(v, 1.9, lambda x: sp_vel(x, 0, 0, 0))
    assert custom_mode(v) == LOITER
    run(v, 0.2, lambda x: sp_vel(x, 0, 0, 0))
    assert custom_mode(v) == LAND_MODE


def test_geofence_warn_only_keeps_flying_offboard() -> None:
    v = in_offboard(GF_ACTION=1, GF_MAX_VER_DIST=6.0)
    run(v, 2.0, lambda x: sp_vel(x, 0, 0, -1.0))
    assert v.state.height() > 6.5 and mode(v) is Mode.OFFBOARD
    assert "Geofence: exceeding maximum altitude above Home" in texts(v)
    assert status(v) == mavlink.MAV_STATE_ACTIVE, "a warning is no failsafe"


def test_geofence_rtl() -> None:
    v = in_offboard(GF_ACTION=3, GF_MAX_HOR_DIST=5.0, RTL_RETURN_ALT=5.0, COM_FAIL_ACT_T=0.0)
    run(v, 5.0, lambda x: sp_vel(x, 3.0, 0.0, 0.0) if x.mode is Mode.OFFBOARD else None)
    assert v.mode is Mode.RTL


def test_data_link_loss_nav_dll_act() -> None:
    v = airborne(COM_DL_LOSS_T=2, COM_FAIL_ACT_T=1.0)
    v.set_param("NAV_DLL_ACT", 3)
    v.note_heartbeat(*GCS)
    run(v, 1.9)
    assert mode(v) is Mode.HOLD
    run(v, 0.2)
    assert mode(v) is Mode.HOLD and texts(v)[-1].startswith("Failsafe activated: entering Hold")
    run(v, 1.0)
    assert mode(v) is Mode.LAND


def test_speed_limit_parameters_drive_the_airframe() -> None:
    v = in_offboard()
    assert v.params["MPC_XY_VEL_MAX"] == v.airframe.max_speed_xy, "params show the airframe"
    assert v.set_param("MPC_XY_VEL_MAX", 4.0)
    run(v, 3.0, lambda x: sp_vel(x, 10.0, 0.0, 0.0))
    assert v.state.vel[0] == pytest.approx(4.0, rel=1e-3)
    assert not v.set_param("NO_SUCH_PARAM", 1.0)


def test_the_default_airframe_responds_as_measured() -> None:
    """Horizontal: ~0.1 s of dead time, then a first-order lag of ~0.65 s; vertical ~0.2 s."""
    v = in_offboard(vel=(0.0, 0.0, 0.0))
    v.airframe = PX4.default_airframe
    run(v, 2.0, lambda x: sp_vel(x, 0, 0, 0))
    t0, t63, first = v.t, None, None
    while v.t - t0 < 3.0:
        sp_vel(v, 2.0, 0.0, 0.0)
        v.step(0.01)
        if first is None and v.state.vel[0] > 0.01:
            first = v.t - t0
        if t63 is None and v.state.vel[0] >= 2.0 * 0.632:
            t63 = v.t - t0
    assert first == pytest.approx(0.1, abs=0.03)
    assert t63 is not None and t63 == pytest.approx(0.1 + 0.65, abs=0.1)
    run(v, 3.0, lambda x: sp_vel(x, 0, 0, 0))
    t0, t63 = v.t, None
    while v.t - t0 < 2.0:
        sp_vel(v, 0.0, 0.0, -1.0)  # climb
        v.step(0.01)
        if t63 is None and -v.state.vel[2] >= 0.632:
            t63 = v.t - t0
    assert t63 is not None and t63 == pytest.approx(0.1 + 0.2, abs=0.05), "vertical: ~0.2 s"


def test_integer_parameters_travel_bytewise() -> None:
    ap = Vehicle(1, HOME).autopilot
    wire = ap.encode_param(4.0, PARAM_INT32)
    assert struct.unpack("<i", struct.pack("<f", wire))[0] == 4
    assert ap.decode_param(wire, PARAM_INT32) == 4.0
    assert ap.encode_param(0.5, PARAM_REAL32) == 0.5 == ap.decode_param(0.5, PARAM_REAL32)
    assert math.isnan(ap.decode_param(1e39, PARAM_INT32)), "no float32 carries it"
    assert ap.param_set_accepted("COM_OBL_RC_ACT", PARAM_INT32)
    assert not ap.param_set_accepted("COM_OBL_RC_ACT", PARAM_REAL32), "PX4 ignores a wrong type"


def test_fast_config_takes_the_flavours_fast_params() -> None:
    cfg = VehicleConfig.fast(MIS_TAKEOFF_ALT=7.0)
    assert cfg.autopilot is PX4
    assert cfg.params == {**PX4.fast_params, "MIS_TAKEOFF_ALT": 7.0}
    v = Vehicle(3, HOME, config=cfg)
    assert v.params["MIS_TAKEOFF_ALT"] == 7.0 and v.params["MAV_SYS_ID"] == 3.0
    assert v.params["MPC_Z_VEL_MAX_UP"] == v.airframe.max_climb == 6.0, "params show it"


# ------------------------------------------------------------------ over UDP


@pytest.mark.timeout(30)
def test_statustext_only_for_a_ground_station_in_50_byte_chunks(
    mock_fleet: FleetFactory, raw_client: Client
) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast(COM_ARMABLE=0))
    c = raw_client(fleet.base_port)
    c.connect(gcs=False)
    fleet.wait_ready()
    c.heartbeat(mavlink.MAV_TYPE_ONBOARD_CONTROLLER)
    assert c.command(1, 400, 1.0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    c.poll(0.2)
    assert c.texts() == [], "no STATUSTEXT to a companion computer"
    assert fleet.state(1).statustexts[-1] == ARM_DENIED, "(said, to nobody)"
    c.heartbeat()  # MAV_TYPE_GCS: told at once what fails
    c.poll(0.2)
    assert c.texts() == ["Preflight Fail: Vehicle is in safety configuration"]
    mark = len(c.received)
    assert c.command(1, 400, 1.0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    c.poll(0.2)
    got = [m for m in c.received[mark:] if m.get_type() == "STATUSTEXT"]
    assert [m.text for m in got] == [
        "Preflight Fail: Vehicle is in safety configuration",
        "Arming denied: Resolve system health failures firs",
        "t\t",
    ]
    assert got[0].id == 0, "one chunk"
    assert got[1].id == got[2].id != 0 and (got[1].chunk_seq, got[2].chunk_seq) == (0, 1)
    assert all(m.severity == mavlink.MAV_SEVERITY_CRITICAL for m in got)


@pytest.mark.timeout(30)
def test_offboard_needs_a_stream_then_its_loss_lands(
    mock_fleet: FleetFactory, raw_client: Client
) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet, settle=False)
    # the failsafe parameters through the parameter protocol (COM_OBL_RC_ACT is an int32,
    # sent bytewise as PX4 does; sent as a float it is ignored, unanswered)
    as_float = struct.unpack("<f", struct.pack("<i", 4))[0]
    c.send(c.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", 4.0, mavlink.MAV_PARAM_TYPE_REAL32))
    assert not [m for m in c.poll(0.3) if m.get_type() == "PARAM_VALUE"]
    c.send(c.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", as_float, mavlink.MAV_PARAM_TYPE_INT32))
    pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 4
    c.send(c.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 0.5, mavlink.MAV_PARAM_TYPE_REAL32))
    c.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T" and m.param_value == 0.5)

    assert c.set_mode(1, 6) == mavlink.MAV_RESULT_ACCEPTED
    c.stream(1, (0.0, 0.0, 0.0), rate=1.5, seconds=0.8)  # below 2 Hz
    assert c.set_mode(1, 6) == mavlink.MAV_RESULT_ACCEPTED
    assert fleet.state(1).mode is Mode.HOLD, "acknowledged, not entered"
    c.stream(1, (0.0, 0.0, 0.0), rate=10.0, seconds=0.5)
    t_stop = c.last_setpoint
    mark = len(c.received)
    assert c.set_mode(1, 6) == mavlink.MAV_RESULT_ACCEPTED
    c.wait_for("HEARTBEAT", lambda m: m.custom_mode == OFFBOARD_MODE, 1, since=mark)
    hb = c.wait_for("HEARTBEAT", lambda m: m.custom_mode == LAND_MODE, 3)
    lag = time.monotonic() - t_stop
    # one 50 Hz tick of slack below; scheduling on a busy machine above
    assert 0.56 <= lag <= 1.1, f"LAND {lag:.2f} s after the last setpoint, COM_OF_LOSS_T 0.5"
    assert hb.system_status == mavlink.MAV_STATE_CRITICAL and hb.base_mode & ARMED
    assert "Failsafe activated\t" in c.texts(mark)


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
    assert fleet.state(1).position_ned[2] == pytest.approx(alt, abs=0.05)
    for _ in range(2):
        assert c.command(1, 21) == 0
    assert fleet.state(1).mode is Mode.LAND
    assert c.command(1, 400, 0.0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # in the air
    assert "Disarming denied: not landed\t" in c.texts()
