"""``apf-mav sweep`` on real Dask clusters, every process on 127.0.0.1 without a dashboard:
the local cluster, a ``dask scheduler`` with two ``dask worker`` processes and the jobs run
in-process give the same table; a worker SIGKILLed mid-sweep loses no cell; Ctrl-C then
``--resume`` completes the same table; bad input is one line."""

from __future__ import annotations

import importlib.util
import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from apf_mav.cli import main
from apf_mav.sim import evaluate as ev
from apf_mav.sim import sweep as sw

DASK = str(Path(sys.executable).parent / "dask")
#: Where the scheduler's and workers' HTTP servers listen: they start even with
#: --no-dashboard, and on every interface unless told.
LOOPBACK_ANY = "127.0.0.1:0"

#: Six-drone trials (~0.3 s each), one per job: a sweep that lasts long enough to be hit.
SLOW_SPEC = """\
rows: [formation]
trials: 5
chunk: 1
seed: 2
methods: [robust]
grid:
  planner.k_obs: [10.0, 20.0]
"""

FAST_SPEC = """\
rows: [type1, type2]
trials: 4
chunk: 2
methods: [traditional, robust]
grid:
  planner.k_obs: [10.0, 20.0]
"""


def stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


def sweep(*args: str, cwd: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "apf_mav", "sweep", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def finish(p: subprocess.Popen[bytes], timeout: float = 120) -> tuple[int, str, str]:
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        pytest.fail(f"sweep did not finish in {timeout} s: {err.decode()[-2000:]}")
    return p.returncode, out.decode(), err.decode()


def cells(out: Path) -> list[dict[str, Any]]:
    rows = sw.read_cells(out)
    return sorted(rows, key=lambda r: r["cell"])


def reference(spec_path: Path) -> list[dict[str, Any]]:
    """The table computed job by job in this process."""
    spec = sw.load_spec(spec_path)
    trials: dict[str, list[ev.Trial]] = {}
    for job in spec.jobs():
        trials.setdefault(job.cell, []).extend(sw.run_job(job))
    flat = [
        {k: json.dumps(v) if isinstance(v, list) else v for k, v in r.items()}
        for r in sw.cell_rows(spec, trials)
    ]
    return sorted(flat, key=lambda r: r["cell"])


def wait_for(what: str, check: Any, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            pytest.fail(f"{what} not within {timeout} s")
        time.sleep(0.05)


def listening(procs: list[subprocess.Popen[bytes]]) -> list[str]:
    """The addresses ``procs`` listen on (TCP, from ``ss``)."""
    try:
        table = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, timeout=10)
    except FileNotFoundError:
        pytest.skip("no ss to list the listening sockets")
    pids = {f"pid={p.pid}," for p in procs}
    return [line.split()[3] for line in table.stdout.splitlines() if any(p in line for p in pids)]


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """A ``dask scheduler`` and two ``dask worker`` processes (no nanny: a kill is a lost
    worker) on 127.0.0.1; the address and the workers. All stopped, whatever happens."""
    file = tmp_path / "scheduler.json"
    procs: list[subprocess.Popen[bytes]] = []
    logs = [tmp_path / f"worker{i}.log" for i in range(2)]
    try:
        procs.append(subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--dashboard-address", LOOPBACK_ANY, "--scheduler-file", str(file)],
            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        ))  # fmt: skip
        wait_for("the scheduler file", file.exists)
        wait_for("the scheduler address", lambda: "address" in file.read_text())
        address = json.loads(file.read_text())["address"]
        for log in logs:
            with log.open("wb") as stderr:  # the worker has its own copy
                procs.append(subprocess.Popen(
                    [DASK, "worker", "--scheduler-file", str(file), "--nthreads", "1",
                     "--nworkers", "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1",
                     "--dashboard-address", LOOPBACK_ANY],
                    cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=stderr,
                ))  # fmt: skip
        for log in logs:
            wait_for("a worker registered", lambda log=log: "Registered to" in log.read_text())
        assert address.startswith("tcp://127.0.0.1:")
        assert listening(procs) and all(a.startswith("127.0.0.1:") for a in listening(procs))
        yield address, procs[1:]
    finally:
        stop(procs)


@pytest.mark.timeout(240)
def test_local_cluster_real_cluster_and_in_process_give_one_table(
    tmp_path: Path, cluster: tuple[str, list[subprocess.Popen[bytes]]]
) -> None:
    address, _ = cluster
    spec = tmp_path / "fast.yaml"
    spec.write_text(FAST_SPEC)
    code, out, err = finish(sweep(str(spec), "--out", "local", "--workers", "2", cwd=tmp_path))
    assert code == 0, err
    assert "Top configurations" in out
    code, _, err = finish(sweep(str(spec), "--out", "remote", "--scheduler", address,
                                cwd=tmp_path))  # fmt: skip
    assert code == 0, err
    local, remote = cells(tmp_path / "local"), cells(tmp_path / "remote")
    assert len(local) == 8
    assert local == remote == reference(spec)
    # the parts: one per job
    assert len(list((tmp_path / "local" / "trials").glob("*.parquet"))) == 16


@pytest.mark.slow  # ~45 s with its cluster: in CI's slow stage
@pytest.mark.timeout(240)
def test_a_worker_killed_mid_sweep_loses_no_cell(
    tmp_path: Path, cluster: tuple[str, list[subprocess.Popen[bytes]]]
) -> None:
    address, workers = cluster
    spec = tmp_path / "slow.yaml"
    spec.write_text(SLOW_SPEC)
    parts = tmp_path / "out" / "trials"
    p = sweep(str(spec), "--out", "out", "--scheduler", address, cwd=tmp_path)
    try:
        wait_for("a first job", lambda: parts.exists() and any(parts.glob("*.parquet")))
        assert len(list(parts.glob("*.parquet"))) < 10  # the sweep was still running
        workers[0].send_signal(signal.SIGKILL)
        workers[0].wait(5)
        code, _, err = finish(p)
    finally:
        stop([p])
    assert code == 0, err
    assert len(list(parts.glob("*.parquet"))) == 10
    assert cells(tmp_path / "out") == reference(spec)


@pytest.mark.slow  # ~25 s: in CI's slow stage
@pytest.mark.timeout(240)
def test_ctrl_c_keeps_what_finished_and_resume_completes_the_same_table(tmp_path: Path) -> None:
    spec = tmp_path / "slow.yaml"
    spec.write_text(SLOW_SPEC)
    parts = tmp_path / "out" / "trials"
    p = sweep(str(spec), "--out", "out", "--workers", "1", cwd=tmp_path)
    try:
        wait_for("a first job", lambda: parts.exists() and any(parts.glob("*.parquet")))
        p.send_signal(signal.SIGINT)
        code, _, err = finish(p, timeout=30)
    finally:
        stop([p])
    assert code == 130, err
    assert "interrupted:" in err and "Traceback" not in err, err
    kept = {part: part.stat().st_mtime_ns for part in parts.glob("*.parquet")}
    assert 1 <= len(kept) < 10
    # without --resume, the directory is refused
    code, _, err = finish(sweep(str(spec), "--out", "out", cwd=tmp_path))
    assert code == 1 and "--resume" in err and len(err.strip().splitlines()) == 1, err
    code, _, err = finish(sweep(str(spec), "--out", "out", "--resume", "--workers", "1",
                                "--plot", "p.png", cwd=tmp_path))  # fmt: skip
    assert code == 0, err
    assert len(list(parts.glob("*.parquet"))) == 10
    assert all(part.stat().st_mtime_ns == t for part, t in kept.items())  # not run again
    assert cells(tmp_path / "out") == reference(spec)
    assert (tmp_path / "p.png").stat().st_size > 1000


# --- refused in one line, before any work ------------------------------------------------


def test_a_bad_spec_is_one_line_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "bad.yaml"
    spec.write_text("rows: [type1]\ntrials: 2\ngrid:\n  planner.k_obs: [1.0, x]\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err
    assert f"{spec}:4: grid.planner.k_obs: must be a number" in err, err
    assert not (tmp_path / "o").exists()


def test_bad_arguments_are_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "s.yaml"
    spec.write_text(FAST_SPEC)
    assert main(["sweep", str(spec), "--plot", "x.foo"]) == 2
    assert main(["sweep", str(spec), "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"]) == 2
    if importlib.util.find_spec("bokeh") is None:
        assert main(["sweep", str(spec), "--dashboard"]) == 2
    assert all(line.startswith("error: ") for line in capsys.readouterr().err.splitlines())


def test_without_the_extra_it_says_how_to_install_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = tmp_path / "s.yaml"
    spec.write_text(FAST_SPEC)
    for name in ("pyarrow", "pyarrow.parquet", "pyarrow.csv", "distributed"):
        monkeypatch.setitem(sys.modules, name, None)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"error: {sw.INSTALL_HINT}"


def test_plots_of_one_key_and_of_a_sample(tmp_path: Path) -> None:
    """--plot's line (one key) and scatter (a random sample over two), from cells made up
    here: the figure is written."""
    from apf_mav.cli import sweep as cli

    for body in ("grid:\n  planner.k_obs: [5.0, 10.0, 20.0]\n",
                 "sample:\n  count: 4\n  params:\n    planner.k_obs: {low: 1, high: 20}\n"
                 "    planner.rho_0: {low: 1, high: 5}\n"):  # fmt: skip
        path = tmp_path / "s.yaml"
        path.write_text("rows: [type1]\ntrials: 4\nmethods: [robust]\n" + body)
        spec = sw.load_spec(path)
        rows = [
            {**dict(params), "params": json.dumps(dict(params)), "row": "type1",
             "method": "robust", "rate": i / 4, "ci_low": 0.0, "ci_high": 1.0,
             "default": False, "successes": i, "trials": 4, "contacts": 0}
            for i, params in enumerate(spec.configs)
        ]  # fmt: skip
        out = tmp_path / f"{len(spec.keys)}.png"
        cli.plot(spec, rows, str(out))
        assert out.stat().st_size > 1000
        assert "configuration" in str(cli.top_table(spec, rows, 2).columns[1].header)
