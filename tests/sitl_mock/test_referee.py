"""The referee (:mod:`sitl_mock.referee`): its geometry, and a scripted collision it catches."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.referee import Obstacle, Referee, clearance, clearances
from sitl_mock.vehicle import VehicleConfig
from tests.sitl_mock.mock_helpers import TWO_AND_OBSTACLES, Client, raw_takeoff

CYL = Obstacle("cylinder", (10.0, 5.0), 3.0, 20.0)
CONE = Obstacle("cone", (0.0, 0.0), 4.0, 8.0)


def test_cylinder_clearance_cases() -> None:
    assert clearance(CYL, (15.0, 5.0, 3.0)) == pytest.approx(2.0)  # beside
    assert clearance(CYL, (10.0, 5.0, 3.0)) == 0.0  # inside
    assert clearance(CYL, (11.0, 5.0, 25.0)) == pytest.approx(5.0)  # above the top
    assert clearance(CYL, (16.0, 5.0, 24.0)) == pytest.approx(5.0)  # off the rim: 3-4-5


def test_cone_clearance_cases() -> None:
    assert clearance(CONE, (0.0, 0.0, 9.0)) == pytest.approx(1.0)  # above the apex
    assert clearance(CONE, (1.0, 0.0, 2.0)) == 0.0  # inside: radius at z=2 is 3
    # beside the slant: distance to the line through (4, 0) and (0, 8)
    h, z = 4.0, 4.0
    assert clearance(CONE, (h, 0.0, z)) == pytest.approx(
        abs(h * 8 + (z - 8) * 4) / math.hypot(4, 8)
    )


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-5, 30)),
        min_size=1,
        max_size=20,
    )
)
def test_vectorised_clearance_matches_scalar(points: list[tuple[float, float, float]]) -> None:
    obs = [CYL, CONE]
    got = clearances(obs, np.array(points))
    want = [[clearance(o, p) for o in obs] for p in points]
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_referee_reports_each_contact_once() -> None:
    ref = Referee([CYL], vehicle_radius=0.2)
    far = np.array([[0.0, -20.0, 5.0], [5.0, -20.0, 5.0]])
    assert ref.check(0.0, [1, 2], far) == []
    touching = np.array([[13.1, 5.0, 5.0], [5.0, -20.0, 5.0]])
    new = ref.check(1.0, [1, 2], touching)
    assert [(c.system_id, c.other) for c in new] == [(1, "obstacle 0 (cylinder)")]
    assert ref.check(1.1, [1, 2], touching) == [], "a lasting contact is one contact"
    pair = np.array([[0.0, -20.0, 5.0], [0.3, -20.0, 5.0]])
    new = ref.check(2.0, [1, 2], pair)
    assert sorted((c.system_id, c.other) for c in new) == [(1, "vehicle 2"), (2, "vehicle 1")]
    assert len(ref.contacts) == 3


@pytest.mark.timeout(40)
def test_referee_catches_vehicle_flown_into_obstacle(
    tmp_path: Path, mock_fleet: FleetFactory, raw_client: Client
) -> None:
    path = tmp_path / "crash.yaml"
    path.write_text(TWO_AND_OBSTACLES)
    logs: list[str] = []
    fleet = mock_fleet(mission=path, config=VehicleConfig.fast(), log=logs.append)
    assert fleet.state(2).world_enu == pytest.approx((-4.0, 0.0, 0.0))
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet, settle=False)
    c.stream(1, (0.0, 0.0, 0.0), rate=20, seconds=0.4)
    assert c.set_mode(1, 6) == 0
    mark = len(c.received)
    # north, straight at the cylinder whose surface is 6 m away
    end = time.monotonic() + 6.0
    while time.monotonic() < end and not fleet.contacts:
        c.stream(1, (3.0, 0.0, 0.0), rate=20, seconds=0.1)
    (contact,) = fleet.contacts
    assert contact.system_id == 1 and contact.other == "obstacle 0 (cylinder)"
    assert contact.distance < 0.25
    assert contact.position[1] == pytest.approx(6.0 - 0.25, abs=0.1)
    c.stream(1, (0.0, 0.0, 0.0), rate=20, seconds=0.3)
    c.wait_for("STATUSTEXT", lambda m: "REFEREE" in m.text, 1.0, since=mark)
    assert any("contact with obstacle 0" in line for line in logs)
    summary = fleet.stop()
    v1, v2 = summary["vehicles"]
    assert v1["collisions"] == 1 and v2["collisions"] == 0
    assert summary["collisions"] == 1
