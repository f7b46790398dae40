"""The command line: each verb, its exit codes, and one-line errors without tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from apf_mav.cli import main
from tests.support.paths import MISSIONS


@pytest.fixture(autouse=True)
def wide_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "200")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_check_prints_a_summary(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "check", str(MISSIONS / "formation.yaml"))
    assert code == 0
    assert "6 vehicle(s)" in out and "5 cylinder(s), 1 cone(s)" in out
    assert "flyable: on_arrival return" in out


def test_check_says_why_a_paper_mission_is_not_flyable(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "check", str(MISSIONS / "paper_formation.yaml"))
    assert code == 0
    assert "not flyable as it is" in out and "origin" in out


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("version: 1\nname: x\ngoal: [1, 2, 3]\nvehicles: []\n", "vehicles: needs at least 1"),
        ("version: 1\nname: x\nbogus: 1\n", "bogus"),
        ("version: 1\nname: [unclosed\n", "line"),
        ("", "empty"),
    ],
)
def test_bad_files_give_one_red_line_and_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expected: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    code, out, err = run(capsys, "check", str(path))
    assert code == 1
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and str(path) in lines[0]
    assert expected in lines[0]
    assert "Traceback" not in err


def test_missing_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, "plan", str(tmp_path / "nope.yaml"))
    assert code == 1
    assert err.strip() == f"error: {tmp_path / 'nope.yaml'}: no such file"


def test_plan_reports_outcome_and_writes_a_plot(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    png = tmp_path / "p.png"
    code, out, _ = run(capsys, "plan", str(MISSIONS / "paper_type1.yaml"), "--plot", str(png))
    assert code == 0
    assert "reached" in out and "min obstacle clearance" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_exit_code_3_when_the_goal_is_not_reached(capsys: pytest.CaptureFixture[str]) -> None:
    """3, not 2: 2 is what every verb returns for a usage error."""
    code, out, _ = run(
        capsys, "plan", str(MISSIONS / "paper_type1.yaml"), "--method", "traditional", "--events"
    )
    assert code == 3
    assert "trapped" in out


def test_evaluate_small_run_writes_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_json = tmp_path / "t2.json"
    code, out, _ = run(
        capsys,
        "evaluate",
        "--trials",
        "4",
        "--workers",
        "1",
        "--rows",
        "near,type2",
        "--json",
        str(out_json),
    )
    assert code == 0
    assert "Table 2" in out and "Single drone, target near obstacle" in out
    data = json.loads(out_json.read_text())
    assert data["trials"] == 4
    assert set(data["cells"]) == {
        f"{r}/{m}" for r in ("near", "type2") for m in ("traditional", "paper", "robust")
    }
    assert len(data["runs"]) == 4 * 2 * 3
    for cell in data["cells"].values():
        lo, hi = cell["interval"]
        assert 0.0 <= lo <= cell["rate"] <= hi <= 1.0


def test_evaluate_rejects_an_unknown_row(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "evaluate", "--trials", "1", "--rows", "nope")
    assert code == 2
    assert "unknown row 'nope'" in err


def test_console_script_runs_in_a_subprocess(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 2\n")
    proc = subprocess.run(
        [sys.executable, "-m", "apf_mav.cli", "check", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_evaluate_ablation_shows_what_a_fix_buys(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys,
        "evaluate",
        "--trials",
        "3",
        "--workers",
        "1",
        "--rows",
        "type2",
        "--methods",
        "robust",
        "--ablation",
        "--wide",  # the full table: a column per fix
    )
    assert code == 0
    assert "What each fix buys" in out
    # Without the tangent escape robust falls back to the paper's Type 2 weighting, which
    # never passes the narrow gaps of this row.
    lines = out.splitlines()
    lines = lines[next(i for i, line in enumerate(lines) if "What each fix buys" in line) :]
    row = next(line for line in lines if "Type 2" in line)
    cells = [c.strip() for c in row.split("│") if c.strip()]
    header = next(line for line in lines if "tangent_escape" in line)
    names = [c.strip() for c in header.split("┃") if c.strip()]
    assert cells[names.index("robust")].startswith("100.0 %")
    assert cells[names.index("tangent_escape")].startswith("0.0 %")


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", str(MISSIONS / "paper_type1.yaml"), "--max-steps", "-5"],
        ["evaluate", "--trials", "0"],
        ["evaluate", "--seed", "-1"],
        ["evaluate", "--workers", "x"],
    ],
)
def test_bad_numbers_are_refused_by_the_parser(
    capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: apf-mav "), err
    assert argv[-2] in lines[0]  # names the option


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "--trials", "1", "--json", "/nonexistent-dir/t.json"],
        ["plan", str(MISSIONS / "paper_type1.yaml"), "--plot", "/nonexistent-dir/p.png"],
    ],
)
def test_unwritable_outputs_fail_before_any_work(
    capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    assert err.strip() == f"error: {argv[-2]} {argv[-1]}: directory /nonexistent-dir does not exist"


def test_mission_text_is_printed_as_text_not_markup(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """A mission's name may not hold markup (nor a path), but its file's name may."""
    path = tmp_path / "x[b]y[i].yaml"
    path.write_text(
        'version: 1\nname: "x"\ngoal: [10, 0, 5]\n'
        "vehicles: [{id: a, role: leader, start: [0, 0, 5], system_id: 1}]\n"
    )
    code, out, _ = run(capsys, "check", str(path))
    assert code == 0
    assert f"({path}, version 1)" in out
    path.write_text(path.read_text() + "obstacles: [{kind: cone, center: [1, 1], radius: -1}]\n")
    code, _, err = run(capsys, "check", str(path))
    assert code != 0 and f"error: {path}:" in err


def test_version_and_the_package_runs_as_a_module() -> None:
    from apf_mav import __version__

    proc = subprocess.run(
        [sys.executable, "-m", "apf_mav", "--version"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0 and proc.stdout.strip() == f"apf-mav {__version__}"


def test_every_verb_and_argument_says_what_it_is_and_help_lists_the_exit_codes() -> None:
    from apf_mav.cli.main import EXIT_CODES, build_parser

    parser = build_parser()
    verbs = next(a for a in parser._actions if a.dest == "command").choices
    assert isinstance(verbs, dict)
    assert verbs is not None and {"check", "plan", "evaluate", "fly", "replay", "missions"} <= set(
        verbs
    )
    for name, verb in verbs.items():
        assert verb.description, f"{name} has no description"
        for action in verb._actions:
            if action.dest != "help":
                assert action.help, f"{name} {action.option_strings or action.dest}: no help"
        text = verb.format_help()
        assert all(f"{code:3d}" in text for code in EXIT_CODES), name
    assert "130" in parser.format_help() and "usage: a bad command-line argument" in (
        parser.format_help()
    )


def test_a_plot_of_an_unknown_type_is_refused_before_work(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    for target in (tmp_path / "x.foo", tmp_path / "noext", tmp_path):
        code, out, err = run(
            capsys, "plan", str(MISSIONS / "paper_type1.yaml"), "--plot", str(target)
        )
        assert code == 2 and out == "", (target, out)
        assert err.startswith(f"error: --plot {target}: ") and len(err.strip().splitlines()) == 1


def test_check_never_prints_a_negative_zero(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "check", str(MISSIONS / "paper_formation.yaml"))
    assert code == 0 and "-0," not in out and "-0)" not in out


def test_shipped_missions_by_name(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "missions")
    assert code == 0 and "formation (demo)" in out and "paper_type1" in out
    code, out, _ = run(capsys, "check", "demo")
    assert code == 0 and out.startswith("formation ")
    code, _, err = run(capsys, "check", "paper_typ1")
    assert code == 1 and "did you mean 'paper_type1'?" in err


def test_an_interrupted_flight_says_in_one_line_who_landed_who_holds_and_what_to_do() -> None:
    """Ctrl-C with the leader stacked over f1, which did not come down: one line (not the
    old "interrupted (interrupted by SIGINT) … error: interrupted: …"), naming who landed,
    who is left in the air and why, and what to do."""
    import numpy as np

    from apf_mav.cli.fly import interrupted_line
    from apf_mav.flight.result import FlightResult, VehicleEnd

    ends = [
        VehicleEnd("HOLD", True, True, "holding"),
        VehicleEnd("HOLD", True, True, "holding"),
        VehicleEnd("OFFBOARD", False, False, "landed, disarmed"),
    ]
    result = FlightResult(
        "interrupted", "interrupted by SIGINT", 130, 20.0, ("leader", "f1", "f2"),
        np.zeros(3), 1.0, 2.0, 0.5, None, None, None, ends,
        held={"leader": "above a vehicle that did not land", "f1": "a second signal"},
    )  # fmt: skip
    line = interrupted_line(result)
    assert "\n" not in line and line.count("interrupted") == 1, line
    assert line.startswith("interrupted by SIGINT: landed f2; left in the air: "), line
    assert "leader holding (above a vehicle that did not land)" in line
    assert "f1 holding (a second signal)" in line
    assert "take them over from a ground station or RC" in line
    everyone = FlightResult(
        "interrupted", "interrupted by SIGTERM", 143, 20.0, ("leader",), np.zeros(1), 1.0,
        2.0, 0.5, None, None, None, [ends[2]],
    )  # fmt: skip
    assert interrupted_line(everyone) == "interrupted by SIGTERM: landed leader"
