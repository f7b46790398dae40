"""``apf-mav fly`` as a user runs it: a subprocess with its own mock fleet subprocess;
SIGINT / SIGTERM during the mission hold the fleet, run on_abort, flush the log, exit
130 / 143; CLI errors are one red line."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from itertools import pairwise
from pathlib import Path

import pytest

from apf_mav.cli.live import PROGRESS_PERIOD_S
from apf_mav.mission import Mission
from tests.flight.helpers import MissionFactory, read_flight
from tests.support.paths import ROOT


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "apf_mav.cli", "fly", *args]


@pytest.mark.timeout(90)
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_holds_then_on_abort_and_exits(
    sig: signal.Signals, code: int, short_mission: MissionFactory, tmp_path: Path
) -> None:
    path = short_mission(goal=[30.0, 20.0, 6.0])
    logs = tmp_path / "logs"
    proc = subprocess.Popen(
        _cli(str(path), "--mock", "--mock-fast", "--log", str(logs), "--no-live"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end:
            tlogs = list(logs.glob("*.tlog"))
            if tlogs and b"mission: to the goal" in tlogs[0].read_bytes():
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.2)
        else:
            pytest.fail("the mission never started")
        time.sleep(1.0)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == code, out + err
    name = "SIGINT" if code == 130 else "SIGTERM"
    said = [line for line in (out + err).splitlines() if "interrupted" in line]
    assert len(said) == 1, said  # one line, not the same words twice
    assert said[0].startswith(f"interrupted by {name}: landed "), said
    # stdout is a pipe: no live table, one progress line every PROGRESS_PERIOD_S instead
    progress = [line for line in out.splitlines() if re.match(r"\s*\d+\.\d s [a-z-]+: ", line)]
    assert len(progress) >= 2, out
    times = [float(line.split()[0]) for line in progress]
    assert all(b - a >= PROGRESS_PERIOD_S - 0.5 for a, b in pairwise(times)), times
    assert all("leader " in line and "f2 " in line for line in progress), progress
    tlog = next(logs.glob("*.tlog"))
    flight = read_flight(tlog, Mission.from_yaml(path))
    texts = [text for _, text in flight.events]
    assert any(t.startswith(f"abort: interrupted by {name}") for t in texts), texts
    assert "landed and disarmed" in texts  # on_abort: land, and the log has it all
    summary = json.loads(tlog.with_suffix(".mock.json").read_text())
    assert summary["collisions"] == 0
    for v in summary["vehicles"]:
        assert not v["armed"] and v["landed_state"] == "ON_GROUND", v


@pytest.mark.timeout(30)
def test_cli_error_is_one_red_line(short_mission: MissionFactory, tmp_path: Path) -> None:
    path = short_mission(vehicles=[
        {"id": "leader", "role": "leader", "start": [0, 0, 4], "home": [0, 0], "system_id": 1,
         "connection": "mock"},
        {"id": "f1", "role": "follower", "start": [-3, 0, 4], "home": [0.5, 0.5],
         "slot": {"offset": [-3, 0, 0]}, "system_id": 2, "connection": "mock"},
    ])  # fmt: skip
    proc = subprocess.run(
        _cli(str(path), "--mock", "--log", str(tmp_path), "--no-live"),
        capture_output=True, text=True, timeout=25, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "f1's home" in lines[0]
    bad = subprocess.run(
        _cli(str(path), "--connect", "nobody=udpin://127.0.0.1:1"),
        capture_output=True, text=True, timeout=25, cwd=ROOT,
    )  # fmt: skip
    assert bad.returncode == 1 and len(bad.stderr.strip().splitlines()) == 1
