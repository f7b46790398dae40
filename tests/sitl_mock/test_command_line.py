"""``python -m sitl_mock`` (:mod:`sitl_mock.__main__`): system ids from a mission, SIGTERM, the
summary printed and written; bad arguments as one-line errors."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_mock.__main__ import main
from sitl_mock.ports import free_base_port
from tests.sitl_mock.mock_helpers import Client

pytestmark = pytest.mark.timeout(40)


def test_mission_ids_and_sigterm(tmp_path: Path, raw_client: Client) -> None:
    mission = tmp_path / "m.yaml"
    mission.write_text(
        "version: 1\nvehicles:\n"
        "  - {id: a, role: leader, start: [0, 0, 5], system_id: 3}\n"
        "  - {id: b, role: follower, start: [4, 0, 5], home: [4, 2], system_id: 5}\n"
    )
    base = free_base_port(5)
    summary_file = tmp_path / "s.json"
    cmd = [sys.executable, "-m", "sitl_mock", "--mission", str(mission), "--base-port", str(base)]
    cmd += ["--summary", str(summary_file), "--ready-delay", "0.1"]
    clients = [raw_client(base + 2), raw_client(base + 4)]
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as p:
        assert p.stdout is not None
        line = p.stdout.readline()
        assert "system ids 3..5" in line
        assert clients[0].wait_for("HEARTBEAT").get_srcSystem() == 3
        assert clients[1].wait_for("HEARTBEAT").get_srcSystem() == 5
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=10)
    assert p.returncode == 0, err
    printed = json.loads(out)
    assert printed == json.loads(summary_file.read_text())
    assert [v["system_id"] for v in printed["vehicles"]] == [3, 5]
    assert printed["vehicles"][1]["position_enu"] == [4.0, 2.0, 0.0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--link-loss", "1:abc"], "bad fault spec"),
        (["--count", "2", "--deny-arming", "7"], "no vehicle with system id 7"),
        (["--mission", "/nonexistent.yaml"], "/nonexistent.yaml"),
        (["--param", "NOT_A_PARAM=1"], "NAME=VALUE"),
    ],
)
def test_bad_arguments_are_one_line_errors(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["--base-port", "29000", *args]) == 1
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
