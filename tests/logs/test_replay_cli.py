"""``apf-mav replay`` on the command line: every argument refused before any work, the
mission refused when it is not the log's, and a summary that fits 80 columns."""

from __future__ import annotations

import argparse
import io
import re
from pathlib import Path
from typing import Any

import pytest
import yaml
from rich.console import Console

from apf_mav.cli import main
from apf_mav.cli.common import EXIT_USAGE
from apf_mav.cli.main import build_parser
from apf_mav.cli.replay import print_summary
from apf_mav.errors import UsageError
from apf_mav.logs.reader import read_log
from apf_mav.logs.replay import summarise
from tests.logs.fleet_synth import FLEET_MISSION, fleet_log, fleet_mission
from tests.logs.synth import LINE_MISSION, ORIGIN, line_log
from tests.support.paths import MISSIONS

ARRIVED = (20.5, "arrived: leader 0.00 m from the goal, worst follower 0.00 m from its slot")


@pytest.fixture
def fleet(tmp_path: Path) -> tuple[Path, Path]:
    """A clean six-vehicle flight's .tlog and its mission file."""
    log = fleet_log(hold_for=1.0, events=[ARRIVED]).save(tmp_path / "fleet.tlog")
    mission = tmp_path / "fleet.yaml"
    mission.write_text(yaml.safe_dump(FLEET_MISSION))
    return log, mission


def _refused(capsys: pytest.CaptureFixture[str], argv: list[str], *texts: str) -> str:
    """``argv`` is a usage error (exit 2), one red line naming ``texts``, printed before
    any work: nothing on stdout (no summary, no "streaming ...")."""
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == EXIT_USAGE, (out, err)
    assert out == "", out
    assert err.count("\n") == 1 and err.startswith("error: "), err
    for text in texts:
        assert text in err, err
    return err


def _handler_raises(argv: list[str]) -> UsageError:
    args: argparse.Namespace = build_parser().parse_args(argv)
    with pytest.raises(UsageError) as info:
        args.handler(args, Console(file=io.StringIO()))
    return info.value


# --- arguments, before any work ------------------------------------------------------------
def test_a_plot_that_cannot_be_written_is_refused_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fleet: tuple[Path, Path]
) -> None:
    """Before: the whole summary, then an error from savefig."""
    log, mission = map(str, fleet)
    base = ["replay", log, "--mission", mission]
    _refused(capsys, [*base, "--plot", "/missing/x.png"], "--plot /missing/x.png", "/missing")
    _refused(capsys, [*base, "--plot", str(tmp_path / "x.txt")], "--plot", "unknown file type")
    _refused(capsys, [*base, "--plot", str(tmp_path)], "--plot", "is a directory")
    _handler_raises([*base, "--plot", "/missing/x.png"])


def test_a_csv_directory_that_is_a_file_is_refused_first(
    capsys: pytest.CaptureFixture[str], fleet: tuple[Path, Path]
) -> None:
    log, mission = map(str, fleet)
    _refused(capsys, ["replay", log, "--csv", mission], f"--csv {mission}", "is a file")


def test_a_bad_override_is_refused_first_with_a_suggestion(
    capsys: pytest.CaptureFixture[str], fleet: tuple[Path, Path]
) -> None:
    """Before: the summary and the re-plan of the recorded mission, then the error."""
    log, mission = map(str, fleet)
    base = ["replay", log, "--mission", mission, "--replan"]
    _refused(
        capsys,
        [*base, "--set", "planner.k_obs=20", "--set", "planner.k_ob=20"],
        "--set planner.k_ob=20",
        "unknown key",
        "did you mean 'k_obs'?",
    )
    _refused(capsys, [*base, "--set", "planner.k_obs=-1"], "--set planner.k_obs=-1")
    _refused(capsys, [*base, "--set", "x"], "--set x", "bad override 'x'")


def test_a_bad_speed_is_refused_before_streaming(
    capsys: pytest.CaptureFixture[str], fleet: tuple[Path, Path]
) -> None:
    """Before: "streaming … at ×0" printed, then the error."""
    log = str(fleet[0])
    url = "udpout:127.0.0.1:9"
    for speed in ("0", "-1", "nan", "inf"):
        _refused(capsys, ["replay", log, "--stream", url, "--speed", speed], f"--speed {speed}")
    _refused(capsys, ["replay", log, "--speed", "2"], "--speed only paces --stream")


@pytest.mark.parametrize(
    ("url", "says"),
    [
        ("bogus", "not a stream URL"),
        ("/dev/ttyUSB0", "not a stream URL"),
        ("udp:127.0.0.1:14550", "not a stream URL"),
        ("udpout:127.0.0.1", "expected udpout:HOST:PORT"),
        ("tcp:localhost:http", "port 'http'"),
        ("udpout:127.0.0.1:70000", "port '70000'"),
    ],
)
def test_a_stream_url_of_another_kind_is_refused_naming_the_schemes(
    capsys: pytest.CaptureFixture[str], fleet: tuple[Path, Path], url: str, says: str
) -> None:
    """Before: ``bogus`` was opened as a serial port ("No module named 'serial'")."""
    err = _refused(capsys, ["replay", str(fleet[0]), "--stream", url], f"--stream {url}", says)
    if says == "not a stream URL":
        for scheme in ("udpout:", "udpin:", "tcp:", "tcpin:"):
            assert scheme in err


def test_a_log_given_twice_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fleet: tuple[Path, Path]
) -> None:
    """Before: its records merged with themselves, every count doubled, exit 0."""
    log = str(fleet[0])
    _refused(capsys, ["replay", log, log], "given twice", "would count twice")
    other = tmp_path / "sub" / ".." / fleet[0].name  # the same file by another name
    (tmp_path / "sub").mkdir()
    _refused(capsys, ["replay", log, str(other)], f"also as {log}")


# --- the mission must be the log's ---------------------------------------------------------
def test_the_mission_may_be_a_shipped_ones_name(
    capsys: pytest.CaptureFixture[str], fleet: tuple[Path, Path]
) -> None:
    """As every other verb takes it (before: "paper_type1: no such file"): the shipped
    paper_type1 is read, and refused for not being the six-vehicle log's."""
    _refused(
        capsys, ["replay", str(fleet[0]), "--mission", "paper_type1"], "not the mission of this log"
    )


def test_a_mission_that_is_not_the_logs_is_refused(
    capsys: pytest.CaptureFixture[str], fleet: tuple[Path, Path]
) -> None:
    """The six-vehicle log with the one-vehicle paper_type1.yaml: before, exit 0, system 1
    renamed uav0 and measured against paper_type1's obstacles, without a word."""
    _refused(
        capsys,
        ["replay", str(fleet[0]), "--mission", str(MISSIONS / "paper_type1.yaml")],
        "not the mission of this log",
        "the log has 6 vehicle(s)",
        "in the log, not in the mission: system id(s) 2, 3, 4, 5, 6",
    )


def test_a_clean_flight_with_its_mission_is_summarised(
    capsys: pytest.CaptureFixture[str], fleet: tuple[Path, Path]
) -> None:
    log, mission = map(str, fleet)
    assert main(["replay", log, "--mission", mission]) == 0
    out = capsys.readouterr().out
    assert "6 vehicle(s); frame: mission (fleet)" in out
    assert "warning" not in out
    assert "outcome: reached — formation at the goal at t = 19.8 s" in out
    assert "the flight reported: arrived: leader 0.00 m from the goal" in out


# --- 80 columns ----------------------------------------------------------------------------
NARROW_HEADERS = (
    "vehicle",
    "flight (s)",
    "path (m)",
    "max speed (m/s)",
    "time in mode (s)",
    "min clearance (m)",
    "min separation (m)",
    "formation error (m)",
)


def _render(tmp: Path, width: int, **kw: Any) -> str:
    log = read_log(fleet_log(hold_for=1.0, events=[ARRIVED]).save(tmp / "f.tlog"), origin=ORIGIN)
    mission = fleet_mission()
    out = Console(width=width, record=True, file=io.StringIO())
    print_summary(out, log, summarise(log, mission), mission.name, **kw)
    return out.export_text()


def test_the_summary_fits_80_columns_with_its_headers_whole(tmp_path: Path) -> None:
    """Six vehicles, six obstacles: before, one 8-column table squeezed into 80 columns
    with every header broken over several lines."""
    text = _render(tmp_path, 80)
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= 80
    # Each table's header is one line (┏ border, ┃ header, ┡ rule): no header wraps.
    tops = [k for k, line in enumerate(lines) if line.startswith("┏")]
    assert tops
    for k in tops:
        assert lines[k + 1].startswith("┃") and lines[k + 2].startswith("┡"), lines[k : k + 4]
    header_lines = [line for line in lines if line.startswith("┃")]
    for header in NARROW_HEADERS:
        assert any(header in line for line in header_lines), header
    # Nothing is lost: every vehicle with each of its figures.
    for name, sid in [("leader", 1), ("f1", 2), ("f2", 3), ("f3", 4), ("f4", 5), ("f5", 6)]:
        assert f"{name} ({sid})" in text
    assert "5:cone" in text and "OFFBOARD 20.0" in text
    assert re.search(r"0\.0\d / 0\.0\d / 0\.0\d", text)
    assert "mean / p95 / max" in text


def test_wide_gives_the_one_table(tmp_path: Path) -> None:
    text = _render(tmp_path, 200, wide=True)
    header = next(line for line in text.splitlines() if line.startswith("┃"))
    for column in ("flight time (s)", "formation error mean / p95 / max (m)", "time in mode"):
        assert column in header


def test_wide_on_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "250")
    log = line_log().save(tmp_path / "line.tlog")
    mission = tmp_path / "line.yaml"
    mission.write_text(yaml.safe_dump(LINE_MISSION))
    assert main(["replay", str(log), "--mission", str(mission), "--wide"]) == 0
    assert "formation error mean / p95 / max (m)" in capsys.readouterr().out


def test_a_ulog_of_one_mission_vehicle_is_measured_with_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A PX4 ULog holds one vehicle (system 3 here): with the mission of its formation the
    replay is still useful, and says, on one line, what the log lacks."""
    from tests.logs.test_ulog import flight_ulog

    ulog = str(flight_ulog(tmp_path / "f.ulg"))
    two = {
        **LINE_MISSION,
        "vehicles": [
            LINE_MISSION["vehicles"][0],
            {**LINE_MISSION["vehicles"][1], "system_id": 3},
        ],
    }
    mission = tmp_path / "two.yaml"
    mission.write_text(yaml.safe_dump(two))
    assert main(["replay", ulog, "--mission", str(mission)]) == 0
    out = capsys.readouterr().out
    warning = [line for line in out.splitlines() if line.startswith("warning: ")]
    assert len(warning) == 1
    assert "in the mission, not in the log: lead (system id 1)" in warning[0]
    assert "wing (3)" in out
    # Re-streaming needs a .tlog: refused before the summary.
    _refused(
        capsys,
        ["replay", ulog, "--stream", "udpout:127.0.0.1:9"],
        "--stream re-sends .tlog records",
    )


def test_a_stray_timestamp_is_reported_as_damage(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """One record 47,000 s after its neighbours: the summary says a record was skipped and
    the flight is 20 s long (it said 47,018 s, with no word of damage)."""
    import struct

    recs = line_log().records
    (usec,) = struct.unpack(">Q", recs[700][:8])
    recs[700] = struct.pack(">Q", usec + 47_000_000_000) + recs[700][8:]
    log = tmp_path / "stray.tlog"
    log.write_bytes(b"".join(recs))
    mission = tmp_path / "line.yaml"
    mission.write_text(yaml.safe_dump(LINE_MISSION))
    assert main(["replay", str(log), "--mission", str(mission)]) == 0
    out = capsys.readouterr().out
    assert f"{len(recs) - 1} records, 20.0 s, 2 vehicle(s)" in out
    assert re.search(r"skipped 1 corrupt or truncated record\(s\) \(\d+ bytes\)", out)
    assert "47" not in out.split("\n", 1)[0].replace(str(log), "")


def test_the_summary_says_the_clock_was_set(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A companion computer that set its clock an hour back mid-flight: the summary says so,
    and the flight is still 20 s long (the step taken out is one record interval at most)."""
    import struct

    recs = line_log().records
    half = len(recs) // 2
    for k in range(half, len(recs)):
        (usec,) = struct.unpack(">Q", recs[k][:8])
        recs[k] = struct.pack(">Q", usec - 3_600_000_000) + recs[k][8:]
    log = tmp_path / "clock.tlog"
    log.write_bytes(b"".join(recs))
    assert main(["replay", str(log)]) == 0
    out = capsys.readouterr().out
    assert re.search(rf"{len(recs)} records, 20\.[01] s", out), out
    assert "clock was set 1 time(s) during the log" in out and "skipped" not in out
