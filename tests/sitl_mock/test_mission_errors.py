"""The mock's bad-mission errors (:mod:`sitl_mock.mission`) against apf-mav's, on the same
bad files: every document of :mod:`tests.support.bad_missions` (apf-mav's own loader tests,
tests/mission/test_mission.py, load the same ones).

Where the mock reads a field, its error names the same file, line and field path as
apf-mav's, in the same words. Where it does not read the field at all, the case is listed in
:data:`NOT_CHECKED` with the reason, and the test asserts that the mock loads the file: no
case is skipped silently.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from pydantic import BaseModel

from apf_mav.errors import MissionError as ApfMissionError
from apf_mav.mission import Mission, Obstacle, Origin, Vehicle
from apf_mav.planner.config import PlannerConfig
from sitl_mock.__main__ import main
from sitl_mock.mission import KNOWN_KEYS, MissionError, load_mission
from tests.support.bad_missions import (
    DOCUMENT_ERRORS,
    EMPTY_TEXTS,
    NOT_A_MAPPING,
    RULE_ERRORS,
    SCHEMA_ERRORS,
    VEHICLES_NOT_A_LIST,
    vehicles_as,
)
from tests.support.mission import BASE, edit, write

_NOT_READ = "the mock does not read {}"
#: The shared cases whose defect is in a field the mock does not read or a rule it does not
#: check (it loads them), and why.
NOT_CHECKED: dict[str, str] = {
    "wrong-type-str": _NOT_READ.format("name"),
    "id-not-a-string": _NOT_READ.format("vehicles[*].id"),
    "id-bad-characters": _NOT_READ.format("vehicles[*].id"),
    "planner-method": _NOT_READ.format("planner.method"),
    "planner-bound": _NOT_READ.format("planner.k_obs"),
    "vector-length": _NOT_READ.format("goal"),
    "vector-element": _NOT_READ.format("goal"),
    "missing-top-level-field": _NOT_READ.format("name"),
    "missing-nested-field": "a vehicle without system_id is system i+1 to the mock",
    "flight-literal": _NOT_READ.format("flight"),
    "connection": _NOT_READ.format("vehicles[*].connection"),
    "slot-negative-distance": _NOT_READ.format("slots"),
    "slot-elevation-range": _NOT_READ.format("slots"),
    "slot-both-forms": _NOT_READ.format("slots"),
    "slot-neither-form": _NOT_READ.format("slots"),
    "slot-partial-angles": _NOT_READ.format("slots"),
    "slot-offset-length": _NOT_READ.format("slots"),
    "duplicate-id": _NOT_READ.format("vehicles[*].id"),
    "controller-id-clash": _NOT_READ.format("flight.controller_system_id"),
    "controller-id-clash-custom": _NOT_READ.format("flight.controller_system_id"),
    "zero-leaders": _NOT_READ.format("roles"),
    "two-leaders": _NOT_READ.format("roles"),
    "follower-without-slot": _NOT_READ.format("roles or slots"),
    "leader-with-slot": _NOT_READ.format("roles or slots"),
    "start-inside-cylinder": "the mock does not check clearances (its referee counts contacts)",
    "start-grazing-cylinder": "the mock does not check clearances",
    "start-inside-cone": "the mock does not check clearances",
    "start-inside-cone-flank": "the mock does not check clearances",
    "start-inside-cone-below-ground": "the mock does not check clearances",
    "goal-on-cylinder-top": _NOT_READ.format("goal"),
    "goal-inside-cone": _NOT_READ.format("goal"),
    "starts-overlap": "the mock does not check clearances",
    "slots-collapse": _NOT_READ.format("slots"),
    "slot-on-leader": _NOT_READ.format("slots"),
    "geofence-order": _NOT_READ.format("flight"),
    "cruise-above-max": _NOT_READ.format("flight"),
    "min-separation-margin": _NOT_READ.format("flight"),
}


def _edited(case: Any) -> Any:
    """A shared ``(replacements, expected)`` case as ``(text, expected)``, its id kept."""
    replacements, expected = case.values
    return pytest.param(edit(BASE, *replacements), expected, id=case.id)


def _cases() -> list[Any]:
    """Every shared bad document: (text, apf-mav's message with the path cut), by id."""
    out = [_edited(case) for case in [*SCHEMA_ERRORS, *RULE_ERRORS]]
    for i, (value, expected) in enumerate(VEHICLES_NOT_A_LIST):
        out.append(pytest.param(vehicles_as(value), expected, id=f"vehicles-not-a-list-{i}"))
    out += list(DOCUMENT_ERRORS)
    head = ":1: the top level must be a mapping (version: 1, name, goal, vehicles, ...), got "
    out += [
        pytest.param(t, head + kind, id=f"top-level-{kind.replace(' ', '-')}")
        for t, kind in NOT_A_MAPPING
    ]
    empty = ": empty file: expected a mission (version: 1, name, ...)"
    out += [pytest.param(t, empty, id=f"empty-{i}") for i, t in enumerate(EMPTY_TEXTS)]
    return out


CASES = _cases()


def _apf_error(path: Path) -> ApfMissionError:
    with pytest.raises(ApfMissionError) as info:
        Mission.from_yaml(path)
    return info.value


def _mock_error(path: Path) -> MissionError:
    with pytest.raises(MissionError) as info:
        load_mission(path)
    return info.value


def test_the_not_checked_list_names_shared_cases() -> None:
    ids = {p.id for p in CASES}
    assert len(ids) == len(CASES)
    assert set(NOT_CHECKED) <= ids, set(NOT_CHECKED) - ids


@pytest.mark.parametrize(("text", "expected"), CASES)
def test_same_file_line_and_field_as_apf_mav(
    tmp_path: Path, request: pytest.FixtureRequest, text: str, expected: str
) -> None:
    path = write(tmp_path, text)
    apf = _apf_error(path)
    assert str(apf) == f"{path}{expected}", "the shared case still says what apf-mav says"
    case = request.node.callspec.id
    if case in NOT_CHECKED:
        load_mission(path)  # loads: NOT_CHECKED says why
        return
    mock = _mock_error(path)
    assert (str(mock.file), mock.line, mock.path) == (str(apf.file), apf.line, apf.path)
    assert str(mock) == str(apf), "the same words too"


# -- what is not a document: the same conditions as tests/mission/test_mission.py's -------


def test_missing_file_is_one_line_without_errno(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "nope.yaml"
    assert str(_mock_error(path)) == str(_apf_error(path)) == f"{path}: no such file"
    assert main(["--mission", str(path), "--base-port", "29000"]) == 1
    assert capsys.readouterr().err == f"sitl_mock: error: {path}: no such file\n"


def test_directory_and_not_utf8(tmp_path: Path) -> None:
    assert str(_mock_error(tmp_path)) == str(_apf_error(tmp_path))
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"name: caf\xe9\n")
    assert str(_mock_error(path)) == str(_apf_error(path)) == f"{path}: not UTF-8 text (byte 9)"


def test_recursive_alias(tmp_path: Path) -> None:
    path = write(tmp_path, edit(BASE, ("goal: [40, 40, 10]", "goal: &g [40, *g, 10]")))
    assert str(_mock_error(path)) == str(_apf_error(path))


# -- on the command line ------------------------------------------------------------------


def test_typo_on_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One line ``FILE:LINE: field.path: problem``, with the suggestion."""
    text = edit(BASE, ("radius: 3.0, height: 30.0", "radius: 3.0, heigth: 30.0"))
    path = write(tmp_path, text)
    assert main(["--mission", str(path), "--base-port", "29000"]) == 1
    assert capsys.readouterr().err == (
        f"sitl_mock: error: {path}:24: obstacles[0].heigth: unknown key (did you mean 'height'?)\n"
    )


# -- what the mock knows of the format ----------------------------------------------------


@pytest.mark.parametrize(
    ("kind", "model"),
    [
        ("mission", Mission),
        ("origin", Origin),
        ("vehicle", Vehicle),
        ("obstacle", Obstacle),
        ("planner", PlannerConfig),
    ],
)
def test_known_keys_are_the_schemas(kind: str, model: type[BaseModel]) -> None:
    """The mock's key lists are apf-mav's field names, in order (a new field in the schema
    must be added to sitl_mock.mission.KNOWN_KEYS, or the mock would refuse the file)."""
    assert KNOWN_KEYS[kind] == tuple(f.alias or n for n, f in model.model_fields.items())


def test_the_good_file_loads_in_both(tmp_path: Path) -> None:
    path = write(tmp_path, BASE)
    apf, mock = Mission.from_yaml(path), load_mission(path)
    assert [v.system_id for v in mock.vehicles] == [v.system_id for v in apf.vehicles]
    assert [v.home_enu[:2] for v in mock.vehicles] == [v.home_xy for v in apf.vehicles]
    assert [(o.kind, o.radius) for o in mock.obstacles] == [
        (o.type, o.radius) for o in apf.obstacles
    ]
