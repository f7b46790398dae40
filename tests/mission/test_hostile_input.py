"""Mission files made to break the loader: control characters, numbers out of any sensible
range, names that would leave the log directory, alias bombs, slots inside obstacles. Each
must give one line naming the file, the field and the problem, never a traceback."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import yaml

from apf_mav.cli import main
from apf_mav.errors import MissionError, PreflightError
from apf_mav.mission import Mission, check_flyable, check_plannable
from apf_mav.mission._validation import Loc, dotted, show
from apf_mav.mission.loader import MAX_NODES, walk_nodes
from apf_mav.planner.config import MAX_DISTANCE, MAX_STEPS, MIN_LENGTH
from apf_mav.sim.simulate import default_max_steps
from tests.support.mission import BASE, edit, error, write
from tests.support.paths import MISSIONS

PLANNER = ("planner:\n  method: robust\n", "planner:\n  method: robust\n  {}\n")


def planner(line: str) -> tuple[str, str]:
    """The replacement adding ``line`` to BASE's planner section."""
    return (PLANNER[0], PLANNER[1].format(line))


# ----------------------------------------------------------------------------------------
# Control characters


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            'version: 1\nname: "a\x07b"\n',
            ":2: invalid YAML: unacceptable character U+0007 (special characters are not "
            "allowed; in a double-quoted string write it as \\x07)",
        ),
        (
            "version: 1\n\nname: x\x1b[31m\n",
            ":3: invalid YAML: unacceptable character U+001B (special characters are not "
            "allowed; in a double-quoted string write it as \\x1b)",
        ),
    ],
)
def test_a_control_character_is_one_yaml_error(tmp_path: Path, text: str, expected: str) -> None:
    assert error(tmp_path, text) == expected


# ----------------------------------------------------------------------------------------
# Numbers out of range


@pytest.mark.parametrize(
    ("replacements", "expected"),
    [
        (
            [("goal: [40, 40, 10]", "goal: [1.0e+20, 40, 10]")],
            ":5: goal[0]: must be within ±100000 m (got 1e+20)",
        ),
        (
            [("start: [0, 0, 5]", "start: [0, 0, 1.0e+300]")],
            ":7: vehicles[0].start[2]: must be within ±100000 m (got 1e+300)",
        ),
        (
            [("start: [-3, 0, 5]", "start: [-3.0e+20, 0, 5]")],
            ":10: vehicles[1].start[0]: must be within ±100000 m (got -3e+20)",
        ),
        (
            [("slot: {offset: [-3, 0, 0]}", "slot: {offset: [-3, 2.0e+5, 0]}")],
            ":12: vehicles[1].slot.offset[1]: must be within ±100000 m (got 200000.0)",
        ),
        (
            [("      distance: 3.0\n", "      distance: 1.0e+300\n")],
            ":19: vehicles[2].slot.distance: must be at most 100000 m (got 1e+300)",
        ),
        (
            [("center: [20, 20]", "center: [20, 1.0e+20]")],
            ":24: obstacles[0].center[1]: must be within ±100000 m (got 1e+20)",
        ),
        (
            [("radius: 3.0, height: 30.0", "radius: 3.0, height: 1.0e-300")],
            ":24: obstacles[0].height: must be at least 0.01 m (got 1e-300)",
        ),
        (
            [("radius: 4.0, height: 20.0", "radius: 0.001, height: 20.0")],
            ":25: obstacles[1].radius: must be at least 0.01 m (got 0.001)",
        ),
        (
            [("radius: 3.0, height: 30.0", "radius: 3.0, height: 1.0e+6")],
            ":24: obstacles[0].height: must be at most 100000 m (got 1000000.0)",
        ),
        (
            [("max: [60, 60, 40]", "max: [60, 60, 1.0e+300]")],
            ":30: flight.geofence.max[2]: must be within ±100000 m (got 1e+300)",
        ),
        (
            [("ground: 0.0", "ground: -1.0e+20")],
            ":4: ground: must be within ±100000 m (got -1e+20)",
        ),
        (
            [("alt: 488.0", "alt: 1.0e+300")],
            ":3: origin.alt: must be within ±100000 m (got 1e+300)",
        ),
        (
            [planner("max_steps: 1000000000000000000000000000000")],
            ":28: planner.max_steps: must be at most 10000000 "
            "(got 1000000000000000000000000000000)",
        ),
        (
            [planner("step: 1.0e-300")],
            ":28: planner.step: must be at least 0.001 m (got 1e-300)",
        ),
        (
            [planner("rho_0: 1.0e+300")],
            ":28: planner.rho_0: must be at most 100000 m (got 1e+300)",
        ),
        (
            [planner("reach_cap: 1.0e+300")],
            ":28: planner.reach_cap: must be at most 100000 m (got 1e+300)",
        ),
        (
            [planner("trap_window: 1.0e-9")],
            ":28: planner.trap_window: must be at least 0.001 m (got 1e-09)",
        ),
    ],
)
def test_numbers_beyond_any_mission_are_refused(
    tmp_path: Path, replacements: list[tuple[str, str]], expected: str
) -> None:
    assert error(tmp_path, edit(BASE, *replacements)) == expected


def test_a_zero_is_still_not_greater_than_zero(tmp_path: Path) -> None:
    text = edit(BASE, planner("step: 0"))
    assert error(tmp_path, text) == ":28: planner.step: must be > 0 (got 0)"


def test_the_bounds_themselves_are_allowed(tmp_path: Path) -> None:
    text = edit(
        BASE,
        ("ground: 0.0", f"ground: {-MAX_DISTANCE}"),
        ("radius: 3.0, height: 30.0", "radius: 0.01, height: 0.01"),
        planner(f"step: {MIN_LENGTH}\n  max_steps: {MAX_STEPS}"),
    )
    mission = Mission.from_yaml(write(tmp_path, text))
    assert mission.planner.step == MIN_LENGTH and mission.planner.max_steps == MAX_STEPS
    assert mission.ground == -MAX_DISTANCE and mission.obstacles[0].height == 0.01


def test_every_shipped_mission_is_within_bounds() -> None:
    paths = sorted(MISSIONS.glob("*.yaml"))
    assert paths
    for path in paths:
        Mission.from_yaml(path)


def test_plan_max_steps_is_bounded_like_the_file(capsys: pytest.CaptureFixture[str]) -> None:
    mission = str(MISSIONS / "paper_type1.yaml")
    code = main(["plan", mission, "--max-steps", "99999999999999999999999"])
    _, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].endswith(
        "argument --max-steps: must be at most 10000000 (got 99999999999999999999999)"
    )
    assert main(["plan", mission, "--max-steps", "5"]) == 3  # a timeout: not reached
    assert "max_steps 5 reached" in capsys.readouterr().out


# ----------------------------------------------------------------------------------------
# Numbers YAML reads as text


@pytest.mark.parametrize(
    ("written", "fixed"),
    [("1e-6", "1.0e-6"), ("1e3", "1.0e+3"), ("-2.5E+2", "-2.5E+2"), ("7.e1", "7.0e+1")],
)
def test_an_exponent_yaml_reads_as_text_gets_a_hint(
    tmp_path: Path, written: str, fixed: str
) -> None:
    text = edit(BASE, ("radius: 3.0, height: 30.0", f"radius: 3.0, height: {written}"))
    message = error(tmp_path, text)
    if fixed == written:  # YAML reads it as a number: it is only too small
        assert message == f":24: obstacles[0].height: must be > 0 (got {float(written)})"
    else:
        assert message == (
            f":24: obstacles[0].height: must be a number (got '{written}') "
            f"(YAML reads {written} as text: write {fixed})"
        )


def test_text_that_is_no_number_gets_no_hint(tmp_path: Path) -> None:
    text = edit(BASE, ("radius: 3.0, height: 30.0", "radius: 3.0, height: 1e3m"))
    assert error(tmp_path, text) == ":24: obstacles[0].height: must be a number (got '1e3m')"


# ----------------------------------------------------------------------------------------
# Names: part of the flight log's file name

NAME_RULE = (
    "may contain only letters, digits, spaces and _ . - (at most 64, no leading dot, no "
    "leading or trailing space): it names the flight's log file"
)


@pytest.mark.parametrize(
    ("name", "shown"),
    [
        ('"../../etc/x"', "'../../etc/x'"),
        ("a/b", "'a/b'"),
        ('"a\\\\b"', "'a\\\\b'"),
        ('"a\\nb"', "'a\\nb'"),
        ('"\\e[31mred"', "'\\x1b[31mred'"),
        (".hidden", "'.hidden'"),
        ('" padded"', "' padded'"),
        ('"padded "', "'padded '"),
        ("café", "'café'"),
        ("x" * 65, "'" + "x" * 36 + "..."),
    ],
)
def test_unsafe_names_are_refused(tmp_path: Path, name: str, shown: str) -> None:
    text = edit(BASE, ("name: test", f"name: {name}"))
    assert error(tmp_path, text) == f":2: name: {NAME_RULE} (got {shown})"


@pytest.mark.parametrize("name", ["paper-type1", "formation_px4_sitl", "v1.2", "My mission 2"])
def test_plain_names_load(tmp_path: Path, name: str) -> None:
    mission = Mission.from_yaml(write(tmp_path, edit(BASE, ("name: test", f"name: {name}"))))
    assert mission.name == name


# ----------------------------------------------------------------------------------------
# Aliases


@pytest.mark.timeout(20)  # expanding it takes hours
def test_an_alias_bomb_is_refused_fast(tmp_path: Path) -> None:
    lines = ["version: 1", "a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for previous, name in zip("abcdefgh", "bcdefghi", strict=True):
        lines.append(f"{name}: &{name} [{', '.join([f'*{previous}'] * 9)}]")
    started = time.perf_counter()
    message = error(tmp_path, "\n".join(lines) + "\n")
    assert time.perf_counter() - started < 2.0
    assert message == (
        f": invalid YAML: its aliases expand it to more than {MAX_NODES:,} values (an alias bomb?)"
    )


@pytest.mark.timeout(20)  # validating it took hours
def test_an_alias_bomb_given_as_data_is_refused_fast() -> None:
    """The same list given over and over (what yaml.safe_load makes of aliases) is capped
    like a file's aliases; a list given twice is still a mission."""
    bomb: list[object] = ["lol"] * 9
    for _ in range(8):
        bomb = [bomb] * 9
    started = time.perf_counter()
    with pytest.raises(MissionError) as info:
        Mission.from_dict(yaml.safe_load(BASE) | {"goal": bomb})
    assert time.perf_counter() - started < 2.0
    assert str(info.value) == (
        f"<dict>: its aliases expand it to more than {MAX_NODES:,} values (an alias bomb?)"
    )
    data = yaml.safe_load(BASE)
    center = data["obstacles"][0]["center"]
    data["obstacles"][1]["center"] = center
    assert Mission.from_dict(data).obstacles[1].center == (20.0, 20.0)


def test_ordinary_anchors_and_aliases_still_load(tmp_path: Path) -> None:
    text = edit(
        BASE,
        ("  - {type: cylinder, center: [20, 20], radius: 3.0, height: 30.0}\n",
         "  - &tree {type: cylinder, center: [20, 20], radius: 3.0, height: 30.0}\n"
         "  - {<<: *tree, center: [25, 5]}\n"),
        ("start: [0, 0, 5]", "start: &z5 [0, 0, 5]"),
        ("home: [0, 0], system_id: 1}", "home: [0, 0], system_id: 1}\n  # z5: *z5"),
    )  # fmt: skip
    mission = Mission.from_yaml(write(tmp_path, text))
    assert [o.center for o in mission.obstacles] == [(20.0, 20.0), (25.0, 5.0), (10.0, 30.0)]
    assert mission.obstacles[1].radius == 3.0 and mission.obstacles[1].height == 30.0


def _walk(text: str, names: bool = False, keys_first: bool = False) -> list[tuple[str, Loc]]:
    """What :func:`walk_nodes` yields for ``text`` (a scalar's value, another node's kind),
    or the one line it refuses ``text`` with, as ``[(line: path: problem, ())]``."""

    def fail(problem: str, line: int, loc: Loc) -> ValueError:
        return ValueError(f"{line}: {dotted(loc)}: {problem}")

    root = yaml.compose(text)
    assert root is not None
    nodes = walk_nodes(root, fail, names=names, keys_first=keys_first)
    try:
        return [(n.value if isinstance(n, yaml.ScalarNode) else type(n).__name__, loc)
                for n, loc in nodes]  # fmt: skip
    except ValueError as exc:
        return [(str(exc), ())]


def test_the_node_walker_takes_each_node_once_parents_first() -> None:
    """An alias's node is walked where it is first met; a ``<<:`` merge is not followed."""
    assert _walk("a: &v [1, 2]\nb: {c: *v, <<: {d: 3}, e: [4]}\n") == [
        ("MappingNode", ()), ("SequenceNode", ("a",)), ("1", ("a", 0)), ("2", ("a", 1)),
        ("MappingNode", ("b",)), ("SequenceNode", ("b", "e")), ("4", ("b", "e", 0)),
    ]  # fmt: skip


def test_the_node_walker_refuses_keys_in_the_files_order_or_each_mappings_first() -> None:
    """The mission loader reports the first problem in the file; the sweep (keys_first)
    every key of a mapping before what is below it, as it always has."""
    text = "a: {x: [1, &r [*r]], x: 2}\na: 3\n"
    assert _walk(text) == [("1: a.x[1][0]: contains itself (a recursive YAML alias)", ())]
    assert _walk(text, keys_first=True) == [("2: : duplicate key 'a' (first on line 1)", ())]
    text = "m: {<<: {k: 1}, <<: {k: 2}, 5: 1, 5: 2}\n"  # merge keys are not names to check
    assert _walk(text)[-1] == ("1: m: duplicate key '5' (first on line 1)", ())
    assert _walk(text, names=True) == [("1: m: a key must be a name (got 5)", ())]


# ----------------------------------------------------------------------------------------
# Deep nesting

#: The two ways a goal nested deep is refused: shown cut short, or (deeper than Python's
#: stack lets the loader and YAML go) "nested too deeply".
DEEP_GOAL = ("goal: must be a list of 3 numbers (got " + "[" * 37 + "...)", "nested too deeply")


def nested(depth: int) -> object:
    """1 inside ``depth`` lists."""
    value: object = 1
    for _ in range(depth):
        value = [value]
    return value


@pytest.mark.parametrize("depth", [*range(300, 600, 20), 3000])
def test_data_nested_deep_is_one_line(depth: int) -> None:
    """Lists about 330-490 deep got past the loader's guards and then crashed with a
    RecursionError traceback in show(), building the error message."""
    with pytest.raises(MissionError) as info:
        Mission.from_dict(yaml.safe_load(BASE) | {"goal": nested(depth)})
    assert str(info.value) in {f"<dict>: {problem}" for problem in DEEP_GOAL}


@pytest.mark.parametrize("depth", [*range(300, 520, 30), 3000])
@pytest.mark.parametrize("style", ["flow", "block"])
def test_a_file_nested_deep_is_one_line(tmp_path: Path, depth: int, style: str) -> None:
    if style == "flow":
        goal = "goal: " + "[" * depth + "1" + "]" * depth + "\n"
    else:
        goal = "goal:\n" + "".join("  " * i + "-\n" for i in range(depth - 1))
        goal += "  " * (depth - 1) + "- 1\n"
    message = error(tmp_path, edit(BASE, ("goal: [40, 40, 10]\n", goal)))
    assert message in {f":5: {DEEP_GOAL[0]}", f": invalid YAML: {DEEP_GOAL[1]}"}


def test_check_of_a_file_nested_deep_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, edit(BASE, ("[40, 40, 10]", "[" * 400 + "]" * 400)))
    assert main(["check", str(path)]) != 0
    err = capsys.readouterr().err
    assert err.strip() == f"error: {path}:5: {DEEP_GOAL[0]}", err


@pytest.mark.timeout(20)
def test_show_looks_at_what_it_shows_only() -> None:
    """A value nested far deeper than Python's stack, or a million items long, is shown
    cut short at once; a short one in full."""
    started = time.perf_counter()
    assert show(nested(100_000)) == "[" * 37 + "..."
    assert show(list(range(1_000_000))) == "[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11..."
    assert show({"a": [1.0, None, True, "x"], "b": ()}) == "{a: [1.0, null, true, 'x'], b: []}"
    assert time.perf_counter() - started < 2.0


# ----------------------------------------------------------------------------------------
# A slot at the goal inside an obstacle


def test_a_final_slot_inside_an_obstacle_is_not_flyable(tmp_path: Path) -> None:
    extra = "  - {type: cylinder, center: [37, 40], radius: 1.0, height: 30.0}\n"
    text = edit(BASE, ("planner:\n", f"{extra}planner:\n"))
    path = write(tmp_path, text)
    with pytest.raises(PreflightError) as info:
        check_flyable(Mission.from_yaml(path))
    assert str(info.value) == (
        f"{path}: vehicles[1].slot: f1 ends at (37, 40, 10) (goal + slot), inside "
        "obstacles[2] (cylinder)"
    )


def test_a_final_slot_too_close_to_an_obstacle_is_not_flyable(tmp_path: Path) -> None:
    extra = "  - {type: cylinder, center: [40, 35.5], radius: 1.4, height: 30.0}\n"
    text = edit(BASE, ("planner:\n", f"{extra}planner:\n"))
    path = write(tmp_path, text)
    with pytest.raises(PreflightError) as info:
        check_flyable(Mission.from_yaml(path))
    assert str(info.value) == (
        f"{path}: vehicles[2].slot: f2 ends at (40, 37, 10) (goal + slot), 0.10 m from "
        "obstacles[2] (cylinder), closer than planner.vehicle_radius 0.2 m"
    )


def test_check_reports_a_final_slot_inside_an_obstacle_without_an_origin_too(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A mission without an origin is planned offline: ``check`` said it "plans offline"
    (the origin being the first rule broken), and ``plan`` then ended trapped."""
    monkeypatch.setenv("COLUMNS", "400")  # the line unwrapped
    extra = "  - {type: cylinder, center: [37, 40], radius: 1.0, height: 30.0}\n"
    origin = "origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}\n"
    path = write(tmp_path, edit(BASE, ("planner:\n", f"{extra}planner:\n"), (origin, "")))
    with pytest.raises(PreflightError) as info:
        check_plannable(Mission.from_yaml(path))
    slot = "vehicles[1].slot: f1 ends at (37, 40, 10) (goal + slot), inside obstacles[2] (cylinder)"
    assert str(info.value) == f"{path}: {slot}"
    assert main(["check", str(path)]) == 1  # wrong for plan and fly alike
    out = capsys.readouterr().out
    assert f"no plan reaches every slot: {path}: {slot}" in out, out
    assert "plans offline" not in out and "ok" not in out.split()


def test_the_default_step_limit_is_bounded_too() -> None:
    """3·|goal − start|/d + 1500 for a 100 km mission at 1 mm steps is 3·10⁸: bounded by
    MAX_STEPS as a given planner.max_steps is."""
    shipped = Mission.from_yaml(MISSIONS / "paper_type1.yaml")
    far = shipped.with_overrides({"planner.step": 0.001, "goal": [99_000.0, 0.0, 5.0]})
    assert default_max_steps(far) == MAX_STEPS
    assert default_max_steps(shipped) < MAX_STEPS


# ----------------------------------------------------------------------------------------
# Scalars YAML's construction cannot read


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        ("!!float abc", "cannot read 'abc' as float (could not convert string to float)"),
        ("!!int 0x1g", "cannot read '0x1g' as int (invalid literal for int() with base 16)"),
        (
            "!!timestamp 2020-99-99",
            "cannot read '2020-99-99' as timestamp (month must be in 1..12)",
        ),
        ("7" * 5000, "an integer of 5,000 digits (Python reads 4,300 at most)"),
    ],
    ids=["float", "int", "timestamp", "digits"],
)
def test_a_scalar_construction_cannot_read_is_one_line(
    tmp_path: Path, value: str, problem: str
) -> None:
    """Each was a ValueError traceback from YAML's constructor."""
    text = edit(BASE, ("ground: 0.0\n", f"ground: {value}\n"))
    assert error(tmp_path, text) == f":4: ground: invalid YAML: {problem}"


def test_an_integer_too_long_to_write_is_shown_by_its_length() -> None:
    """Python will not write an integer of more than 4,300 digits as text: shown, it was a
    ValueError traceback."""
    with pytest.raises(MissionError) as info:
        Mission.from_dict({**yaml.safe_load(BASE), "ground": 10**5000})
    assert "ground: must be a number (got an integer of 16,610 bits)" in str(info.value)


def test_a_key_twice_in_a_mapping_written_in_a_merge_is_refused(tmp_path: Path) -> None:
    """``<<: {a: 1, a: 2}``: the merged mapping's own keys are checked where it is written
    (its second key silently won)."""
    text = edit(BASE, ("planner:\n  method: robust\n", "planner: {<<: {step: 0.1, step: 0.2}}\n"))
    assert error(tmp_path, text) == ":26: planner: duplicate key 'step' (first on line 26)"
