"""The vehicle model (:mod:`sitl_mock.vehicle`, :mod:`sitl_mock.dynamics`): seeded noise and
wind, ground contact, the land detector's states."""

from __future__ import annotations

import pytest

from sitl_mock.dynamics import AirframeParams, PointMass, step
from sitl_mock.vehicle import Vehicle, VehicleConfig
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
