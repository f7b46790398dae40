"""What a vehicle sends and when (:mod:`sitl_mock.telemetry`): the schedule in simulated time,
then the streams, SET_MESSAGE_INTERVAL and REQUEST_MESSAGE as a ground station sees them."""

from __future__ import annotations

from collections import Counter

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Result
from sitl_mock.faults import VehicleFaults
from sitl_mock.framing import Packer
from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.telemetry import DEFAULT_RATES_HZ, Telemetry
from sitl_mock.vehicle import Vehicle, VehicleConfig
from tests.sitl_mock.mock_helpers import Client
from tests.sitl_mock.vehicle_helpers import DT, HOME, arm

M = mavlink


def telemetry(v: Vehicle) -> Telemetry:
    return Telemetry(v, Packer(v.system_id).mav, VehicleFaults())


def count(tel: Telemetry, v: Vehicle, start: float, seconds: float, dt: float = DT) -> Counter[str]:
    """The stream messages due over ``seconds`` of ticks every ``dt`` from ``start`` (the fleet
    ticks at least twice as fast as its fastest stream)."""
    out: Counter[str] = Counter()
    for i in range(round(seconds / dt)):
        v.step(dt)
        out.update(m.get_type() for m in tel.due(start + i * dt))
    return out


def test_schedule_sends_each_stream_at_its_rate() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    tel = telemetry(v)
    got = count(tel, v, 0.0, 10.0)
    for msgid, hz in DEFAULT_RATES_HZ.items():
        name = M.mavlink_map[msgid].msgname
        assert got[name] == pytest.approx(10.0 * hz, abs=1), name
    assert tel.due(9.99) == [], "nothing due twice"


def test_set_message_interval_stops_changes_and_restores() -> None:
    v = Vehicle(1, HOME)
    tel = telemetry(v)
    gpi, att = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_ATTITUDE
    assert tel.set_message_interval(att, -1, 0.0) is Result.ACCEPTED
    assert tel.set_message_interval(gpi, 20_000, 0.0) is Result.ACCEPTED
    assert tel.set_message_interval(gpi + 1000, 20_000, 0.0) is Result.DENIED, "not a stream"
    assert tel.set_message_interval(gpi, float("nan"), 0.0) is Result.DENIED
    assert tel.message_interval_us(att) == -1 and tel.message_interval_us(gpi) == 20_000
    assert tel.max_rate() == pytest.approx(50.0)
    got = count(tel, v, 0.0, 2.0, dt=0.01)
    assert got["ATTITUDE"] == 0 and got["GLOBAL_POSITION_INT"] == pytest.approx(100, abs=1)
    assert tel.set_message_interval(att, 0, 2.0) is Result.ACCEPTED
    assert tel.set_message_interval(gpi, 1, 2.0) is Result.ACCEPTED
    assert tel.message_interval_us(att) == 100_000, "the default again"
    assert tel.max_rate() == pytest.approx(200.0), "capped"


def test_changes_are_sent_at_once_and_once() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    tel = telemetry(v)
    assert [m.get_type() for m in tel.changes()] == ["HEARTBEAT", "EXTENDED_SYS_STATE"]
    assert tel.changes() == []
    for _ in range(20):
        v.step(DT)
    assert arm(v) is Result.ACCEPTED
    (hb, text) = tel.changes()
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.custom_mode == v.custom_mode
    assert text.get_type() == "STATUSTEXT" and text.text == "Armed by external command"
    assert tel.changes() == [] and v.statustexts == []


@pytest.mark.timeout(30)
def test_stream_rates_intervals_requests_and_state_change_heartbeat(
    mock_fleet: FleetFactory, raw_client: Client
) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    c.connect()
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
