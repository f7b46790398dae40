"""The link's dispatch (:mod:`sitl_mock.link`) as a raw pymavlink ground station sees it: what
is for whom, commands, setpoints, parameters, and what a failing handler is."""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.testing import MockFleet
from sitl_mock.vehicle import VehicleConfig
from tests.sitl_mock.mock_helpers import Client, raw_takeoff

pytestmark = pytest.mark.timeout(30)


def test_messages_for_other_systems_are_ignored(
    mock_fleet: FleetFactory, raw_client: Client
) -> None:
    fleet = mock_fleet(2, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)  # vehicle 1's port
    c.connect()
    c.poll(0.4)
    c.command(2, 400, 1.0, expect_ack=False)  # for vehicle 2, sent to vehicle 1
    c.send(c.mav.command_long_encode(1, 42, 400, 0, 1, 0, 0, 0, 0, 0, 0))  # other component
    got = c.poll(0.5)
    assert not [m for m in got if m.get_type() == "COMMAND_ACK"]
    assert not fleet.state(1).armed and not fleet.state(2).armed
    assert fleet.stats(1).rx_other_target == 2
    # broadcast (target 0) is accepted
    assert c.command(0, 400, 1.0) == mavlink.MAV_RESULT_ACCEPTED
    assert fleet.state(1).armed


def test_parameter_protocol(mock_fleet: FleetFactory, raw_client: Client) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    c.connect()
    c.send(c.mav.param_request_read_encode(1, 1, b"MIS_TAKEOFF_ALT", -1))
    pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    assert pv.param_value == pytest.approx(5.0) and pv.param_type == mavlink.MAV_PARAM_TYPE_REAL32
    c.send(c.mav.param_request_list_encode(1, 1))
    c.poll(0.3)
    names = {m.param_id for m in c.received if m.get_type() == "PARAM_VALUE"}
    assert {"COM_OF_LOSS_T", "COM_OBL_RC_ACT", "NAV_DLL_ACT", "GF_ACTION"} <= names
    assert len(names) == pv.param_count
    # an int32 parameter typed as a float: PX4 ignores it, unanswered; bytewise it is set
    c.send(c.mav.param_set_encode(1, 1, b"NAV_DLL_ACT", 1e12, mavlink.MAV_PARAM_TYPE_REAL32))
    c.send(c.mav.param_set_encode(1, 1, b"NO_SUCH_PARAM", 1.0, mavlink.MAV_PARAM_TYPE_REAL32))
    assert not [m for m in c.poll(0.2) if m.get_type() == "PARAM_VALUE"], "silence, as PX4"
    assert fleet.state(1).params["NAV_DLL_ACT"] == 0
    three = struct.unpack("<f", struct.pack("<i", 3))[0]
    c.send(c.mav.param_set_encode(1, 1, b"NAV_DLL_ACT", three, mavlink.MAV_PARAM_TYPE_INT32))
    pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "NAV_DLL_ACT")
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 3
    fleet.set_param(1, "NAV_DLL_ACT", 1e12)
    assert fleet.state(1).params["NAV_DLL_ACT"] == 2**31 - 1, "integers saturate to their type"


def test_command_int_reposition_and_global_setpoints(
    mock_fleet: FleetFactory, raw_client: Client
) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet, settle=False)
    home = fleet.state(1).home
    # DO_REPOSITION 6 m north of home at 8 m above it, as MAVSDK's goto_location sends it
    lat = home[0] + 6.0 / 111_200.0
    c.send(
        c.mav.command_int_encode(
            1,
            1,
            mavlink.MAV_FRAME_GLOBAL_INT,
            192,
            0,
            0,
            -1,
            0,
            0,
            math.nan,
            round(lat * 1e7),
            round(home[1] * 1e7),
            home[2] + 8.0,
        )
    )
    ack = c.wait_for("COMMAND_ACK", lambda m: m.command == 192)
    assert ack.result == 0
    fleet.wait_for(lambda f: f.state(1).position_ned[0] > 5.9, 8.0, "reposition")
    c.poll(0.5)
    n, e, d = fleet.state(1).position_ned
    assert n == pytest.approx(6.0, abs=0.2) and e == pytest.approx(0.0, abs=0.1)
    assert d == pytest.approx(-8.0, abs=0.1)
    assert c.command(1, 31000) == mavlink.MAV_RESULT_UNSUPPORTED


def test_handler_exception_is_a_mock_error_not_a_malformed_packet(
    raw_client: Client, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A handler that raises on a well-formed message is a bug of the mock: it lands in the
    fleet's errors (which the fixtures assert empty), and the link keeps answering."""

    def broken(*args: object) -> None:
        raise RuntimeError("a bug in a handler")

    with MockFleet.start(1, config=VehicleConfig.fast()) as fleet:
        c = raw_client(fleet.base_port)
        c.connect(gcs=False)
        monkeypatch.setattr(fleet.fleet.link(1).vehicle, "note_heartbeat", broken)
        c.heartbeat()
        fleet.wait_for(lambda f: bool(f.fleet.errors), 2.0, "the handler's error")
        assert c.command(1, 400, 0.0) == mavlink.MAV_RESULT_ACCEPTED, "still answering"
        hb = c.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, 8, 0, 0, 0).pack(c.mav)
        assert c.peer is not None
        c.sock.sendto(hb[:-1] + bytes([hb[-1] ^ 0xFF]), c.peer)  # its CRC broken
        fleet.wait_for(lambda f: f.stats(1).rx_malformed == 1, 2.0, "the bad frame counted")
    summary = fleet.summary
    assert summary is not None
    (error,) = summary["errors"]
    assert "HEARTBEAT handler" in error and "a bug in a handler" in error
    assert summary["vehicles"][0]["link"]["rx_malformed"] == 1, "only the bad frame"
