"""The mock's mission reader (:mod:`sitl_mock.mission`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl_mock.mission import MissionError, default_layout, fleet_layout, load_mission
from sitl_mock.ports import MockFleetError
from sitl_mock.referee import Obstacle


def test_mission_reader(tmp_path: Path) -> None:
    p = tmp_path / "m.yaml"
    p.write_text(
        """
version: 1
origin: {lat: 47.0, lon: 8.0, alt: 400.0}
vehicles:
  - {id: a, role: leader, start: [0, 0, 6], system_id: 3}
  - {id: b, role: follower, start: [-3, 0, 7], home: [-3, 4], system_id: 5}
obstacles:
  - {type: cone, center: [10, 10], radius: 2.0, height: 9.0}
planner: {vehicle_radius: 0.3}
"""
    )
    m = load_mission(p)
    assert m.origin == (47.0, 8.0, 400.0)
    assert [(v.system_id, v.home_enu) for v in m.vehicles] == [
        (3, (0.0, 0.0, 0.0)),
        (5, (-3.0, 4.0, 0.0)),
    ]
    assert m.obstacles == (Obstacle("cone", (10.0, 10.0), 2.0, 9.0),)
    assert m.vehicle_radius == 0.3
    p.write_text("vehicles:\n  - {start: [0, 0], system_id: 1}\n")
    with pytest.raises(MissionError, match=r"vehicles\[0\]\.start"):
        load_mission(p)


def test_default_layout_distinct_homes() -> None:
    m = default_layout(4)
    assert [v.system_id for v in m.vehicles] == [1, 2, 3, 4]
    assert len({v.home_enu for v in m.vehicles}) == 4


def test_fleet_layout(tmp_path: Path) -> None:
    assert len(fleet_layout(None, None).vehicles) == 1
    assert len(fleet_layout(3, None).vehicles) == 3
    p = tmp_path / "m.yaml"
    p.write_text("vehicles:\n  - {start: [0, 0, 5], system_id: 4}\n")
    assert [v.system_id for v in fleet_layout(None, p).vehicles] == [4]
    with pytest.raises(MockFleetError, match="count=2 but the mission has 1 vehicles"):
        fleet_layout(2, p)
