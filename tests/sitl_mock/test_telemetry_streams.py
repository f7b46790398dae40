"""What a vehicle sends and when (:mod:`sitl_mock.telemetry`): the schedule in simulated time
(each flavour's default streams), STATUSTEXT's chunks and who hears them, then the streams,
SET_MESSAGE_INTERVAL and REQUEST_MESSAGE as a ground station sees them."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock import px4
from sitl_mock.ardupilot import ArduCopter
from sitl_mock.autopilot import Result
from sitl_mock.faults import VehicleFaults
from sitl_mock.framing import Packer
from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.telemetry import Telemetry, statustext_chunks
from sitl_mock.vehicle import Vehicle, VehicleConfig
from tests.sitl_mock.mock_helpers import Client
from tests.sitl_mock.vehicle_helpers import DT, HOME, arm, copter, run, set_mode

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
    rates = px4.DEFAULT_RATES_HZ
    assert rates[M.MAVLINK_MSG_ID_SYS_STATUS] == 5.0 == rates[M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE]
    assert rates[M.MAVLINK_MSG_ID_ALTITUDE] == 10.0 and rates[M.MAVLINK_MSG_ID_HOME_POSITION] == 0.5
    for msgid, hz in rates.items():
        name = M.mavlink_map[msgid].msgname
        assert got[name] == pytest.approx(10.0 * hz, abs=1), name
    assert tel.due(9.99) == [], "nothing due twice"


def test_arducopter_streams_no_landed_state_and_no_home_unasked() -> None:
    v = copter()
    tel = telemetry(v)
    got = count(tel, v, 0.0, 5.0)
    assert got["GLOBAL_POSITION_INT"] == pytest.approx(50, abs=1)
    assert got["SYS_STATUS"] == pytest.approx(10, abs=1), "2 Hz"
    assert got["EXTENDED_SYS_STATE"] == 0 and got["HOME_POSITION"] == 0
    ess = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
    assert tel.set_message_interval(ess, 200_000, 5.0) is Result.ACCEPTED
    assert count(tel, v, 5.0, 2.0)["EXTENDED_SYS_STATE"] == pytest.approx(10, abs=1)
    assert tel.set_message_interval(ess, 0, 7.0) is Result.ACCEPTED
    assert tel.message_interval_us(ess) == -1, "its default: not streamed"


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
    tel.gcs_heard = True
    assert [m.get_type() for m in tel.changes()] == ["HEARTBEAT", "EXTENDED_SYS_STATE"]
    assert tel.changes() == []
    run(v, 0.4)
    assert [m.get_type() for m in tel.changes()] == ["HOME_POSITION"], "home is known"
    assert arm(v) is Result.ACCEPTED
    (hb, home, text) = tel.changes()
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.custom_mode == v.custom_mode
    assert home.get_type() == "HOME_POSITION", "home moved to where it armed"
    assert text.get_type() == "STATUSTEXT" and text.text == "Armed by external command\t"
    assert tel.changes() == [] and v.statustexts == []


def test_px4_statustext_needs_a_ground_station_arducopter_does_not() -> None:
    v = Vehicle(1, HOME, config=VehicleConfig.fast())
    tel = telemetry(v)
    tel.changes()
    v.say(6, "to nobody")
    assert tel.changes() == [] and v.statustexts == [], "dropped, not kept for later"
    assert v.history[-1] == "to nobody"
    c = copter()
    ctel = telemetry(c)
    ctel.changes()
    assert set_mode(c, 4) is Result.ACCEPTED
    (hb,) = ctel.changes()
    assert hb.custom_mode == 4, "a mode change: a HEARTBEAT at once"
    assert arm(c) is Result.ACCEPTED
    out = ctel.changes()
    assert [m.get_type() for m in out] == ["HOME_POSITION", "STATUSTEXT"], (
        "the arming shows only with the next 1 Hz heartbeat; its text goes to anyone"
    )


def test_statustext_chunks() -> None:
    assert statustext_chunks("short") == [b"short"]
    assert statustext_chunks("x" * 50) == [b"x" * 50]
    assert statustext_chunks("x" * 51) == [b"x" * 50, b"x"]
    assert statustext_chunks("x" * 100) == [b"x" * 50, b"x" * 50, b""], "closed by an empty one"
    tel = telemetry(Vehicle(1, HOME))
    one = tel.statustext(2, "y" * 60)
    two = tel.statustext(2, "y" * 60)
    assert [m.chunk_seq for m in one] == [0, 1] and one[0].id == one[1].id != two[0].id
    assert tel.statustext(2, "fits")[0].id == 0
    assert isinstance(ArduCopter.statustext_needs_gcs, bool)


@pytest.mark.timeout(30)
def test_stream_rates_intervals_requests_and_state_change_heartbeat(
    mock_fleet: FleetFactory, raw_client: Client
) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    c.connect()
    c.received.clear()
    c.poll(2.0)
    rates = Counter(m.get_type() for m in c.received)
    assert 1 <= rates["HEARTBEAT"] <= 3
    assert 17 <= rates["GLOBAL_POSITION_INT"] <= 23, rates
    assert 17 <= rates["LOCAL_POSITION_NED"] <= 23, rates
    assert 17 <= rates["ALTITUDE"] <= 23, rates
    assert 8 <= rates["SYS_STATUS"] <= 12 and rates["EXTENDED_SYS_STATE"] >= 8
    for name in ("ATTITUDE", "HOME_POSITION", "BATTERY_STATUS"):
        assert rates[name] >= 1, name

    gpi = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    lpn = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    assert c.command(1, 511, gpi, 20_000) == 0  # 50 Hz
    assert c.command(1, 511, lpn, 20_000) == 0
    assert c.command(1, 511, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1) == 0  # off
    c.received.clear()
    c.poll(1.0)
    rates = Counter(m.get_type() for m in c.received)
    assert rates["GLOBAL_POSITION_INT"] >= 47, rates  # 50 Hz for 1 s, minus edges
    assert rates["LOCAL_POSITION_NED"] >= 47, rates
    assert rates["ATTITUDE"] == 0
    assert c.command(1, 511, mavlink.MAVLINK_MSG_ID_ATTITUDE, 0) == 0  # back to default
    assert c.command(1, 511, 99999, 1000) == mavlink.MAV_RESULT_DENIED

    assert c.command(1, 512, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    (av,) = [m for m in c.received if m.get_type() == "AUTOPILOT_VERSION"]
    assert av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.flight_sw_version == (1 << 24) | (16 << 16) | 255, "PX4 v1.16.0"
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


@pytest.mark.timeout(30)
def test_a_stream_keeps_its_interval_on_the_fleet_tick(
    mock_fleet: FleetFactory, raw_client: Client
) -> None:
    """GLOBAL_POSITION_INT at 20 Hz on a fleet whose physics runs at 50 Hz: 50 ms apart, not
    the 40 / 60 ms of a 20 ms tick grid (which made a 20 Hz planner's positions up to 1.2
    periods old)."""
    fleet = mock_fleet(1, config=VehicleConfig.fast(), physics_hz=50.0)
    c = raw_client(fleet.base_port)
    c.connect()
    gpi = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    assert c.command(1, 511, gpi, 50_000) == 0
    c.poll(0.3)
    c.received.clear()
    c.poll(2.0)
    at = [m._received for m in c.received if m.get_type() == "GLOBAL_POSITION_INT"]
    gaps = np.diff(at)
    assert len(gaps) >= 35, len(gaps)
    assert np.percentile(gaps, 5) >= 0.044 and np.percentile(gaps, 95) <= 0.056, np.round(gaps, 3)
