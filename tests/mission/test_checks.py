"""Preflight, the mission part: one test per rule, each asserting the exact one-line message."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from apf_mav.errors import ApfMavError, PreflightError
from apf_mav.mission import Mission
from apf_mav.mission.checks import check_flyable
from tests.support.mission import BASE, edit, write

FENCE = "flight.geofence (-20, -20, 0)..(60, 60, 40)"
ADVICE = "use on_arrival: return or hold"
STACKED = (  # f2 straight below the leader: the same column
    "      distance: 3.0\n      azimuth_deg: 90\n      elevation_deg: 0\n",
    "      distance: 3.0\n      azimuth_deg: 0\n      elevation_deg: 90\n",
)


def load(tmp_path: Path, *replacements: tuple[str, str]) -> Mission:
    return Mission.from_yaml(write(tmp_path, edit(BASE, *replacements)))


def refusal(tmp_path: Path, *replacements: tuple[str, str]) -> str:
    """The one-line refusal, with the file's path cut off the front."""
    mission = load(tmp_path, *replacements)
    with pytest.raises(PreflightError) as info:
        check_flyable(mission)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{mission.source}: ")
    return message[len(f"{mission.source}: ") :]


def test_base_mission_is_flyable(tmp_path: Path) -> None:
    check_flyable(load(tmp_path))


@pytest.mark.parametrize(
    ("replacements", "expected"),
    [
        pytest.param(
            [("origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}\n", "")],
            "origin: required to fly (lat, lon, alt of the world frame's origin)",
            id="origin-required",
        ),
        pytest.param(
            [("ground: 0.0", "ground: null")],
            "ground: required to fly (null is for paper-exact offline missions)",
            id="ground-required",
        ),
        pytest.param(
            [("home: [3, 3]", "home: [-2.5, 3.5]")],
            "vehicles[2].home: f2's home is 0.71 m from f1's, closer than "
            "flight.min_separation 1.5 m",
            id="homes-too-close",
        ),
        pytest.param(
            [("    home: [-3, 3]\n", ""), ("home: [0, 0]", "home: [-3, 0.5]")],
            "vehicles[1].home: f1's home (no home: below its start) is 0.50 m from lead's, "
            "closer than flight.min_separation 1.5 m",
            id="default-home-too-close",
        ),
        pytest.param(
            [("on_arrival: land", "on_arrival: land\n  min_separation: 4.5")],
            "vehicles[1].home: f1's home is 4.24 m from lead's, closer than "
            "flight.min_separation 4.5 m",
            id="homes-use-min-separation",
        ),
        pytest.param(
            [("home: [3, 3]", "home: [20, 17.1]")],
            "vehicles[2].home: f2's home (20, 17.1) is under obstacles[0] (cylinder): it can "
            "neither take off nor land there",
            id="home-under-cylinder",
        ),
        pytest.param(
            [("    home: [3, 3]\n", ""), ("start: [0, -3, 5]", "start: [10, 33.5, 5]")],
            "vehicles[2].home: f2's home (10, 33.5) (no home: below its start) is under "
            "obstacles[1] (cone): it can neither take off nor land there",
            id="default-home-under-cone",
        ),
        pytest.param(
            [("start: [0, 0, 5]", "start: [0, 0, 0.5]")],
            "vehicles[0].start: lead starts at z = 0.5, below ground + flight.min_altitude = 1",
            id="start-below-min-altitude",
        ),
        pytest.param(
            [("ground: 0.0", "ground: 4.5")],
            "vehicles[0].start: lead starts at z = 5, below ground + flight.min_altitude = 5.5",
            id="start-below-raised-ground",
        ),
        pytest.param(
            [("goal: [40, 40, 10]", "goal: [40, 40, 0.5]")],
            "goal: lead ends at z = 0.5 (goal + slot), below ground + flight.min_altitude = 1",
            id="goal-below-min-altitude",
        ),
        pytest.param(
            [("slot: {offset: [-3, 0, 0]}", "slot: {offset: [-3, 0, -9.5]}")],
            "vehicles[1].slot: f1 ends at z = 0.5 (goal + slot), below ground + "
            "flight.min_altitude = 1",
            id="final-below-min-altitude",
        ),
        pytest.param(
            [("min: [-20, -20, 0]", "min: [-2, -20, 0]")],
            "vehicles[1].start: f1 starts at (-3, 0, 5), outside "
            "flight.geofence (-2, -20, 0)..(60, 60, 40)",
            id="start-outside-geofence",
        ),
        pytest.param(
            [("max: [60, 60, 40]", "max: [39, 60, 40]")],
            "goal: (40, 40, 10) is outside flight.geofence (-20, -20, 0)..(39, 60, 40)",
            id="goal-outside-geofence",
        ),
        pytest.param(
            [
                ("max: [60, 60, 40]", "max: [42, 60, 40]"),
                ("slot: {offset: [-3, 0, 0]}", "slot: {offset: [3, 0, 0]}"),
            ],
            "vehicles[1].slot: f1 ends at (43, 40, 10) (goal + slot), outside "
            "flight.geofence (-20, -20, 0)..(42, 60, 40)",
            id="final-outside-geofence",
        ),
        pytest.param(
            [("home: [-3, 3]", "home: [-30, 3]")],
            f"vehicles[1].home: f1's home (-30, 3) is outside {FENCE}",
            id="home-outside-geofence",
        ),
        pytest.param(
            [STACKED],
            f"flight.on_arrival: land refused: lead and f2 would land 0.00 m apart, closer than "
            f"flight.min_separation 1.5 m; {ADVICE}",
            id="land-shared-column",
        ),
        pytest.param(
            [("slot: {offset: [-3, 0, 0]}", "slot: {offset: [-1, 0, 3]}")],
            f"flight.on_arrival: land refused: lead and f1 would land 1.00 m apart, closer than "
            f"flight.min_separation 1.5 m; {ADVICE}",
            id="land-columns-too-close",
        ),
        pytest.param(
            [("goal: [40, 40, 10]", "goal: [20, 20, 35]")],
            f"flight.on_arrival: land refused: lead's descent from (20, 20, 35) crosses "
            f"obstacles[0] (cylinder); {ADVICE}",
            id="land-column-through-cylinder",
        ),
        pytest.param(
            [("goal: [40, 40, 10]", "goal: [23.1, 20, 35]")],
            f"flight.on_arrival: land refused: lead's descent from (23.1, 20, 35) crosses "
            f"obstacles[0] (cylinder); {ADVICE}",
            id="land-column-grazing-cylinder",
        ),
        pytest.param(
            [("goal: [40, 40, 10]", "goal: [13, 30, 25]")],
            f"flight.on_arrival: land refused: lead's descent from (13, 30, 25) crosses "
            f"obstacles[1] (cone); {ADVICE}",
            id="land-column-through-cone-flank",
        ),
        pytest.param(
            [("goal: [40, 40, 10]", "goal: [15.5, 30, 25]")],
            f"flight.on_arrival: land refused: f1's descent from (12.5, 30, 25) crosses "
            f"obstacles[1] (cone); {ADVICE}",
            id="land-column-follower",
        ),
    ],
)
def test_refusals(tmp_path: Path, replacements: list[tuple[str, str]], expected: str) -> None:
    assert refusal(tmp_path, *replacements) == expected


@pytest.mark.parametrize("on_arrival", ["return", "hold"])
def test_stacked_slots_may_return_or_hold(tmp_path: Path, on_arrival: str) -> None:
    check_flyable(load(tmp_path, STACKED, ("on_arrival: land", f"on_arrival: {on_arrival}")))


def test_column_through_an_obstacle_may_return(tmp_path: Path) -> None:
    replacements = [
        ("goal: [40, 40, 10]", "goal: [20, 20, 35]"),
        ("on_arrival: land", "on_arrival: return"),
    ]
    check_flyable(load(tmp_path, *replacements))


def test_on_abort_land_is_allowed_for_stacked_slots(tmp_path: Path) -> None:
    """Emergencies land where they are: on_abort: land is never refused."""
    mission = load(tmp_path, STACKED, ("on_arrival: land", "on_arrival: return\n  on_abort: land"))
    assert mission.flight.on_abort == "land"
    check_flyable(mission)


def test_clear_column_beside_a_cone_lands(tmp_path: Path) -> None:
    # the leader's column passes 0.29 m from the cone's flank at the ground (> 0.2 m)
    check_flyable(load(tmp_path, ("goal: [40, 40, 10]", "goal: [5.7, 30, 25]")))


def test_no_geofence_skips_fence_rules(tmp_path: Path) -> None:
    replacements = [
        ("  geofence: {min: [-20, -20, 0], max: [60, 60, 40]}\n", "  geofence: null\n"),
        ("home: [-3, 3]", "home: [-300, 3]"),
    ]
    mission = load(tmp_path, *replacements)
    assert mission.flight.geofence is None
    check_flyable(mission)


def test_refusal_without_a_file_names_no_file() -> None:
    data = yaml.safe_load(BASE)
    del data["origin"]
    with pytest.raises(PreflightError) as info:
        check_flyable(Mission.from_dict(data))
    assert str(info.value) == "origin: required to fly (lat, lon, alt of the world frame's origin)"
    assert info.value.path == "origin"
    assert isinstance(info.value, ApfMavError)


def test_first_rule_broken_is_reported(tmp_path: Path) -> None:
    # both the ground and the geofence are wrong: the ground comes first
    message = refusal(
        tmp_path, ("ground: 0.0", "ground: null"), ("max: [60, 60, 40]", "max: [39, 60, 40]")
    )
    assert message.startswith("ground: ")
