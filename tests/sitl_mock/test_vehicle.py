"""The vehicle model (:mod:`sitl_mock.vehicle`, :mod:`sitl_mock.dynamics`): seeded noise and
wind, ground contact, the dead time, each flavour's airframe and boot, the land detector."""

from __future__ import annotations

import math

import pytest

from sitl_mock.ardupilot import ArduCopter
from sitl_mock.autopilot import LandedState
from sitl_mock.dynamics import AirframeParams, PointMass, step
from sitl_mock.px4 import PX4
from sitl_mock.vehicle import AUTOPILOTS, Vehicle, VehicleConfig, autopilot_named
from tests.sitl_mock.vehicle_helpers import DT, HOME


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


def test_dead_time_delays_setpoints_not_the_firmwares_own_commands() -> None:
    af = AirframeParams(tau=0.2, dead_time=0.1)
    for delayed, first_move in ((True, 0.1 + DT), (False, DT)):
        s = PointMass(pos=[0.0, 0.0, -5.0])
        step(s, af, (0.0, 0.0, 0.0), None, None, DT, delayed=delayed)  # hovering
        t = 0.0
        while s.vel[0] == 0.0:
            step(s, af, (1.0, 0.0, 0.0), None, None, DT, delayed=delayed)
            t += DT
        assert t == pytest.approx(first_move, abs=DT / 2), delayed
    s = PointMass(pos=[0.0, 0.0, -5.0], vel=[2.0, 0.0, 0.0])
    step(s, af, (2.0, 0.0, 0.0), None, None, DT)
    step(s, af, None, None, None, DT)
    assert s.acc[2] == pytest.approx(9.80665), "no thrust acts at once"


def test_each_flavour_has_its_airframe_and_boot() -> None:
    px4 = Vehicle(1, HOME)
    assert px4.airframe == PX4.default_airframe and px4.boot == dict(PX4.boot_times)
    ap = Vehicle(1, HOME, config=VehicleConfig(autopilot=ArduCopter))
    assert ap.airframe == ArduCopter.default_airframe
    slow = VehicleConfig(autopilot=ArduCopter, ready_delay=24.0).boot_schedule()
    assert slow["ekf_gps"] == 24.0 and slow["standby"] == pytest.approx(5.0), "proportions kept"
    assert autopilot_named(" ArduPilot ") is ArduCopter and AUTOPILOTS["px4"] is PX4
    with pytest.raises(ValueError, match="unknown autopilot 'inav': expected one of px4, ard"):
        autopilot_named("inav")


def test_land_detector_waits_the_flavours_delay_after_touchdown() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    for _ in range(20):
        v.step(DT)
    v.command(400, (1, 0, 0, 0, 0, 0, 0))
    v.command(22, (math.nan,) * 7)
    for _ in range(200):
        v.step(DT)
    v.command(21, (0,) * 7)
    while not v.state.on_ground():
        v.step(DT)
    touchdown = v.t
    while v.in_air:
        assert v.landed_state is LandedState.LANDING
        v.step(DT)
    assert v.t - touchdown == pytest.approx(v.autopilot.land_detect_delay(), abs=DT)
    assert v.autopilot.land_detect_delay() == pytest.approx(0.5), "5 s, a tenth when fast"
