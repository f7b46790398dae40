"""``apf-mav fly MISSION --vehicle ID``: its one-line refusals, and a companion that hears
no peer (it does not take off: its vehicle stays on the ground, disarmed)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from apf_mav.cli import main
from sitl_mock.ports import free_base_port
from sitl_mock.process import MockFleetProcess
from tests.onboard.test_onboard_e2e import _short
from tests.support.paths import MISSIONS, ROOT

FORMATION = str(MISSIONS / "formation.yaml")


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["--vehicle", "f9", "--peers", "udpout://127.0.0.1:14601"],
         "--vehicle 'f9': no such vehicle in formation (ids: leader, f1, f2, f3, f4, f5)"),
        (["--vehicle", "f1", "--connect", "f1=udpin://127.0.0.1:14541"],
         "--vehicle: the peer bus needs --peers URL"),
        (["--peers", "udpout://127.0.0.1:14601"], "--peers: only with --vehicle"),
        (["--vehicle", "f1", "--peers", "udpout://127.0.0.1:14601"],
         "--vehicle f1: its connection is 'mock'"),
        (["--vehicle", "2", "--connect", "f1=udpin://127.0.0.1:14541", "--peers", "tcp://x:1"],
         "--peers 'tcp://x:1': expected udpin://, udpout:// or udpbcast://HOST:PORT"),
    ],
)  # fmt: skip
def test_refusals_are_one_red_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], line: str
) -> None:
    code = main(["fly", FORMATION, "--no-live", "--log", str(tmp_path), *argv])
    out, err = capsys.readouterr()
    assert code == 2  # a usage error
    assert line in err and "Traceback" not in err + out
    assert len(err.strip().splitlines()) == 1, err


@pytest.mark.timeout(120)
def test_a_companion_that_hears_no_peer_does_not_take_off(tmp_path: Path) -> None:
    path = _short(tmp_path, ready_timeout_s=6.0)
    base = free_base_port(2)
    with MockFleetProcess.start(mission=path, fast=True, new_session=True) as mock:
        proc = subprocess.run(
            [sys.executable, "-m", "apf_mav.cli", "fly", str(path), "--vehicle", "leader",
             "--connect", f"leader={mock.url(1)}", "--bus", f"udpin://127.0.0.1:{base}",
             "--peers", f"udpout://127.0.0.1:{base + 1}", "--no-live", "--log", str(tmp_path)],
            capture_output=True, text=True, cwd=ROOT, timeout=100,
        )  # fmt: skip
        summary = mock.stop()
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "vehicle f1: not ready within 6 s: no peer heard, no position" in proc.stderr
    leader = summary["vehicles"][0]
    assert not leader["armed"] and leader["landed_state"] == "ON_GROUND"
    assert leader["flight_time_s"] == 0.0
