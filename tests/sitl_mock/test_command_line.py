"""``python -m sitl_mock`` (:mod:`sitl_mock.__main__`): system ids from a mission; SIGINT and
SIGTERM as exit codes 130 and 143 after a clean stop (tlog closed, no process left); the
summary as a short table on stdout and as JSON only in the ``--summary`` file; bad arguments
as one-line errors (bad mission files: tests/sitl_mock/test_mission_errors.py)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from sitl_mock.__main__ import main, summary_table
from sitl_mock.ports import free_base_port
from tests.sitl_mock.mock_helpers import Client

pytestmark = pytest.mark.timeout(40)

#: The table's column heads, split on blanks.
TABLE_HEADER = ["sysid", "autopilot", "mode", "armed", "landed", "contacts", "dist", "m", "battery"]


def _fleet(args: list[str]) -> subprocess.Popen[str]:
    """``python -m sitl_mock ARGS`` in its own session (its process group is then its own:
    whatever it leaves running is found by the group)."""
    cmd = [sys.executable, "-m", "sitl_mock", "--ready-delay", "0.1", *args]
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def _stop(p: subprocess.Popen[str], sig: signal.Signals) -> tuple[str, str]:
    """Wait for the ready line, send ``sig``, collect the output; no process may be left."""
    assert p.stdout is not None
    try:
        ready = p.stdout.readline()
        if ready.startswith("sitl_mock ready"):
            p.send_signal(sig)
        out, err = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert ready.startswith("sitl_mock ready"), ready + err
    with pytest.raises(ProcessLookupError):
        os.killpg(p.pid, 0)  # the whole process group is gone
    return ready + out, err


def _table(out: str) -> list[list[str]]:
    """stdout after the ready line: the headline, the table; never JSON."""
    lines = out.splitlines()[1:]
    assert lines and lines[0].startswith("sitl_mock stopped"), out
    assert "{" not in out and '"' not in out, "no JSON on stdout"
    assert all(len(line) <= 80 for line in lines), out
    assert lines[1].split() == TABLE_HEADER, lines[1]
    return [line.split() for line in lines[2:]]


def test_mission_ids_table_on_stdout_json_in_the_summary_file(
    tmp_path: Path, raw_client: Client
) -> None:
    """One table row per vehicle on stdout, no JSON there; the full JSON in --summary FILE."""
    mission = tmp_path / "m.yaml"
    mission.write_text(
        "version: 1\nvehicles:\n"
        "  - {id: a, role: leader, start: [0, 0, 5], system_id: 3}\n"
        "  - {id: b, role: follower, start: [4, 0, 5], home: [4, 2], system_id: 5}\n"
    )
    base = free_base_port(5)
    summary_file = tmp_path / "s.json"
    clients = [raw_client(base + 2), raw_client(base + 4)]
    p = _fleet(
        ["--mission", str(mission), "--base-port", str(base), "--summary", str(summary_file)]
    )
    assert clients[0].wait_for("HEARTBEAT").get_srcSystem() == 3
    assert clients[1].wait_for("HEARTBEAT").get_srcSystem() == 5
    out, err = _stop(p, signal.SIGTERM)
    assert "system ids 3..5" in out.splitlines()[0]
    rows = _table(out)
    assert [r[0] for r in rows] == ["3", "5"]
    assert rows[0][1:4] == ["px4", "AUTO.LOITER", "no"] and rows[0][4:6] == ["on", "ground"]
    written = json.loads(summary_file.read_text())
    assert [v["system_id"] for v in written["vehicles"]] == [3, 5]
    assert written["vehicles"][1]["position_enu"] == [4.0, 2.0, 0.0]
    assert written["vehicles"][0]["link"]["tx_packets"] > 0
    assert p.returncode == 143, err


def test_sigterm_exits_143_and_leaves_no_process() -> None:
    p = _fleet(["--count", "1", "--base-port", str(free_base_port(1))])
    out, err = _stop(p, signal.SIGTERM)  # and no process left in its group
    assert p.returncode == 143, err
    assert out.splitlines()[1].startswith("sitl_mock stopped (SIGTERM) after "), out


def test_sigint_exits_130_after_a_clean_stop(tmp_path: Path, raw_client: Client) -> None:
    """SIGINT: exit 130, the tlog complete and closed, the table on stdout, no JSON anywhere
    without --summary."""
    base = free_base_port(2)
    tlog = tmp_path / "fleet.tlog"
    client = raw_client(base + 1)
    flags = ["--count", "2", "--autopilot", "2=ardupilot", "--base-port", str(base)]
    p = _fleet([*flags, "--tlog", str(tlog)])
    client.connect()
    out, err = _stop(p, signal.SIGINT)
    assert p.returncode == 130, err
    assert "Traceback" not in err
    rows = _table(out)
    assert [r[:2] for r in rows] == [["1", "px4"], ["2", "ardupilot"]]
    assert out.splitlines()[1].startswith("sitl_mock stopped (SIGINT) after ")
    assert list(tmp_path.iterdir()) == [tlog], "no summary file without --summary"
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    try:
        heartbeats = 0
        while (m := log.recv_match(type="HEARTBEAT")) is not None:
            heartbeats += m.get_srcSystem() == 2
    finally:
        log.close()
    assert heartbeats >= 1, "the tlog was flushed and closed"


def test_summary_table_fits_80_columns() -> None:
    vehicle: dict[str, Any] = {
        "system_id": 255,
        "autopilot": "ardupilot",
        "autopilot_mode": "AUTO.PRECISION_LAND_LONG",
        "final_mode": "LAND",
        "armed": True,
        "landed_state": "ON_GROUND",
        "collisions": 12345,
        "distance_m": 98765.4321,
        "battery": 0.456,
    }
    summary = {"duration_s": 3600.04, "collisions": 12345, "errors": ["x"], "vehicles": [vehicle]}
    head, header, row = summary_table(summary, "SIGTERM")
    assert head == "sitl_mock stopped (SIGTERM) after 3600.0 s: 1 vehicle, 12345 contacts, 1 error"
    assert header.split() == TABLE_HEADER
    cells = ["255", "ardupilot", "AUTO.PRECISIO", "yes", "on", "ground", "12345", "98765.4", "46%"]
    assert row.split() == cells
    assert max(len(head), len(header), len(row)) <= 80


def test_autopilot_flag_for_all_or_per_vehicle() -> None:
    """``--autopilot NAME`` for every vehicle, ``SYSID=NAME`` for one; ``--param`` goes to the
    vehicles whose firmware has it."""
    from sitl_mock.__main__ import _configs, _parser

    a = _parser().parse_args(["--autopilot", "ardupilot", "--autopilot", "2=px4", "--fast"])
    a.param = ["FS_GCS_ENABLE=5", "MIS_TAKEOFF_ALT=8"]
    cfg = _configs(a, [1, 2, 3])
    assert [cfg[s].autopilot.name for s in (1, 2, 3)] == ["ardupilot", "px4", "ardupilot"]
    assert cfg[1].params["FS_GCS_ENABLE"] == 5 and "MIS_TAKEOFF_ALT" not in cfg[1].params
    assert cfg[2].params["MIS_TAKEOFF_ALT"] == 8 and "FS_GCS_ENABLE" not in cfg[2].params
    assert cfg[1].ready_delay == 0.2 and cfg[1].params["WPNAV_SPEED_UP"] == 500, "fast copter"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--link-loss", "1:abc"], "bad fault spec"),
        (["--count", "2", "--deny-arming", "7"], "no vehicle with system id 7"),
        (["--mission", "/nonexistent.yaml"], "/nonexistent.yaml"),
        (["--param", "NOT_A_PARAM=1"], "NAME=VALUE"),
        (["--param", "FS_GCS_ENABLE=5"], "NAME=VALUE"),  # an ArduCopter name, PX4 vehicles
        (["--autopilot", "betaflight"], "unknown autopilot"),
        (["--count", "2", "--autopilot", "3=ardupilot"], "no vehicle with system id 3"),
    ],
)
def test_bad_arguments_are_one_line_errors(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["--base-port", "29000", *args]) == 1
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
