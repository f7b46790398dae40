"""The little of a mission file the mock needs (the format is in docs/design.md §3), read
with PyYAML.

``origin``, ``ground``, ``vehicles[*].system_id / start / home``, ``obstacles`` and
``planner.vehicle_radius``; everything else is ignored (the mission's own validator lives in
apf_mav, which the mock does not import).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from sitl_mock.ports import MockFleetError
from sitl_mock.referee import Obstacle

__all__ = [
    "DEFAULT_ORIGIN",
    "DEFAULT_SPACING",
    "MissionError",
    "MockMission",
    "MockVehicleSpec",
    "default_layout",
    "fleet_layout",
    "load_mission",
]

DEFAULT_ORIGIN = (47.397742, 8.545594, 488.0)
#: Without a mission, vehicles stand in a row along east, this many metres apart.
DEFAULT_SPACING = 5.0


class MissionError(ValueError):
    """A mission file the mock cannot use; names the file and the field."""

    def __init__(self, path: str, where: str, why: str) -> None:
        self.path = path
        self.where = where
        self.why = why
        super().__init__(f"{path}: {where}: {why}")


@dataclass(frozen=True)
class MockVehicleSpec:
    system_id: int
    home_enu: tuple[float, float, float]


@dataclass(frozen=True)
class MockMission:
    origin: tuple[float, float, float]
    vehicles: tuple[MockVehicleSpec, ...]
    obstacles: tuple[Obstacle, ...] = ()
    vehicle_radius: float = 0.2


def default_layout(count: int, origin: tuple[float, float, float] = DEFAULT_ORIGIN) -> MockMission:
    """``count`` vehicles, system ids 1..count, homes in a row east of ``origin``."""
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    specs = tuple(
        MockVehicleSpec(s, (DEFAULT_SPACING * (s - 1), 0.0, 0.0)) for s in range(1, count + 1)
    )
    return MockMission(origin, specs)


def _num(path: str, where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise MissionError(path, where, f"expected a number, got {v!r}")
    return float(v)


def _vec(path: str, where: str, v: Any, n: int) -> list[float]:
    if not isinstance(v, list) or len(v) != n:
        raise MissionError(path, where, f"expected a list of {n} numbers, got {v!r}")
    return [_num(path, f"{where}[{i}]", x) for i, x in enumerate(v)]


def load_mission(path: str | Path) -> MockMission:
    """Read the fields the mock needs from a mission YAML file."""
    p = str(path)
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as e:
        raise MissionError(p, "file", str(e)) from e
    if not isinstance(doc, dict):
        raise MissionError(p, "top level", "expected a mapping")
    o = doc.get("origin")
    if o is None:
        origin = DEFAULT_ORIGIN
    elif isinstance(o, dict):
        lat, lon, alt = (_num(p, f"origin.{k}", o.get(k)) for k in ("lat", "lon", "alt"))
        origin = (lat, lon, alt)
    else:
        raise MissionError(p, "origin", "expected {lat, lon, alt}")
    ground_v = doc.get("ground", 0.0)
    ground = 0.0 if ground_v is None else _num(p, "ground", ground_v)
    vs = doc.get("vehicles")
    if not isinstance(vs, list) or not vs:
        raise MissionError(p, "vehicles", "expected a non-empty list")
    specs: list[MockVehicleSpec] = []
    seen: set[int] = set()
    for i, v in enumerate(vs):
        w = f"vehicles[{i}]"
        if not isinstance(v, dict):
            raise MissionError(p, w, "expected a mapping")
        sid = v.get("system_id", i + 1)
        if isinstance(sid, bool) or not isinstance(sid, int) or not 1 <= sid <= 255:
            raise MissionError(p, f"{w}.system_id", f"expected an integer 1..255, got {sid!r}")
        if sid in seen:
            raise MissionError(p, f"{w}.system_id", f"duplicate system id {sid}")
        seen.add(sid)
        start = _vec(p, f"{w}.start", v.get("start"), 3)
        home_v = v.get("home")
        home = start[:2] if home_v is None else _vec(p, f"{w}.home", home_v, 2)
        specs.append(MockVehicleSpec(sid, (home[0], home[1], ground)))
    obstacles: list[Obstacle] = []
    for i, ob in enumerate(doc.get("obstacles") or []):
        w = f"obstacles[{i}]"
        if not isinstance(ob, dict):
            raise MissionError(p, w, "expected a mapping")
        kind = ob.get("type")
        if kind not in ("cylinder", "cone"):
            raise MissionError(p, f"{w}.type", f"expected cylinder or cone, got {kind!r}")
        c = _vec(p, f"{w}.center", ob.get("center"), 2)
        r = _num(p, f"{w}.radius", ob.get("radius"))
        h = _num(p, f"{w}.height", ob.get("height"))
        if r <= 0 or h <= 0:
            raise MissionError(p, w, "radius and height must be > 0")
        obstacles.append(Obstacle(str(kind), (c[0], c[1]), r, h))
    planner = doc.get("planner") or {}
    radius = 0.2
    if isinstance(planner, dict) and planner.get("vehicle_radius") is not None:
        radius = _num(p, "planner.vehicle_radius", planner["vehicle_radius"])
    return MockMission((origin[0], origin[1], origin[2]), tuple(specs), tuple(obstacles), radius)


def fleet_layout(count: int | None, mission: str | Path | MockMission | None) -> MockMission:
    """The vehicles of a fleet started with ``count`` and/or ``mission`` (a path or a mission):
    the mission's, or ``count`` in a row (1 without either)."""
    if mission is None:
        return default_layout(count or 1)
    m = mission if isinstance(mission, MockMission) else load_mission(mission)
    if count is not None and count != len(m.vehicles):
        raise MockFleetError(f"count={count} but the mission has {len(m.vehicles)} vehicles")
    return m
