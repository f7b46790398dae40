"""Fixtures of the flight tests: short missions written to tmp_path, a fast mock fleet.

Every flight here is real: MAVSDK 4 over UDP loopback to ``sitl_mock`` vehicles, on free
ports (never PX4's defaults).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from sitl_mock.testing import MockFleet
from sitl_mock.vehicle import VehicleConfig

MissionFactory = Callable[..., Path]

#: A short mission: a leader and two followers, 10 m to the goal, one obstacle beside the
#: way. Overrides are merged into ``flight:`` (and ``**top`` into the document).
SHORT: dict[str, Any] = {
    "version": 1,
    "name": "short",
    "origin": {"lat": 47.397742, "lon": 8.545594, "alt": 488.0},
    "ground": 0.0,
    "goal": [10.0, 6.0, 5.0],
    "vehicles": [
        {"id": "leader", "role": "leader", "start": [0, 0, 4], "home": [0, 0],
         "system_id": 1, "connection": "mock"},
        {"id": "f1", "role": "follower", "start": [-3, 0, 4], "home": [-3, 0],
         "slot": {"offset": [-3, 0, 0]}, "system_id": 2, "connection": "mock"},
        {"id": "f2", "role": "follower", "start": [0, -3, 4], "home": [0, -3],
         "slot": {"offset": [0, -3, 0]}, "system_id": 3, "connection": "mock"},
    ],
    "obstacles": [{"type": "cylinder", "center": [5.0, 8.0], "radius": 1.0, "height": 20.0}],
    "flight": {"on_arrival": "land", "on_abort": "land", "arrival_hold_s": 1.0},
}  # fmt: skip


@pytest.fixture
def short_mission(tmp_path: Path) -> MissionFactory:
    """``short_mission(on_abort="hold", goal=[...])``: the path of a short mission file."""

    def make(name: str = "short", vehicles: list[dict[str, Any]] | None = None,
             **overrides: Any) -> Path:  # fmt: skip
        doc = yaml.safe_load(yaml.safe_dump(SHORT))
        doc["name"] = name
        if vehicles is not None:
            doc["vehicles"] = vehicles
        for key, value in overrides.items():
            if (key in doc and not isinstance(doc[key], dict)) or key in ("origin",):
                doc[key] = value
            else:
                doc["flight"][key] = value
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        return path

    return make


@pytest.fixture
def fast_fleet() -> Iterator[Callable[..., MockFleet]]:
    """``fast_fleet(mission_path, tlog=None)``: an in-process mock fleet of sped-up vehicles
    (quick climbs and landings); stopped at teardown, and internal mock errors fail the test."""
    started: list[MockFleet] = []

    def start(mission: Path, **kw: Any) -> MockFleet:
        kw.setdefault("config", VehicleConfig.fast())
        fleet = MockFleet.start(mission=mission, **kw)
        started.append(fleet)
        return fleet

    yield start
    errors: list[str] = []
    for fleet in started:
        errors += fleet.stop()["errors"]
    assert not errors, f"mock fleet errors: {errors}"
