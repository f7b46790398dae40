"""PX4's rules as a raw pymavlink ground station sees them over UDP."""

from __future__ import annotations

import math
import struct
import time
from collections import Counter
from collections.abc import Callable

import pytest
from mock_helpers import (
    LAND_MODE,
    OFFBOARD_MODE,
    RawClient,
    mock_fleet,
    raw_client,
    raw_takeoff,
)
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.testing import MockFleet
from sitl_mock.vehicle import Mode, VehicleConfig

__all__ = ["mock_fleet", "raw_client"]

Start = Callable[..., MockFleet]
Client = Callable[[int], RawClient]
pytestmark = pytest.mark.timeout(30)


def test_offboard_refused_without_stream_then_loss_failsafe(
    mock_fleet: Start, raw_client: Client
) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet)
    # the failsafe parameters through the parameter protocol (COM_OBL_RC_ACT is an int32,
    # sent bytewise as PX4 does)
    as_float = struct.unpack("<f", struct.pack("<i", 4))[0]
    c.send(c.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", as_float, mavlink.MAV_PARAM_TYPE_INT32))
    pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 4
    c.send(c.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 0.5, mavlink.MAV_PARAM_TYPE_REAL32))
    c.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T" and m.param_value == 0.5)

    assert c.set_mode(1, 6) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    c.stream(1, (0.0, 0.0, 0.0), rate=1.5, seconds=2.0)  # below 2 Hz
    assert c.set_mode(1, 6) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert fleet.state(1).mode is Mode.HOLD
    c.stream(1, (0.0, 0.0, 0.0), rate=10.0, seconds=0.5)
    t_stop = c.last_setpoint
    mark = len(c.received)
    assert c.set_mode(1, 6) == mavlink.MAV_RESULT_ACCEPTED
    c.wait_for("HEARTBEAT", lambda m: m.custom_mode == OFFBOARD_MODE, 1, since=mark)
    c.wait_for("HEARTBEAT", lambda m: m.custom_mode == LAND_MODE, 3)
    lag = time.monotonic() - t_stop
    # one 50 Hz tick of slack below; scheduling on a busy machine above
    assert 0.48 <= lag <= 1.0, f"LAND {lag:.2f} s after the last setpoint, COM_OF_LOSS_T 0.5"
    assert any("offboard setpoints lost" in t for t in fleet.state(1).statustexts)
    assert any(m.get_type() == "STATUSTEXT" and "offboard" in m.text for m in c.received)


def test_messages_for_other_systems_are_ignored(mock_fleet: Start, raw_client: Client) -> None:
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


def test_parameters_intervals_requests_and_state_change_heartbeat(
    mock_fleet: Start, raw_client: Client
) -> None:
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

    c.received.clear()
    c.poll(3.0)
    rates = Counter(m.get_type() for m in c.received)
    assert 2 <= rates["HEARTBEAT"] <= 4
    assert 26 <= rates["GLOBAL_POSITION_INT"] <= 34, rates
    assert 26 <= rates["LOCAL_POSITION_NED"] <= 34, rates
    assert rates["SYS_STATUS"] >= 2 and rates["EXTENDED_SYS_STATE"] >= 12
    for name in ("ATTITUDE", "ALTITUDE", "HOME_POSITION", "BATTERY_STATUS"):
        assert rates[name] >= 1, name

    gpi = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    lpn = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    assert c.command(1, 511, gpi, 20_000) == 0  # 50 Hz
    assert c.command(1, 511, lpn, 20_000) == 0
    assert c.command(1, 511, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1) == 0  # off
    c.received.clear()
    c.poll(2.0)
    rates = Counter(m.get_type() for m in c.received)
    assert rates["GLOBAL_POSITION_INT"] >= 96, rates  # 50 Hz for 2 s, minus edges
    assert rates["LOCAL_POSITION_NED"] >= 96, rates
    assert rates["ATTITUDE"] == 0
    assert c.command(1, 511, mavlink.MAVLINK_MSG_ID_ATTITUDE, 0) == 0  # back to default
    assert c.command(1, 511, 99999, 1000) == mavlink.MAV_RESULT_DENIED

    assert c.command(1, 512, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    (av,) = [m for m in c.received if m.get_type() == "AUTOPILOT_VERSION"]
    assert av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    c.received.clear()
    assert c.command(1, 512, mavlink.MAVLINK_MSG_ID_HOME_POSITION) == 0
    assert any(m.get_type() == "HOME_POSITION" for m in c.received)
    assert c.command(1, 512, 397) == mavlink.MAV_RESULT_UNSUPPORTED

    mark = len(c.received)
    assert c.command(1, 400, 1.0) == 0
    armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    # at once, not with the next 1 Hz heartbeat
    hb = c.wait_for("HEARTBEAT", lambda m: m.base_mode & armed, 0.3, since=mark)
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4


def test_resent_commands_are_idempotent(mock_fleet: Start, raw_client: Client) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet)
    alt = -fleet.state(1).params["MIS_TAKEOFF_ALT"]
    for _ in range(3):  # MAVSDK resends with confirmation 0: same answer, same effect
        assert c.command(1, 400, 1.0) == 0
        assert c.command(1, 176, 1.0, 4.0, 3.0) == 0
    assert fleet.state(1).mode is Mode.HOLD
    c.poll(1.0)
    assert fleet.state(1).position_ned[2] == pytest.approx(alt, abs=0.05)
    for _ in range(2):
        assert c.command(1, 21) == 0
    assert fleet.state(1).mode is Mode.LAND
    assert c.command(1, 400, 0.0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # in the air


def test_command_int_reposition_and_global_setpoints(mock_fleet: Start, raw_client: Client) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet)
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
