"""``apf-mav evaluate`` as a user meets it: Ctrl-C and SIGTERM on a running evaluation,
arguments refused before any work, tables that fit 80 columns."""

from __future__ import annotations

import contextlib
import io
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from rich.console import Console

from apf_mav.cli import evaluate as cli
from apf_mav.cli import main
from apf_mav.planner import METHODS
from apf_mav.sim import evaluate as ev
from tests.support.paths import ROOT

# --- a running evaluation, stopped -------------------------------------------------------

#: Generous for a loaded CI machine: the target is 2 s.
STOP_WITHIN = 5.0


def children(pid: int) -> list[int]:
    """The pids whose parent is ``pid`` (from /proc, no psutil)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            found.append(int(entry.name))
    return found


def alive(pid: int) -> bool:
    """A process that exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


class Evaluation:
    """``python -m apf_mav evaluate --trials 200 --workers 2`` in its own process group (as
    a terminal's foreground job), running once both workers are up and a few chunks done."""

    def __init__(self) -> None:
        env = dict(os.environ, COLUMNS="80", PYTHONPATH=str(ROOT))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "apf_mav", "evaluate", "--trials", "200", "--workers", "2"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            cwd=ROOT,
            env=env,
        )
        deadline = time.monotonic() + 60
        while len(children(self.proc.pid)) < 2:
            assert self.proc.poll() is None, self.proc.communicate()
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.05)
        self.workers = children(self.proc.pid)
        time.sleep(3.0)  # a chunk takes 0.3-3 s: let a few finish
        assert self.proc.poll() is None, "finished before it could be interrupted"

    def ctrl_c(self) -> None:
        """What Ctrl-C at a terminal does: SIGINT to the whole foreground process group."""
        os.killpg(self.proc.pid, signal.SIGINT)

    def wait(self, timeout: float) -> tuple[int, str, str, float]:
        """Exit code, stdout, stderr and seconds taken; the group is killed on a timeout."""
        started = time.monotonic()
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            out, err = self.proc.communicate()
            pytest.fail(f"still running {timeout} s after the signal\n{out}\n{err}")
        return self.proc.returncode, out, err, time.monotonic() - started

    def kill(self) -> None:
        for pid in [self.proc.pid, *self.workers]:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)

    def left_alive(self) -> list[int]:
        deadline = time.monotonic() + 1.0  # the kernel's reaping, not the program's
        while any(alive(p) for p in self.workers) and time.monotonic() < deadline:
            time.sleep(0.02)
        return [p for p in self.workers if alive(p)]


@pytest.fixture
def evaluation() -> Iterator[Evaluation]:
    running = Evaluation()
    yield running
    running.kill()  # whatever the test did, nothing is left behind


def assert_partial(out: str, err: str) -> None:
    total = 200 * len(ev.ROWS) * len(METHODS)  # the evaluation's runs
    done = re.search(rf"interrupted: (\d+) of {total} runs done", err)
    assert done, err
    assert int(done.group(1)) >= 50, err  # at least one chunk
    assert f"Table 2, partial: {done.group(1)} of {total} runs" in out
    assert "Traceback" not in err, err


def test_ctrl_c_stops_at_once_and_prints_what_finished(evaluation: Evaluation) -> None:
    evaluation.ctrl_c()
    code, out, err, took = evaluation.wait(timeout=30)
    assert code == 130 and took < STOP_WITHIN, (code, took, err)
    assert_partial(out, err)  # workers got SIGINT too: no traceback from them
    assert evaluation.left_alive() == []


def test_a_second_ctrl_c_exits_at_once(evaluation: Evaluation) -> None:
    evaluation.ctrl_c()
    time.sleep(0.01)  # while the first is being handled
    evaluation.ctrl_c()
    code, _, err, took = evaluation.wait(timeout=30)
    assert code == 130 and took < STOP_WITHIN, (code, took, err)
    assert "Traceback" not in err, err
    assert evaluation.left_alive() == []


def test_sigterm_exits_143_and_leaves_no_worker(evaluation: Evaluation) -> None:
    evaluation.proc.terminate()  # the parent alone, as `kill PID` does
    code, out, err, took = evaluation.wait(timeout=30)
    assert code == 143 and took < STOP_WITHIN, (code, took, err)
    assert_partial(out, err)
    assert evaluation.left_alive() == []


# --- arguments, before any work ----------------------------------------------------------


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str, float]:
    started = time.monotonic()
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err, time.monotonic() - started


def refused(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    """The one line of a usage error given before any simulation (which takes seconds)."""
    code, out, err, took = run(capsys, "evaluate", *argv)
    assert code == 2, err
    assert out == "" and took < 2.0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def test_a_json_path_that_cannot_be_written_is_refused_before_work(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    line = refused(capsys, "--json", str(tmp_path))
    assert line == f"error: --json {tmp_path}: is a directory, not a file"
    line = refused(capsys, "--json", str(tmp_path / "missing" / "t.json"))
    assert line.endswith(f"directory {tmp_path / 'missing'} does not exist")


def test_a_plot_path_that_is_no_image_is_refused_before_work(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    line = refused(capsys, "--plot", str(tmp_path / "table.txt"))
    assert line.startswith(f"error: --plot {tmp_path / 'table.txt'}: ") and ".png" in line


def test_the_plot_is_written_beside_the_table(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    png = tmp_path / "table.png"
    argv = ["--trials", "2", "--workers", "1", "--rows", "type2", "--plot", str(png)]
    code, out, err, _ = run(capsys, "evaluate", *argv)
    assert code == 0, err
    assert f"plot written to {png}" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into any directory")
def test_a_json_path_in_an_unwritable_directory_is_refused_before_work(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    assert refused(capsys, "--json", str(locked / "t.json")).endswith("is not writable")


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--rows", "nera"], "--rows: unknown row 'nera' (did you mean 'near'?)"),
        (["--rows", "near,typ2"], "--rows: unknown row 'typ2' (did you mean 'type2'?)"),
        (["--rows", "near,"], f"--rows: unknown row '' (choose from {', '.join(ev.ROWS)})"),
        (["--methods", "robst"], "--methods: unknown method 'robst' (did you mean 'robust'?)"),
        (["--methods", "zzz"], "--methods: unknown method 'zzz' (choose from traditional, paper"),
        (["--trials", "0"], "--trials: must be at least 1"),
        (["--workers", "x"], "--workers: must be a whole number"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], expected: str
) -> None:
    assert expected in refused(capsys, *argv)


def test_names_drop_repeats_and_keep_order() -> None:
    assert cli.names("type2, near,type2", ev.ROWS, "--rows", "row") == ["type2", "near"]
    assert cli.names(None, METHODS, "--methods", "method") == list(METHODS)


# --- tables at 80 columns ----------------------------------------------------------------


def cell(row: str, m: str, runs: int) -> ev.Cell:
    """A cell with its widest figures: a collision in one run of 16, paths over 100 m."""
    c = ev.Cell()
    for k in range(runs):
        outcome = "collided" if k % 16 == 0 else "reached"
        c.add(ev.Trial(row, k, m, outcome, 3000 + k, 123.45, 12.345, straight=100.0))
    return c


def worst_cells(trials: int) -> cli.Cells:
    """Every cell of Table 2 and the ablation; one of them partial (fewer runs)."""
    cells = {(row, m): cell(row, m, trials) for row in ev.ROWS for m in (*METHODS, *ev.ABLATIONS)}
    cells[("type2", "paper")] = cell("type2", "paper", trials - 1)
    return cells


def render(wide: bool, cells: cli.Cells, trials: int, width: int = 80) -> list[str]:
    out = Console(width=width, record=True, file=io.StringIO())
    title = f"Table 2 — {trials} trials per cell, seed 0 (12.3 s)"
    cli.show(
        out,
        cli.table2(cells, ev.ROWS, METHODS, trials=trials, title=title, compact=False),
        cli.table2(cells, ev.ROWS, METHODS, trials=trials, title=title, compact=True),
        notes=cli.TABLE2_NOTES,
        compact_notes=cli.TABLE2_COMPACT_NOTES,
        wide=wide,
    )
    cli.show(
        out,
        cli.ablation_table(cells, ev.ROWS, trials=trials, compact=False),
        cli.ablation_table(cells, ev.ROWS, trials=trials, compact=True),
        compact_notes=cli.ABLATION_COMPACT_NOTES,
        wide=wide,
    )
    return out.export_text().splitlines()


def headers(lines: list[str]) -> list[list[str]]:
    """The header row of each table, as its cells (only headers are ruled with ┃)."""
    return [[c.strip() for c in line.split("┃") if c.strip()] for line in lines if "┃" in line]


@pytest.mark.parametrize("trials", [200, 1000, 3])  # long counts; wide intervals
def test_tables_fit_80_columns_with_every_header_whole(trials: int) -> None:
    lines = render(False, worst_cells(trials), trials)
    text = "\n".join(lines)
    assert max(len(line) for line in lines) <= 80, text
    split = cli.ABLATION_COMPACT_ROWS
    assert headers(lines) == [
        ["scenario", "in paper", *METHODS],
        *[["fix switched off", *ev.ROWS[k : k + split]] for k in range(0, len(ev.ROWS), split)],
    ]
    labels = [line.split("│")[0].strip() for line in lines if "│" in line]
    fixes = ["none (robust)", *[ev.ablation_name(a) for a in ev.ABLATIONS]]
    tables = -(-len(ev.ROWS) // split)
    assert [name for name in labels if name] == [*ev.ROWS, *fixes * tables]
    assert re.search(r"coll \d+ · ×1\.23", text) and f"{trials - 1} of {trials} runs" in text
    assert "steps 1.00×" in text
    assert "…" not in text


def test_wide_prints_the_full_tables_unwrapped() -> None:
    lines = render(True, worst_cells(200), 200)
    fixes = [ev.ablation_name(a) for a in ev.ABLATIONS]
    assert headers(lines) == [
        ["scenario", "paper trad.", "paper impr.", *METHODS],
        ["scenario", "robust", *fixes],
    ]
    text = "\n".join(lines)
    assert all(title in text for title in ev.ROW_TITLES.values()) and "…" not in text
    assert max(len(line) for line in lines) > 80  # wider than the console: not squeezed


def test_a_wide_terminal_gets_the_full_tables() -> None:
    full = render(True, worst_cells(200), 200, width=360)
    assert render(False, worst_cells(200), 200, width=360) == full
    assert max(len(line) for line in full) <= 360


def test_the_command_fits_80_columns(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "80")
    argv = ["--trials", "2", "--workers", "1", "--rows", "type2", "--methods", "robust"]
    code, out, _, _ = run(capsys, "evaluate", *argv, "--ablation")
    assert code == 0
    lines = out.splitlines()
    assert max(len(line) for line in lines) <= 80, out
    assert all(ev.ablation_name(a) in out for a in ev.ABLATIONS) and "…" not in out
