"""Mission files: the schema, the one-line errors (one test per error class), slots,
round-trips and overrides."""

from __future__ import annotations

import math
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from apf_mav.errors import ApfMavError, FlightError, MissionError, PreflightError, TelemetryError
from apf_mav.mission import (
    FlightConfig,
    Mission,
    Obstacle,
    Slot,
    obstacle_clearance,
    parse_override,
)
from apf_mav.planner.config import PlannerConfig
from tests.support.bad_missions import (
    DOCUMENT_ERRORS,
    EMPTY_TEXTS,
    NOT_A_MAPPING,
    RULE_ERRORS,
    SCHEMA_ERRORS,
    VEHICLES_NOT_A_LIST,
    vehicles_as,
)
from tests.support.mission import BASE, edit, error, write

# ----------------------------------------------------------------------------------------
# The good file


def test_base_mission_loads(tmp_path: Path) -> None:
    path = write(tmp_path, BASE)
    m = Mission.from_yaml(path)
    assert m.source == path
    assert m.name == "test"
    assert m.leader.id == "lead" and m.leader_index == 0
    assert [v.id for v in m.followers] == ["f1", "f2"]
    assert m.ids == ("lead", "f1", "f2")
    assert m.goal_array.tolist() == [40.0, 40.0, 10.0]
    assert m.starts.shape == (3, 3)
    np.testing.assert_allclose(m.slot_offsets, [[0, 0, 0], [-3, 0, 0], [0, -3, 0]], atol=1e-12)
    np.testing.assert_allclose(m.final_positions, [[40, 40, 10], [37, 40, 10], [40, 37, 10]])
    assert m.obstacles[1].type == "cone"
    assert m.planner == PlannerConfig.model_validate({})
    assert m.vehicles[0].connection == "mock"
    assert m.flight.geofence is not None and m.flight.geofence.max == (60.0, 60.0, 40.0)


def test_defaults_match_design() -> None:
    f = FlightConfig()
    assert (f.rate_hz, f.cruise_speed, f.max_speed, f.min_altitude) == (20, 3.0, 6.0, 1.0)
    assert (f.goal_tolerance, f.slot_tolerance, f.min_separation) == (0.5, 1.0, 1.5)
    assert (f.arrival_hold_s, f.link_timeout_s, f.yaw) == (2.0, 1.0, "fixed")
    assert (f.on_arrival, f.on_abort, f.controller_system_id) == ("land", "land", 245)
    assert f.geofence is not None
    assert (f.geofence.min, f.geofence.max) == ((-20, -20, 0), (120, 120, 80))


def test_minimal_dict_mission_uses_defaults() -> None:
    m = Mission.from_dict(
        {
            "version": 1,
            "name": "tiny",
            "goal": [10, 0, 0],
            "vehicles": [{"id": "a", "role": "leader", "start": [0, 0, 0], "system_id": 1}],
        }
    )
    assert m.origin is None and m.ground == 0.0 and m.obstacles == ()
    assert m.source is None
    assert m.vehicles[0].home_xy == (0.0, 0.0)
    assert m.flight == FlightConfig()


def test_paper_offline_mission_with_null_ground_loads(tmp_path: Path) -> None:
    text = edit(BASE, ("ground: 0.0", "ground: null"), ("start: [0, 0, 5]", "start: [0, 0, -5]"))
    assert Mission.from_yaml(write(tmp_path, text)).ground is None


def test_models_are_frozen(tmp_path: Path) -> None:
    m = Mission.from_yaml(write(tmp_path, BASE))
    with pytest.raises(ValueError, match="frozen"):
        m.name = "other"
    with pytest.raises(ValueError, match="frozen"):
        m.vehicles[0].system_id = 9


def test_home_defaults_below_start(tmp_path: Path) -> None:
    text = edit(BASE, ("    home: [-3, 3]\n", ""))
    m = Mission.from_yaml(write(tmp_path, text))
    assert m.vehicles[1].home is None
    assert m.vehicles[1].home_xy == (-3.0, 0.0)
    assert m.vehicles[2].home_xy == (3.0, 3.0)


def test_numpy_and_tuples_accepted_by_from_dict(tmp_path: Path) -> None:
    d = yaml.safe_load(BASE)
    d["goal"] = np.array([40.0, 40.0, 10.0])
    d["vehicles"][0]["system_id"] = np.int64(1)
    d["vehicles"][0]["start"] = (0, 0, 5)
    assert Mission.from_dict(d) == Mission.from_yaml(write(tmp_path, BASE))


# ----------------------------------------------------------------------------------------
# One test per error class, each asserting the exact one-line message


@pytest.mark.parametrize(("replacements", "expected"), SCHEMA_ERRORS)
def test_schema_errors(tmp_path: Path, replacements: list[tuple[str, str]], expected: str) -> None:
    assert error(tmp_path, edit(BASE, *replacements)) == expected


@pytest.mark.parametrize(("value", "expected"), VEHICLES_NOT_A_LIST)
def test_vehicles_not_a_list(tmp_path: Path, value: str, expected: str) -> None:
    assert error(tmp_path, vehicles_as(value)) == expected


@pytest.mark.parametrize(("replacements", "expected"), RULE_ERRORS)
def test_rule_errors(tmp_path: Path, replacements: list[tuple[str, str]], expected: str) -> None:
    assert error(tmp_path, edit(BASE, *replacements)) == expected


def test_first_error_in_the_file_is_reported(tmp_path: Path) -> None:
    text = edit(BASE, ("radius: 4.0", "radius: -4.0"), ("name: test", "name: 7"))
    assert error(tmp_path, text) == ":2: name: must be a string (got 7)"


def test_block_style_error_points_at_its_own_line(tmp_path: Path) -> None:
    text = edit(
        BASE,
        (
            "  - {type: cone, center: [10, 30], radius: 4.0, height: 20.0}\n",
            "  - type: cone\n    center: [10, 30]\n    radius: -4.0\n    height: 20.0\n",
        ),
    )
    assert error(tmp_path, text) == ":27: obstacles[1].radius: must be > 0 (got -4.0)"


# -- the document layer ------------------------------------------------------------------


@pytest.mark.parametrize(("text", "expected"), DOCUMENT_ERRORS)
def test_document_errors(tmp_path: Path, text: str, expected: str) -> None:
    """YAML syntax and indentation, an unsafe tag, two documents, duplicate keys."""
    assert error(tmp_path, text) == expected


def test_yaml_tab_indentation(tmp_path: Path) -> None:
    text = edit(BASE, ("  method: robust", "\tmethod: robust"))
    assert error(tmp_path, text).startswith(":27: invalid YAML: ")


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    with pytest.raises(MissionError) as info:
        Mission.from_yaml(path)
    assert str(info.value) == f"{path}: no such file"
    assert (info.value.file, info.value.line, info.value.path) == (path, None, None)


def test_directory(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as info:
        Mission.from_yaml(tmp_path)
    assert str(info.value) == f"{tmp_path}: is a directory, not a mission file"


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"name: caf\xe9\n")
    with pytest.raises(MissionError) as info:
        Mission.from_yaml(path)
    assert str(info.value) == f"{path}: not UTF-8 text (byte 9)"


@pytest.mark.parametrize("text", EMPTY_TEXTS)
def test_empty_file(tmp_path: Path, text: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(MissionError) as info:
        Mission.from_yaml(path)
    assert str(info.value) == f"{path}: empty file: expected a mission (version: 1, name, ...)"


@pytest.mark.parametrize(("text", "kind"), NOT_A_MAPPING)
def test_top_level_not_a_mapping(tmp_path: Path, text: str, kind: str) -> None:
    assert error(tmp_path, text) == (
        f":1: the top level must be a mapping (version: 1, name, goal, vehicles, ...), got {kind}"
    )


@pytest.mark.parametrize(("value", "shown"), [("2", "2"), ("'1'", "'1'"), ("1.0", "1.0")])
def test_wrong_version(tmp_path: Path, value: str, shown: str) -> None:
    text = edit(BASE, ("version: 1", f"version: {value}"))
    assert error(tmp_path, text) == (
        f":1: version: unsupported version {shown} (this apf_mav reads version 1)"
    )


def test_missing_version(tmp_path: Path) -> None:
    text = edit(BASE, ("version: 1\n", ""))
    assert error(tmp_path, text) == ":1: version: is required (version: 1)"


def test_wrong_version_reported_before_schema_errors(tmp_path: Path) -> None:
    text = edit(BASE, ("version: 1", "version: 2"), ("name: test", "nom: test"))
    assert error(tmp_path, text) == (
        ":1: version: unsupported version 2 (this apf_mav reads version 1)"
    )


# -- from_dict ---------------------------------------------------------------------------


def test_from_dict_errors_name_dict_and_have_no_line() -> None:
    d = yaml.safe_load(BASE)
    d["vehicles"][2]["slot"]["distance"] = -3.0
    with pytest.raises(MissionError) as info:
        Mission.from_dict(d)
    assert str(info.value) == "<dict>: vehicles[2].slot.distance: must be > 0 (got -3.0)"
    assert info.value.line is None
    assert info.value.path == "vehicles[2].slot.distance"
    assert info.value.problem == "must be > 0 (got -3.0)"


def test_from_dict_with_source_names_it() -> None:
    with pytest.raises(MissionError) as info:
        Mission.from_dict({"version": 1}, source="missions/x.yaml")
    assert str(info.value) == "missions/x.yaml: name: is required"


def test_from_dict_not_a_mapping() -> None:
    with pytest.raises(MissionError) as info:
        Mission.from_dict([1, 2])  # type: ignore[arg-type]
    assert str(info.value) == (
        "<dict>: the top level must be a mapping (version: 1, name, goal, vehicles, ...), "
        "got a list"
    )


# -- no traceback, ever -------------------------------------------------------------------

LINES = BASE.splitlines(keepends=True)


@settings(max_examples=150, deadline=None)
@given(
    line=st.integers(0, len(LINES) - 1),
    action=st.sampled_from(["delete", "duplicate", "replace", "truncate"]),
    junk=st.text(alphabet=st.sampled_from(list("ab1-:[]{},. #'\"\t\n!&*?|>")), max_size=12),
)
def test_mangled_files_fail_with_one_line(line: int, action: str, junk: str) -> None:
    """Whatever happens to a file, loading it succeeds or raises a one-line MissionError."""
    lines = list(LINES)
    if action == "delete":
        del lines[line]
    elif action == "duplicate":
        lines.insert(line, lines[line])
    elif action == "replace":
        cut = len(lines[line]) // 2
        lines[line] = lines[line][:cut] + junk + lines[line][cut:]
    else:
        lines = lines[:line]
    text = "".join(lines)
    try:
        _load_text(text)
    except MissionError as exc:
        assert "\n" not in str(exc)
        assert exc.__cause__ is None


def _load_text(text: str) -> Mission:
    import tempfile

    with tempfile.TemporaryDirectory() as directory:
        return Mission.from_yaml(write(Path(directory), text))


json_like = st.recursive(
    st.none() | st.booleans() | st.integers(-300, 300) | st.floats() | st.text(max_size=5),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=20,
)


@settings(max_examples=150, deadline=None)
@given(
    key=st.sampled_from(["name", "goal", "vehicles", "obstacles", "planner", "flight", "origin"]),
    value=json_like,
)
def test_junk_values_fail_with_one_line(key: str, value: Any) -> None:
    d = yaml.safe_load(BASE)
    d[key] = value
    try:
        Mission.from_dict(d)
    except MissionError as exc:
        assert "\n" not in str(exc)
        assert str(exc).startswith("<dict>: ")


# ----------------------------------------------------------------------------------------
# Slots


def test_slot_formula_design_example() -> None:
    """docs/design.md §3: {distance: 3.354, azimuth_deg: 0, elevation_deg: -26.565} is
    [-3, 0, 1.5]."""
    slot = Slot.model_validate(
        {"distance": 3.354, "azimuth_deg": 0, "elevation_deg": -26.565}, strict=True
    )
    np.testing.assert_allclose(slot.offset, (-3.0, 0.0, 1.5), atol=2e-4)


@pytest.mark.parametrize(
    ("angles", "offset"),
    [
        ((2.0, 0.0, 0.0), (-2.0, 0.0, 0.0)),  # α = 0: behind along −x
        ((2.0, 90.0, 0.0), (0.0, -2.0, 0.0)),  # α = 90°: along −y
        ((2.0, 180.0, 0.0), (2.0, 0.0, 0.0)),
        ((2.0, 0.0, 90.0), (0.0, 0.0, -2.0)),  # β = 90°: straight below
        ((2.0, 45.0, -30.0), (-2 * math.cos(math.pi / 6) / math.sqrt(2),) * 2 + (1.0,)),
    ],
)
def test_slot_formula_cases(
    angles: tuple[float, float, float], offset: tuple[float, float, float]
) -> None:
    l, a, b = angles  # noqa: E741
    slot = Slot.model_validate({"distance": l, "azimuth_deg": a, "elevation_deg": b})
    np.testing.assert_allclose(slot.offset, offset, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    distance=st.floats(0.01, 100),
    azimuth=st.floats(-720, 720),
    elevation=st.floats(-90, 90),
)
def test_slot_forms_equivalent(distance: float, azimuth: float, elevation: float) -> None:
    """The angle form equals the offset form it implies, through a whole mission."""
    angles = Slot.model_validate(
        {"distance": distance, "azimuth_deg": azimuth, "elevation_deg": elevation}
    )
    a, b = np.radians(azimuth), np.radians(elevation)
    expected = -distance * np.array([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)])
    np.testing.assert_allclose(angles.offset, expected, rtol=1e-12, atol=1e-12)
    assert math.isclose(float(np.linalg.norm(angles.offset)), distance, rel_tol=1e-12)

    def mission(slot: dict[str, Any]) -> Mission:
        return Mission.from_dict(
            {
                "version": 1,
                "name": "slot",
                "goal": [10, 10, 10],
                "planner": {"vehicle_radius": 0.001},
                "flight": {"min_separation": 1},
                "vehicles": [
                    {"id": "a", "role": "leader", "start": [0, 0, 0], "system_id": 1},
                    {
                        "id": "b",
                        "role": "follower",
                        "start": [0, 0, 0.5],
                        "system_id": 2,
                        "slot": slot,
                    },
                ],
            }
        )

    by_angles = mission({"distance": distance, "azimuth_deg": azimuth, "elevation_deg": elevation})
    by_offset = mission({"offset": list(angles.offset)})
    np.testing.assert_array_equal(by_angles.slot_offsets, by_offset.slot_offsets)


def test_slot_offset_property_on_both_forms(tmp_path: Path) -> None:
    m = Mission.from_yaml(write(tmp_path, BASE))
    f1, f2 = m.followers
    assert f1.slot is not None and f2.slot is not None
    assert f1.slot.offset == (-3.0, 0.0, 0.0)
    np.testing.assert_allclose(f2.slot.offset, (0.0, -3.0, 0.0), atol=1e-12)
    assert m.leader.offset == (0.0, 0.0, 0.0)


def test_slot_field_name_is_not_an_alias(tmp_path: Path) -> None:
    text = edit(BASE, ("slot: {offset: [-3, 0, 0]}", "slot: {given_offset: [-3, 0, 0]}"))
    assert error(tmp_path, text) == (
        ":12: vehicles[1].slot.given_offset: unknown key (did you mean 'offset'?)"
    )


# ----------------------------------------------------------------------------------------
# Obstacle clearance (the helper validation uses)

CYL = Obstacle(type="cylinder", center=(0.0, 0.0), radius=2.0, height=10.0)
CONE = Obstacle(type="cone", center=(0.0, 0.0), radius=4.0, height=8.0)


@pytest.mark.parametrize(
    ("obstacle", "point", "clearance"),
    [
        (CYL, (0, 0, 5), 0.0),  # on the axis
        (CYL, (5, 0, 5), 3.0),  # beside
        (CYL, (0, 5, -100), 3.0),  # below the ground: the solid continues
        (CYL, (1, 0, 13), 3.0),  # above the cap
        (CYL, (5, 0, 14), 5.0),  # beyond the rim: 3-4-5
        (CONE, (0, 0, 9), 1.0),  # above the apex
        (CONE, (2, 0, 4), 0.0),  # on the surface at half height
        (CONE, (0, 0, 0), 0.0),
        (CONE, (8, 0, -8), 0.0),  # the cone widens below z = 0
        (CONE, (0, 3, 12), 5.0),  # nearest the apex: 3-4-5
    ],
)
def test_clearance_cases(
    obstacle: Obstacle, point: tuple[float, float, float], clearance: float
) -> None:
    assert obstacle_clearance(obstacle, point) == pytest.approx(clearance, abs=1e-12)


def test_cone_clearance_to_the_side_is_perpendicular() -> None:
    # the side through (4, 0) and the apex (0, 8): outward normal (8, 4)/√80
    n = np.array([8.0, 4.0]) / math.sqrt(80)
    rho, z = np.array([2.0, 4.0]) + 3.0 * n
    assert obstacle_clearance(CONE, (rho, 0.0, z)) == pytest.approx(3.0, abs=1e-12)


def test_clearance_matches_brute_force() -> None:
    """Against the distance to a densely sampled boundary in the (ρ, z) half-plane."""
    rng = np.random.default_rng(1234)
    for obstacle in (CYL, CONE):
        r, h = obstacle.radius, obstacle.height
        t = np.linspace(0, 1, 20001)
        if obstacle.type == "cylinder":
            side = np.stack([np.full_like(t, r), h - 60 * t], axis=1)
            cap = np.stack([r * t, np.full_like(t, h)], axis=1)
            boundary = np.concatenate([side, cap])
        else:
            boundary = np.stack([r * 15 * t, h - h * 15 * t], axis=1)
        for _ in range(300):
            p = rng.uniform([-12, -12, -8], [12, 12, 20])
            q = np.array([math.hypot(p[0], p[1]), p[2]])
            inside = q[1] <= h and q[0] <= (
                r if obstacle.type == "cylinder" else r * (h - q[1]) / h
            )
            expected = 0.0 if inside else float(np.min(np.linalg.norm(boundary - q, axis=1)))
            assert obstacle_clearance(obstacle, p) == pytest.approx(expected, abs=2e-3)


# ----------------------------------------------------------------------------------------
# Round trips


def test_round_trip_dict(tmp_path: Path) -> None:
    m = Mission.from_yaml(write(tmp_path, BASE))
    again = Mission.from_dict(m.to_dict())
    assert again == m
    assert hash(again) == hash(m)
    assert again.source is None and m.source is not None  # equality ignores the source


def test_round_trip_yaml_keeps_slot_forms(tmp_path: Path) -> None:
    m = Mission.from_yaml(write(tmp_path, BASE))
    text = m.to_yaml()
    again = Mission.from_yaml(write(tmp_path, text, "again.yaml"))
    assert again == m
    data = yaml.safe_load(text)
    assert data["vehicles"][1]["slot"] == {"offset": [-3.0, 0.0, 0.0]}
    assert data["vehicles"][2]["slot"] == {
        "distance": 3.0,
        "azimuth_deg": 90.0,
        "elevation_deg": 0.0,
    }
    assert "goal: [40.0, 40.0, 10.0]" in text


def test_changed_mission_is_not_equal(tmp_path: Path) -> None:
    m = Mission.from_yaml(write(tmp_path, BASE))
    assert m.with_overrides({"goal": [41, 40, 10]}) != m
    assert m != "a mission"


# ----------------------------------------------------------------------------------------
# Overrides


def test_overrides(tmp_path: Path) -> None:
    m = Mission.from_yaml(write(tmp_path, BASE))
    o = m.with_overrides({"planner.k_obs": 20, "vehicles[2].slot.distance": 4, "goal[2]": 12})
    assert o.planner.k_obs == 20.0
    assert o.vehicles[2].slot is not None and o.vehicles[2].slot.distance == 4.0
    assert o.goal == (40.0, 40.0, 12.0)
    assert o.source == m.source
    assert m.planner.k_obs == 10.0  # the original is untouched


def test_override_with_parsed_text(tmp_path: Path) -> None:
    m = Mission.from_yaml(write(tmp_path, BASE))
    sets = ["planner.k_obs=20", "flight.on_arrival=return", "origin=null", "goal=[1, 2, 3]"]
    o = m.with_overrides(dict(map(parse_override, sets)))
    assert (o.planner.k_obs, o.flight.on_arrival, o.origin, o.goal) == (
        20.0,
        "return",
        None,
        (1.0, 2.0, 3.0),
    )


def test_override_switches_slot_form(tmp_path: Path) -> None:
    m = Mission.from_yaml(write(tmp_path, BASE))
    o = m.with_overrides({"vehicles[2].slot.offset": [0, -4, 0]})
    slot = o.vehicles[2].slot
    assert slot is not None
    assert slot.offset == (0.0, -4.0, 0.0)
    assert slot.distance is None
    back = o.with_overrides(
        {
            "vehicles[2].slot.distance": 3,
            "vehicles[2].slot.azimuth_deg": 90,
            "vehicles[2].slot.elevation_deg": 0,
        }
    )
    assert back == m


def test_override_into_null_section(tmp_path: Path) -> None:
    m = Mission.from_yaml(write(tmp_path, edit(BASE, ("origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}\n", ""))))  # fmt: skip # noqa: E501
    o = m.with_overrides({"origin.lat": 1, "origin.lon": 2, "origin.alt": 3})
    assert o.origin is not None and (o.origin.lat, o.origin.lon, o.origin.alt) == (1, 2, 3)


def test_with_method(tmp_path: Path) -> None:
    m = Mission.from_yaml(write(tmp_path, BASE))
    assert m.with_method("traditional").planner.method == "traditional"
    assert m.with_method("traditional").with_method("robust") == m


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"planner.k_obs": -1}, "planner.k_obs: must be >= 0 (got -1)"),
        ({"planner.k_obs": "20"}, "planner.k_obs: must be a number (got '20')"),
        ({"planner.kobs": 1}, "planner.kobs: unknown key (did you mean 'k_obs'?)"),
        ({"plan.k_obs": 1}, "plan: unknown key"),
        ({"vehicles[7].id": "x"}, "vehicles[7]: no such item (3 given)"),
        (
            {"vehicles[1].system_id": 3},
            "vehicles[2].system_id: duplicate system id 3 (also vehicles[1])",
        ),
        ({"vehicles..id": 1}, "bad override path 'vehicles..id' (expected a.b[3].c)"),
        ({"name.x": 1}, "name: is not a mapping"),
        ({"goal.x": 1}, "goal: is not a mapping"),
    ],
)
def test_override_errors(tmp_path: Path, overrides: dict[str, Any], message: str) -> None:
    path = write(tmp_path, BASE)
    m = Mission.from_yaml(path)
    with pytest.raises(MissionError) as info:
        m.with_overrides(overrides)
    assert str(info.value) == f"{path} (with overrides): {message}"


def test_override_errors_without_source() -> None:
    m = Mission.from_dict(yaml.safe_load(BASE))
    with pytest.raises(MissionError) as info:
        m.with_overrides({"planner.step": 0})
    assert str(info.value) == "<overrides>: planner.step: must be > 0 (got 0)"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("planner.k_obs", "<overrides>: bad override 'planner.k_obs' (expected path=value)"),
        ("=3", "<overrides>: bad override '=3' (expected path=value)"),
        ("goal=[1, 2", "<overrides>: goal: bad override value '[1, 2'"),
    ],
)
def test_parse_override_errors(text: str, message: str) -> None:
    with pytest.raises(MissionError) as info:
        parse_override(text)
    assert str(info.value) == message


# ----------------------------------------------------------------------------------------
# The error classes


def test_error_hierarchy_and_one_line_messages() -> None:
    errors: list[ApfMavError] = [
        MissionError("must be > 0 (got -3.0)", file="m.yaml", line=14, path="a.b[3].c"),
        PreflightError("required to fly", file="m.yaml", path="origin"),
        FlightError("link lost\nafter 1.0 s", vehicle="f2"),
        TelemetryError("truncated record", file="x.tlog"),
    ]
    assert [str(e) for e in errors] == [
        "m.yaml:14: a.b[3].c: must be > 0 (got -3.0)",
        "m.yaml: origin: required to fly",
        "vehicle f2: link lost after 1.0 s",
        "x.tlog: truncated record",
    ]
    assert all(isinstance(e, ApfMavError) for e in errors)
    assert str(MissionError("oops")) == "<dict>: oops"
    assert str(MissionError("oops", line=3)) == "<dict>:3: oops"
    assert str(FlightError("aborted")) == "aborted"


def test_errors_pickle() -> None:
    for e in [
        MissionError("bad", file=Path("m.yaml"), line=2, path="name"),
        PreflightError("no", path="origin", vehicle="f1"),
        FlightError("lost", vehicle="f1"),
        TelemetryError("bad", file="x"),
    ]:
        again = pickle.loads(pickle.dumps(e))
        assert type(again) is type(e) and str(again) == str(e)
        assert again.__dict__ == e.__dict__


def test_recursive_alias(tmp_path: Path) -> None:
    text = edit(BASE, ("goal: [40, 40, 10]", "goal: &g [40, *g, 10]"))
    assert error(tmp_path, text) == ":5: goal[1]: contains itself (a recursive YAML alias)"


def test_aliases_are_allowed(tmp_path: Path) -> None:
    text = edit(BASE, ("home: [0, 0]", "home: &h [50, 50]"), ("center: [20, 20]", "center: *h"))
    assert Mission.from_yaml(write(tmp_path, text)).obstacles[0].center == (50.0, 50.0)


def test_nested_too_deeply(tmp_path: Path) -> None:
    text = edit(BASE, ("goal: [40, 40, 10]", "goal: " + "[" * 3000 + "]" * 3000))
    path = write(tmp_path, text)
    with pytest.raises(MissionError) as info:
        Mission.from_yaml(path)
    assert str(info.value) == f"{path}: invalid YAML: nested too deeply"


def test_self_containing_dict() -> None:
    goal: list[Any] = [1.0, 2.0]
    goal.append(goal)
    with pytest.raises(MissionError) as info:
        Mission.from_dict({"version": 1, "goal": goal})
    assert str(info.value) == "<dict>: goal[2]: contains itself"


def test_odd_keys_are_quoted_in_the_path(tmp_path: Path) -> None:
    text = edit(BASE, ("method: robust", "k-obs: 3"))
    assert error(tmp_path, text) == ":27: planner['k-obs']: unknown key (did you mean 'k_obs'?)"
    d = yaml.safe_load(BASE)
    d["flight"]["two\nlines"] = 1
    with pytest.raises(MissionError) as info:
        Mission.from_dict(d)
    assert str(info.value) == "<dict>: flight['two\\nlines']: unknown key"
