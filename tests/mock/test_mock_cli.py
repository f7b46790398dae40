"""``python -m sitl_mock`` as a subprocess: ready line, faults from flags, clean stop, summary."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mock_helpers import RawClient, mavsdk_fleet, raw_client, until
from pymavlink import mavutil

from sitl_mock.testing import MockFleetError, MockFleetProcess, free_base_port

__all__ = ["raw_client"]

Client = Callable[[int], RawClient]
pytestmark = pytest.mark.timeout(40)


def test_subprocess_fleet_with_fault_flags(tmp_path: Path, raw_client: Client) -> None:
    tlog = tmp_path / "cli.tlog"
    with MockFleetProcess.start(
        2,
        fast=True,
        tlog=tlog,
        args=["--deny-arming", "2", "--param", "MIS_TAKEOFF_ALT=3.5", "--link-loss", "1:100:200"],
    ) as proc:
        assert proc.ready_line.startswith("sitl_mock ready: 2 vehicles")
        c1, c2 = raw_client(proc.base_port), raw_client(proc.base_port + 1)
        c1.connect()
        c2.connect()
        c1.send(c1.mav.param_request_read_encode(1, 1, b"MIS_TAKEOFF_ALT", -1))
        pv = c1.wait_for("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        assert pv.param_value == pytest.approx(3.5)
        assert c1.command(1, 400, 1.0) == 0
        assert c2.command(2, 400, 1.0) == 1, "--deny-arming 2: TEMPORARILY_REJECTED"
        summary = proc.stop()
    assert proc.proc.returncode == 0
    assert json.loads("\n".join(proc.stdout_lines[1:])) == summary, "printed = written"
    assert [v["system_id"] for v in summary["vehicles"]] == [1, 2]
    assert summary["vehicles"][0]["armed"] is True and summary["vehicles"][1]["armed"] is False
    for key in ("flight_time_s", "distance_m", "collisions", "dropped_packets"):
        assert key in summary["vehicles"][0]
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    try:
        assert log.recv_match(type="HEARTBEAT") is not None
    finally:
        log.close()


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
def test_bad_arguments_are_one_line_errors(args: list[str], message: str) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "sitl_mock", "--base-port", "29000", *args],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert r.returncode == 1
    assert message in r.stderr and r.stderr.count("\n") == 1, r.stderr


def test_subprocess_start_failure_raises_with_the_reason() -> None:
    with pytest.raises(MockFleetError, match="no vehicle with system id 9"):
        MockFleetProcess.start(2, args=["--deny-arming", "9"], timeout=10)


@pytest.mark.timeout(40)
async def test_mavsdk_flies_the_subprocess_fleet() -> None:
    """The launcher's path: MAVSDK against ``python -m sitl_mock`` in its own process."""
    with MockFleetProcess.start(2, fast=True) as proc:
        async with mavsdk_fleet(proc) as (_, systems):
            tel, act = TelemetryAsync(systems[2]), ActionAsync(systems[2])
            await until(tel.subscribe_health(), lambda h: bool(h.is_armable), 10, "armable")
            await act.arm()
            await until(tel.subscribe_armed(), bool, 5, "armed")
            await act.disarm()
            await until(tel.subscribe_armed(), lambda a: not a, 5, "disarmed")
        summary = proc.stop()
    assert summary["vehicles"][1]["link"]["rx_packets"] >= 3  # heartbeats, arm, disarm
    assert summary["vehicles"][1]["armed"] is False
    assert summary["errors"] == []
