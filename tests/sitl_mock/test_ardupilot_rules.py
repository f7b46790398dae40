"""ArduCopter's rules (:mod:`sitl_mock.ardupilot`), each as measured on ArduCopter 4.6.2 SITL:
on the vehicle alone in simulated time, then as a raw pymavlink ground station sees them."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.ardupilot import BOOT_TIMES, MODES, ArduCopter
from sitl_mock.autopilot import (
    CMD_COMPONENT_ARM_DISARM,
    CMD_NAV_LAND,
    CMD_NAV_TAKEOFF,
    CMD_RUN_PREARM_CHECKS,
    PARAM_INT8,
    PARAM_INT16,
    PARAM_INT32,
    PARAM_REAL32,
    LandedState,
    Mode,
    Result,
)
from sitl_mock.dynamics import PointMass, step
from sitl_mock.faults import VehicleFaults
from sitl_mock.framing import Packer
from sitl_mock.px4 import PX4
from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.telemetry import Telemetry
from sitl_mock.vehicle import Vehicle, VehicleConfig
from tests.sitl_mock.mock_helpers import PREARM, Client
from tests.sitl_mock.vehicle_helpers import (
    DT,
    GCS,
    HOME,
    arm,
    armed,
    copter,
    copter_airborne,
    custom_mode,
    disarm,
    landed,
    mode,
    run,
    run_until,
    set_mode,
    slow_copter,
    sp_vel,
    texts,
)

STABILIZE, ALT_HOLD, GUIDED, LOITER, RTL, LAND, POSHOLD, BRAKE = 0, 2, 4, 5, 6, 9, 16, 17
NOT_ARMABLE = {
    3: "AUTO",
    6: "RTL",
    7: "CIRCLE",
    9: "LAND",
    17: "BRAKE",
    19: "AVOID_ADSB",
    21: "SMARTRTL",
}
ARMABLE = (0, 1, 2, 4, 5, 11, 16, 18, 20, 24)


def takeoff(v: Vehicle, alt: float) -> Result:
    return v.command(CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, alt))


def prearm_bit(v: Vehicle) -> bool:
    return bool(v.autopilot.sensor_bits()[2] & PREARM)


def status(v: Vehicle) -> int:
    return v.autopilot.system_status()


def gcs_heartbeat(v: Vehicle) -> None:
    v.note_heartbeat(*GCS)


# ------------------------------------------------------------------ identity and boot


def test_heartbeat_identity() -> None:
    v = copter()
    ap = v.autopilot
    assert (ap.mav_autopilot, ap.mav_type) == (3, 2)
    assert (ap.custom_mode(), ap.base_mode(), ap.mode_name()) == (STABILIZE, 81, "STABILIZE")
    assert set_mode(v, GUIDED) is Result.ACCEPTED
    assert (ap.custom_mode(), ap.base_mode()) == (GUIDED, 89)
    assert arm(v) is Result.ACCEPTED
    assert ap.base_mode() == 89 + 128 and status(v) == mavlink.MAV_STATE_ACTIVE
    assert ArduCopter.flight_sw_version >> 8 == (4 << 16) | (6 << 8) | 2, "4.6.2"
    assert not ArduCopter.heartbeat_on_arming, "arming shows with the next 1 Hz heartbeat"


def test_boot_order_gps_fix_home_prearm_in_stabilize_then_in_guided() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig(autopilot=ArduCopter))
    b = v.boot
    assert b["standby"] < b["gps_fix"] < b["home"] < b["prearm_manual"] < b["ekf_gps"]
    assert b == BOOT_TIMES, "the default boot, shorter than the measured ~41 s"
    seen: list[tuple[str, float]] = []

    def watch(x: Vehicle) -> None:
        ap = x.autopilot
        now = {
            "standby": status(x) == mavlink.MAV_STATE_STANDBY,
            "fix": ap.global_position_known(),
            "home": ap.home_known(),
            "prearm_stabilize": prearm_bit(x),
        }
        for name, on in now.items():
            if on and name not in dict(seen):
                seen.append((name, x.t))

    assert status(v) == mavlink.MAV_STATE_BOOT
    assert v.autopilot.ekf_flags() == 0x0400, "EKF_STATUS_REPORT: uninitialised"
    run(v, b["prearm_manual"] + 0.1, watch)
    assert v.autopilot.ekf_flags() == 0x00A7, "no absolute position yet: MAVSDK says not ok"
    assert [n for n, _ in seen] == ["standby", "fix", "home", "prearm_stabilize"]
    assert set_mode(v, GUIDED) is Result.ACCEPTED, "GUIDED is taken before the EKF uses GPS"
    assert not prearm_bit(v), "...but its prearm checks need a position"
    assert arm(v) is Result.FAILED and texts(v)[-1] == "Arm: Need Position Estimate"
    run_until(v, prearm_bit, 10.0)
    assert v.t == pytest.approx(b["ekf_gps"], abs=0.05)
    assert v.autopilot.ekf_flags() == 0x033F and v.autopilot.local_position_known()
    assert [t for t in texts(v) if t.startswith(("ArduPilot", "EKF3"))] == [
        "ArduPilot Ready",
        "EKF3 IMU0 origin set",
        "EKF3 IMU0 is using GPS",
    ]


def test_ready_delay_scales_the_boot_keeping_its_order() -> None:
    cfg = VehicleConfig.fast_for(ArduCopter)
    sched = cfg.boot_schedule()
    assert sched["ekf_gps"] == pytest.approx(0.2)
    assert sorted(sched, key=sched.__getitem__) == list(BOOT_TIMES)


def test_global_position_is_zero_before_the_gps_fix() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig(autopilot=ArduCopter))
    tel = Telemetry(v, Packer(1).mav, VehicleFaults())
    run(v, 3.0)
    gpi = tel.build(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    assert gpi is not None and (gpi.lat, gpi.lon, gpi.alt) == (0, 0, 0), "sent from boot, empty"
    assert tel.build(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED) is None
    run(v, BOOT_TIMES["gps_fix"] - 3.0 + 0.1)
    gpi = tel.build(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    assert gpi is not None and gpi.lat == round(HOME[0] * 1e7)
    assert gpi.alt == round(HOME[2] * 1000)
    assert not v.autopilot.local_position_known(), "LOCAL_POSITION_NED once the EKF uses GPS"


def test_a_mode_set_before_standby_is_undone() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig(autopilot=ArduCopter))
    run(v, 1.0)
    assert set_mode(v, GUIDED) is Result.ACCEPTED and custom_mode(v) == GUIDED
    run(v, BOOT_TIMES["standby"])
    assert custom_mode(v) == STABILIZE, "INITIAL_MODE at STANDBY"


# ------------------------------------------------------------------ modes and arming


def test_the_mode_table() -> None:
    v = copter()
    for number, m in MODES.items():
        if m.init_fails is None:
            assert set_mode(v, number) is Result.ACCEPTED, m.label
            assert custom_mode(v) == number
    assert set_mode(v, STABILIZE) is Result.ACCEPTED
    for number in (8, 10, 12, 13, 26, 99):
        assert set_mode(v, number) is Result.FAILED
        assert texts(v)[-1] == f"No such mode {number}"
    assert set_mode(v, 23) is Result.FAILED
    assert texts(v)[-2:] == ["Set FOLL_ENABLE = 1", "Mode change to FOLLOW failed: init failed"]
    assert set_mode(v, 27) is Result.FAILED
    assert texts(v)[-1] == (
        "Mode change to AUTO RTL failed: No return path or landing sequence found"
    )
    assert custom_mode(v) == STABILIZE, "a failed change keeps the mode"


@pytest.mark.parametrize("number", ARMABLE)
def test_arming_in_the_armable_modes(number: int) -> None:
    v = copter()
    assert set_mode(v, number) is Result.ACCEPTED
    assert arm(v) is Result.ACCEPTED and texts(v)[-1] in ("Arming motors", "waiting for throw")
    assert arm(v) is Result.ACCEPTED, "arming when armed"


@pytest.mark.parametrize(("number", "name"), list(NOT_ARMABLE.items()))
def test_arming_refused_elsewhere_failed_with_its_text(number: int, name: str) -> None:
    v = copter()
    assert set_mode(v, number) is Result.ACCEPTED
    assert not prearm_bit(v)
    assert arm(v) is Result.FAILED, "never TEMPORARILY_REJECTED"
    assert texts(v)[-1] == f"Arm: {name} mode not armable"
    assert v.command(CMD_RUN_PREARM_CHECKS, (0,) * 7) is Result.ACCEPTED
    assert texts(v)[-1] == f"PreArm: {name} mode not armable"


def test_arming_refused_before_the_checks_pass() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig(autopilot=ArduCopter))
    run(v, BOOT_TIMES["standby"] + 0.1)
    assert arm(v) is Result.FAILED and texts(v)[-1] == "Arm: AHRS: waiting for home"
    run(v, BOOT_TIMES["home"] - BOOT_TIMES["standby"])
    assert arm(v) is Result.FAILED and texts(v)[-1] == "Arm: Gyros inconsistent"
    run(v, BOOT_TIMES["prearm_manual"] - BOOT_TIMES["home"])
    assert arm(v) is Result.ACCEPTED, "STABILIZE needs no position"


def test_disarm_in_the_air_failed_forced_falls() -> None:
    v = copter_airborne()
    assert disarm(v) is Result.FAILED and armed(v)
    assert texts(v)[-1] != "Disarming motors", "no text"
    assert v.command(CMD_COMPONENT_ARM_DISARM, (0, 21196, 0, 0, 0, 0, 0)) is Result.ACCEPTED
    run(v, 3.0)
    assert not armed(v) and v.state.on_ground()


def test_home_resets_on_arming() -> None:
    v = copter()
    assert v.home == pytest.approx(HOME, abs=1e-7), "no PX4 offset on ArduCopter"
    v.state.pos[0] = 3.0  # carried elsewhere on the ground
    assert set_mode(v, GUIDED) is Result.ACCEPTED and arm(v) is Result.ACCEPTED
    assert v.home_ned[0] == 3.0 and v.home_version == 1


# ------------------------------------------------------------------ GUIDED


def test_takeoff_needs_guided_armed_on_the_ground_and_stays_guided() -> None:
    v = copter()
    assert takeoff(v, 4.0) is Result.FAILED, "disarmed"
    arm(v)
    assert takeoff(v, 4.0) is Result.FAILED, "STABILIZE"
    disarm(v)
    set_mode(v, GUIDED)
    arm(v)
    assert takeoff(v, math.nan) is Result.FAILED
    assert takeoff(v, 4.0) is Result.ACCEPTED
    states = [landed(v)]

    def note(x: Vehicle) -> None:
        if landed(x) is not states[-1]:
            states.append(landed(x))

    run_until(v, lambda x: x.mode is Mode.HOLD and x.in_air, 10.0, note)
    run(v, 1.0, note)
    assert states == [LandedState.ON_GROUND, LandedState.TAKEOFF, LandedState.IN_AIR]
    assert custom_mode(v) == GUIDED and v.state.height() == pytest.approx(4.0, abs=0.05)
    assert takeoff(v, 6.0) is Result.FAILED, "in the air"


def test_takeoff_on_the_measured_profile() -> None:
    """The default airframe and parameters to 7 m (measured: no motion for 2.5 s, peak climb
    2.15 m/s, 95 % at 7.4 s, no overshoot)."""
    v = slow_copter()
    set_mode(v, GUIDED)
    arm(v)
    takeoff(v, 7.0)
    t0, first, t95, climb, peak = v.t, None, None, 0.0, 0.0
    taking_off = None
    while v.t - t0 < 12.0:
        v.step(DT)
        h = v.state.height()
        if taking_off is None and landed(v) is LandedState.TAKEOFF:
            taking_off = v.t - t0
        climb, peak = max(climb, -v.state.vel[2]), max(peak, h)
        if first is None and h > 0.01:
            first = v.t - t0
        if t95 is None and h >= 0.95 * 7.0:
            t95 = v.t - t0
    assert first is not None and first == pytest.approx(2.5, abs=0.3)
    assert taking_off == pytest.approx(2.5, abs=DT), "landed_state 3 as the spool-up ends"
    assert t95 is not None and t95 == pytest.approx(7.43, abs=0.6)
    assert climb == pytest.approx(2.15, abs=0.25)
    assert peak <= 7.0 * 1.01, "no overshoot to speak of (measured: none)"


def test_setpoints_only_in_guided() -> None:
    v = copter_airborne()
    assert set_mode(v, BRAKE) is Result.ACCEPTED
    run(v, 2.0, lambda x: sp_vel(x, 1.0, 0.0, 0.0))
    assert abs(v.state.vel[0]) < 0.01, "BRAKE ignores them"
    assert set_mode(v, GUIDED) is Result.ACCEPTED
    run(v, 2.0, lambda x: sp_vel(x, 1.0, 0.0, 0.0))
    assert v.state.vel[0] == pytest.approx(1.0, abs=0.02), "GUIDED flies the next one"


def test_guid_timeout_the_last_velocity_holds_then_it_stops_in_guided() -> None:
    v = copter_airborne(GUID_TIMEOUT=1.5)
    run(v, 1.0, lambda x: sp_vel(x, 2.0, 0.0, 0.0))
    said = len(texts(v))
    run(v, 1.4)
    assert v.state.vel[0] == pytest.approx(2.0, abs=0.02), "within GUID_TIMEOUT"
    run(v, 0.2)
    assert mode(v) is Mode.HOLD and custom_mode(v) == GUIDED
    run(v, 3.0)
    assert abs(v.state.vel[0]) < 0.01 and len(texts(v)) == said, "no mode change, no text"


def test_offboard_start_needs_no_stream() -> None:
    v = copter_airborne()
    assert set_mode(v, BRAKE) is Result.ACCEPTED
    assert set_mode(v, GUIDED) is Result.ACCEPTED, "no OFFBOARD 2 Hz rule"


def test_the_default_airframe_stops_as_measured() -> None:
    """Command delay 0.325 s, τ 0.45 s, |a| ≤ 2.5 m/s²: stop distances 0.71 / 1.69 / 3.10 m."""
    af = ArduCopter.default_airframe
    for v0, measured in ((1.0, 0.71), (2.0, 1.69), (3.0, 3.10)):
        s = PointMass(pos=[0.0, 0.0, -5.0])
        for _ in range(500):
            step(s, af, (v0, 0.0, 0.0), None, None, DT)
        n0 = s.pos[0]
        for _ in range(500):
            step(s, af, (0.0, 0.0, 0.0), None, None, DT)
        assert s.pos[0] - n0 == pytest.approx(measured, abs=0.12), v0
        assert max(abs(a) for a in s.acc) <= 2.5 + 1e-9


# ------------------------------------------------------------------ the GCS failsafe


def fs_copter(**params: float) -> Vehicle:
    p = {"SYSID_MYGCS": 245, "FS_GCS_ENABLE": 5, "FS_GCS_TIMEOUT": 1.0, **params}
    return copter_airborne(**p)


def test_gcs_failsafe_clock_starts_with_a_heartbeat_from_sysid_mygcs() -> None:
    v = fs_copter()
    run(v, 3.0)
    assert custom_mode(v) == GUIDED, "no heartbeat from 245 yet: no clock"
    v.note_heartbeat(246, mavlink.MAV_TYPE_GCS)
    run(v, 3.0)
    assert custom_mode(v) == GUIDED, "another system's heartbeats do not count"
    v.note_heartbeat(245, mavlink.MAV_TYPE_GENERIC)  # any MAV_TYPE
    run(v, 1.06)
    assert custom_mode(v) == GUIDED
    run(v, 0.1)
    assert custom_mode(v) == LAND and texts(v)[-1] == "GCS Failsafe"
    assert status(v) == mavlink.MAV_STATE_CRITICAL


def test_gcs_failsafe_land_pauses_then_descends_and_stays_critical_until_cleared() -> None:
    v = fs_copter()
    gcs_heartbeat(v)
    run_until(v, lambda x: custom_mode(x) == LAND, 2.0)
    h = v.state.height()
    run(v, 0.35)  # the 4 s pause, in the fast config's tenth
    assert v.state.height() == pytest.approx(h, abs=0.02)
    run_until(v, lambda x: not x.armed, 10.0)
    assert status(v) == mavlink.MAV_STATE_CRITICAL, "sticky after the landing"
    assert arm(v) is Result.FAILED and texts(v)[-1] == "Arm: GCS failsafe on"
    gcs_heartbeat(v)
    assert texts(v)[-1] == "GCS Failsafe Cleared" and status(v) == mavlink.MAV_STATE_STANDBY
    assert set_mode(v, GUIDED) is Result.ACCEPTED and arm(v) is Result.ACCEPTED


@pytest.mark.parametrize(
    ("enable", "after", "flies"),
    [(7, BRAKE, Mode.HOLD), (1, RTL, Mode.RTL), (3, 21, Mode.RTL), (42, RTL, Mode.RTL)],
)
def test_gcs_failsafe_actions(enable: int, after: int, flies: Mode) -> None:
    v = fs_copter(FS_GCS_ENABLE=enable)
    gcs_heartbeat(v)
    run(v, 1.3)
    assert (custom_mode(v), mode(v)) == (after, flies)
    if enable == 7:
        run(v, 5.0)
        assert armed(v) and v.in_air, "Brake or Land: BRAKE, hovering"


def test_gcs_failsafe_exceptions() -> None:
    off = fs_copter(FS_GCS_ENABLE=0)
    gcs_heartbeat(off)
    run(off, 3.0)
    assert custom_mode(off) == GUIDED and "GCS Failsafe" not in texts(off), "FS_GCS_ENABLE 0"
    v = fs_copter(FS_OPTIONS=16 | 4)  # bit 2 is the RC failsafe's: no effect here
    gcs_heartbeat(v)
    run(v, 1.3)
    assert custom_mode(v) == LAND
    w = fs_copter()
    set_mode(w, LOITER)  # a pilot's mode, and FS_OPTIONS' default bit 4
    gcs_heartbeat(w)
    run(w, 1.3)
    assert custom_mode(w) == LOITER and texts(w)[-1] == "GCS Failsafe: Continuing Pilot Control"
    g = copter(SYSID_MYGCS=245, FS_GCS_ENABLE=5, FS_GCS_TIMEOUT=1.0)
    set_mode(g, GUIDED)
    arm(g)
    gcs_heartbeat(g)
    run(g, 1.3)
    assert not armed(g) and texts(g)[-2:] == ["GCS Failsafe: Disarming", "Disarming motors"]
    d = copter(SYSID_MYGCS=245, FS_GCS_ENABLE=5, FS_GCS_TIMEOUT=1.0)
    gcs_heartbeat(d)
    run(d, 1.3)
    assert texts(d)[-1] == "GCS Failsafe" and custom_mode(d) == STABILIZE, "disarmed: no action"
    assert arm(d) is Result.FAILED and texts(d)[-1] == "Arm: GCS failsafe on", "flag set"


# ------------------------------------------------------------------ landing


def test_land_disarms_at_land_detection() -> None:
    v = copter_airborne(2.0)
    assert v.command(CMD_NAV_LAND, (0,) * 7) is Result.ACCEPTED and custom_mode(v) == LAND
    assert landed(v) is LandedState.LANDING
    run_until(v, lambda x: x.state.on_ground(), 10.0)
    t = run_until(v, lambda x: not x.armed, 5.0)
    assert t == pytest.approx(2.0 * 0.1, abs=0.05), "~2 s after touchdown (fast: a tenth)"
    assert texts(v)[-1] == "Disarming motors" and custom_mode(v) == LAND


def test_a_guided_landing_disarms_disarm_delay_later() -> None:
    v = copter_airborne(2.0, DISARM_DELAY=3)
    run_until(v, lambda x: not x.in_air, 10.0, lambda x: sp_vel(x, 0, 0, 1.0))
    assert armed(v) and custom_mode(v) == GUIDED
    run(v, 2.9, lambda x: sp_vel(x, 0, 0, 1.0))
    assert armed(v)
    run(v, 0.2, lambda x: sp_vel(x, 0, 0, 1.0))
    assert not armed(v) and custom_mode(v) == GUIDED


def test_armed_without_takeoff_disarms_disarm_delay_later() -> None:
    v = copter(DISARM_DELAY=2)
    set_mode(v, GUIDED)
    arm(v)
    run(v, 1.9)
    assert armed(v)
    run(v, 0.2)
    assert not armed(v)


def test_land_descends_slowly_below_land_alt_low() -> None:
    v = copter_airborne(8.0, LAND_ALT_LOW=500, WPNAV_SPEED_DN=400, LAND_SPEED=100)
    v.command(CMD_NAV_LAND, (0,) * 7)
    run(v, 1.0)
    assert v.state.vel[2] == pytest.approx(4.0, abs=0.05), "WPNAV_SPEED_DN above 5 m"
    run_until(v, lambda x: x.state.height() < 3.0, 5.0)
    run(v, 0.5)
    assert v.state.vel[2] == pytest.approx(1.0, abs=0.05), "LAND_SPEED below it"


# ------------------------------------------------------------------ parameters


def test_parameters_have_their_real_types_and_no_px4_names() -> None:
    v = copter()
    t = v.param_types
    assert (t["FS_GCS_ENABLE"], t["DISARM_DELAY"], t["SYSID_ENFORCE"]) == (PARAM_INT8,) * 3
    assert (t["SYSID_MYGCS"], t["LAND_SPEED"], t["RTL_ALT"]) == (PARAM_INT16,) * 3
    assert (t["FS_OPTIONS"], t["GUID_OPTIONS"]) == (PARAM_INT32,) * 2
    assert (t["FS_GCS_TIMEOUT"], t["GUID_TIMEOUT"], t["WPNAV_SPEED"]) == (PARAM_REAL32,) * 3
    assert v.params["SYSID_MYGCS"] == 255 and v.params["FS_OPTIONS"] == 16
    assert not set(t) & set(PX4.param_defaults), "no PX4 parameter names"
    ap = v.autopilot
    assert ap.encode_param(5.0, PARAM_INT8) == 5.0, "a plain float, not bytewise"
    assert ap.param_set_accepted("FS_GCS_ENABLE", PARAM_REAL32), "a wrong type is applied"
    assert v.set_param("FS_GCS_ENABLE", 5.5) and v.params["FS_GCS_ENABLE"] == 5.0, "truncated"
    assert v.set_param("FS_GCS_ENABLE", 300) and v.params["FS_GCS_ENABLE"] == 127, "INT8"


# ------------------------------------------------------------------ over UDP


@pytest.mark.timeout(30)
def test_over_udp_statustext_to_everyone_parameters_ess_on_request(
    mock_fleet: FleetFactory, raw_client: Client
) -> None:
    fleet = mock_fleet(1, autopilot="ardupilot", config=VehicleConfig.fast_for(ArduCopter))
    c = raw_client(fleet.base_port)
    c.connect(gcs=False)  # no heartbeat at all: ArduPilot still talks
    fleet.wait_ready()
    hb = c.wait_for("HEARTBEAT")
    assert (hb.autopilot, hb.type, hb.custom_mode) == (3, 2, STABILIZE)
    mark = len(c.received)
    assert c.command(1, 176, 1, BRAKE) == mavlink.MAV_RESULT_ACCEPTED
    assert c.command(1, 400, 1.0) == mavlink.MAV_RESULT_FAILED
    c.poll(0.2)
    assert "Arm: BRAKE mode not armable" in c.texts(mark)
    hb = c.wait_for("HEARTBEAT", lambda m: m.custom_mode == BRAKE, 0.5, since=mark)
    assert hb.base_mode == 89

    c.send(c.mav.param_request_read_encode(1, 1, b"SYSID_MYGCS", -1))
    pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "SYSID_MYGCS")
    assert (pv.param_value, pv.param_type) == (255.0, mavlink.MAV_PARAM_TYPE_INT16)
    c.send(c.mav.param_set_encode(1, 1, b"FS_GCS_ENABLE", 5.5, mavlink.MAV_PARAM_TYPE_REAL32))
    pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "FS_GCS_ENABLE")
    assert (pv.param_value, pv.param_type) == (5.0, mavlink.MAV_PARAM_TYPE_INT8)
    c.send(c.mav.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", 8.0, mavlink.MAV_PARAM_TYPE_REAL32))
    c.send(c.mav.param_request_read_encode(1, 1, b"NAV_DLL_ACT", -1))
    assert not [m for m in c.poll(0.3) if m.get_type() == "PARAM_VALUE"], "no answer at all"

    assert not [m for m in c.received if m.get_type() == "EXTENDED_SYS_STATE"]
    ess = mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
    assert c.command(1, 511, ess, 100_000) == mavlink.MAV_RESULT_ACCEPTED
    n = sum(m.get_type() == "EXTENDED_SYS_STATE" for m in c.poll(1.0))
    assert 8 <= n <= 12, "10 Hz once asked for"
    assert c.command(1, 512, 435) == mavlink.MAV_RESULT_FAILED, "AVAILABLE_MODES"
    assert c.command(1, 31000) == mavlink.MAV_RESULT_UNSUPPORTED
