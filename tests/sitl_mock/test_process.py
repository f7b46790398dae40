""":class:`sitl_mock.process.MockFleetProcess`: ``python -m sitl_mock`` launched on free ports,
faults from flags, the ready line, a clean stop and its summary, MAVSDK flying it."""

from __future__ import annotations

from pathlib import Path

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink import mavutil

from sitl_mock.ports import MockFleetError
from sitl_mock.process import MockFleetProcess
from tests.sitl_mock.mock_helpers import Client, mavsdk_fleet, until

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
    assert proc.proc.returncode == 130, "stopped by SIGINT"
    assert proc.stdout_lines[1].startswith("sitl_mock stopped (SIGINT)"), "the table, not JSON"
    assert [line.split()[0] for line in proc.stdout_lines[3:]] == ["1", "2"]
    assert [v["system_id"] for v in summary["vehicles"]] == [1, 2]
    assert summary["vehicles"][0]["armed"] is True and summary["vehicles"][1]["armed"] is False
    for key in ("flight_time_s", "distance_m", "collisions", "dropped_packets"):
        assert key in summary["vehicles"][0]
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    try:
        assert log.recv_match(type="HEARTBEAT") is not None
    finally:
        log.close()


def test_subprocess_fleet_of_both_autopilots(raw_client: Client) -> None:
    with MockFleetProcess.start(2, fast=True, autopilot={2: "ardupilot"}) as proc:
        assert proc.ready_line.endswith("autopilot ardupilot/px4")
        c1, c2 = raw_client(proc.base_port), raw_client(proc.base_port + 1)
        assert c1.wait_for("HEARTBEAT").autopilot == 12, "PX4"
        assert c2.wait_for("HEARTBEAT").autopilot == 3, "ARDUPILOTMEGA"
        proc.stop()
    with MockFleetProcess.start(1, fast=True, autopilot="ardupilot") as one:
        assert one.ready_line.endswith("autopilot ardupilot")


def test_subprocess_start_failure_raises_with_the_reason() -> None:
    with pytest.raises(MockFleetError, match="no vehicle with system id 9"):
        MockFleetProcess.start(2, args=["--deny-arming", "9"], timeout=10)


def test_two_step_launch_and_a_fleet_that_died(tmp_path: Path) -> None:
    mission = tmp_path / "m.yaml"
    mission.write_text("vehicles:\n  - {start: [0, 0, 5], system_id: 4}\n")
    fleet = MockFleetProcess.launch(mission=mission, args=["--ready-delay", "0.1"])
    try:
        assert fleet.system_ids == [4] and fleet.count == 1
        assert fleet.url(4) == f"udpin://127.0.0.1:{fleet.base_port + 3}"
        with pytest.raises(KeyError):
            fleet.url(1)
        fleet.wait_ready(20.0)
        assert fleet.ready_line.startswith("sitl_mock ready: 1 vehicles, system ids 4..4")
        fleet.proc.kill()  # dies without a summary
        fleet.proc.wait()
    finally:
        assert fleet.stop(missing_ok=True) is None
    with pytest.raises(MockFleetError, match="no exit summary"):
        fleet.stop()


def test_unreadable_mission_is_a_launch_error(tmp_path: Path) -> None:
    with pytest.raises(MockFleetError, match=r"nope\.yaml"):
        MockFleetProcess.launch(mission=tmp_path / "nope.yaml")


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
