"""The referee catches a scripted collision; pymavlink's own tools read the stream and tlog."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pymap3d
import pytest
from mock_helpers import RawClient, mock_fleet, raw_client, raw_takeoff
from pymavlink import mavutil

from sitl_mock.testing import MockFleet
from sitl_mock.vehicle import VehicleConfig

__all__ = ["mock_fleet", "raw_client"]

Start = Callable[..., MockFleet]
Client = Callable[[int], RawClient]

MISSION = """
version: 1
name: crash
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
vehicles:
  - {id: leader, role: leader, start: [0, 0, 5], home: [0, 0], system_id: 1}
  - {id: f1, role: follower, start: [-4, 0, 5], home: [-4, 0], system_id: 2}
obstacles:
  - {type: cylinder, center: [0, 8], radius: 2.0, height: 30.0}
  - {type: cone, center: [40, 40], radius: 5.0, height: 20.0}
planner: {vehicle_radius: 0.25}
"""


@pytest.mark.timeout(40)
def test_referee_catches_vehicle_flown_into_obstacle(
    tmp_path: Path, mock_fleet: Start, raw_client: Client
) -> None:
    path = tmp_path / "crash.yaml"
    path.write_text(MISSION)
    logs: list[str] = []
    fleet = mock_fleet(mission=path, config=VehicleConfig.fast(), log=logs.append)
    assert fleet.state(2).world_enu == pytest.approx((-4.0, 0.0, 0.0))
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet)
    c.stream(1, (0.0, 0.0, 0.0), rate=20, seconds=0.4)
    assert c.set_mode(1, 6) == 0
    mark = len(c.received)
    # north, straight at the cylinder whose surface is 6 m away
    end = time.monotonic() + 6.0
    while time.monotonic() < end and not fleet.contacts:
        c.stream(1, (3.0, 0.0, 0.0), rate=20, seconds=0.1)
    (contact,) = fleet.contacts
    assert contact.system_id == 1 and contact.other == "obstacle 0 (cylinder)"
    assert contact.distance < 0.25
    assert contact.position[1] == pytest.approx(6.0 - 0.25, abs=0.1)
    c.stream(1, (0.0, 0.0, 0.0), rate=20, seconds=0.3)
    c.wait_for("STATUSTEXT", lambda m: "REFEREE" in m.text, 1.0, since=mark)
    assert any("contact with obstacle 0" in line for line in logs)
    summary = fleet.stop()
    v1, v2 = summary["vehicles"]
    assert v1["collisions"] == 1 and v2["collisions"] == 0
    assert summary["collisions"] == 1


@pytest.mark.timeout(40)
def test_mavutil_reads_stream_and_tlog(tmp_path: Path, mock_fleet: Start) -> None:
    tlog = tmp_path / "mock.tlog"
    fleet = mock_fleet(1, config=VehicleConfig.fast(), tlog=tlog)
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{fleet.base_port}", source_system=245, dialect="common"
    )
    try:
        hb = conn.wait_heartbeat(timeout=5)
        assert hb is not None and hb.get_srcSystem() == 1
        assert hb.get_msgbuf()[0] == 0xFD, "MAVLink 2 on the wire"
        assert conn.flightmode == "LOITER", "pymavlink decodes PX4's AUTO/LOITER"
        pos = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=3)
        assert pos is not None and abs(pos.lat / 1e7 - 47.397742) < 1e-6
        conn.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
        pv = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert pv is not None and pv.param_value == pytest.approx(5.0)
        fleet.wait_ready()
        conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.result == 0
    finally:
        conn.close()
    summary = fleet.stop()
    link = summary["vehicles"][0]["link"]

    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    types: dict[str, int] = {}
    try:
        while (m := log.recv_match()) is not None:
            types[m.get_type()] = types.get(m.get_type(), 0) + 1
    finally:
        log.close()
    assert types.get("BAD_DATA", 0) == 0
    assert types["COMMAND_LONG"] == 1 and types["COMMAND_ACK"] == 1  # received and sent
    assert types["PARAM_REQUEST_READ"] == 1 and types["PARAM_VALUE"] == 1
    assert sum(types.values()) == link["tx_packets"] + link["rx_packets"]

    dump = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run(
        [sys.executable, str(dump), "--types", "HEARTBEAT,COMMAND_ACK", str(tlog)],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    ).stdout
    assert "HEARTBEAT" in out and "COMMAND_ACK" in out and "autopilot : 12" in out


@pytest.mark.timeout(30)
def test_global_position_maps_to_the_mission_frame(
    tmp_path: Path, mock_fleet: Start, raw_client: Client
) -> None:
    """What a controller computes from GLOBAL_POSITION_INT (pymap3d, mission origin) is the
    referee's truth, for every vehicle with its own home and its own local frame."""
    path = tmp_path / "m.yaml"
    path.write_text(MISSION)
    fleet = mock_fleet(mission=path, config=VehicleConfig.fast())
    c1, c2 = raw_client(fleet.base_port), raw_client(fleet.base_port + 1)
    raw_takeoff(c1, fleet)
    c2.connect()
    c1.poll(1.0)  # settle at the takeoff altitude: compare a still vehicle
    origin = (47.397742, 8.545594, 488.0)
    for sid, c in ((1, c1), (2, c2)):
        gpi = c.wait_for("GLOBAL_POSITION_INT", timeout=2.0)
        lpn = c.wait_for("LOCAL_POSITION_NED", timeout=2.0)
        truth = fleet.state(sid)
        e, n, u = pymap3d.geodetic2enu(gpi.lat * 1e-7, gpi.lon * 1e-7, gpi.alt * 1e-3, *origin)
        # 1e-7° of latitude is 1.1 cm; altitude is in mm
        assert (float(e), float(n), float(u)) == pytest.approx(truth.world_enu, abs=0.03)
        home = truth.home
        he, hn, hu = pymap3d.geodetic2enu(*home, *origin)
        assert (float(he) + lpn.y, float(hn) + lpn.x, float(hu) - lpn.z) == pytest.approx(
            truth.world_enu, abs=0.03
        ), "local NED is relative to the vehicle's own home"
    assert fleet.state(2).world_enu == pytest.approx((-4.0, 0.0, 0.0))
