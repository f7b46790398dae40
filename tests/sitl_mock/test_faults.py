"""Every fault knob (:mod:`sitl_mock.faults`), through the Python API, seen by a client."""

from __future__ import annotations

import asyncio
from collections import Counter

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.offboard import OffboardAsync, OffboardError, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Mode
from sitl_mock.faults import VehicleFaults
from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.testing import MockFleet
from sitl_mock.vehicle import VehicleConfig
from tests.sitl_mock.mock_helpers import LAND_MODE, Client, mavsdk_fleet, raw_takeoff, until

pytestmark = pytest.mark.timeout(40)
GPS = mavlink.MAV_SYS_STATUS_SENSOR_GPS


def test_link_loss_window(mock_fleet: FleetFactory, raw_client: Client) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    c.connect()
    t = fleet.time
    fleet.inject(1, link_loss=(t + 0.3, t + 1.8))  # 0.5 s of slack for a busy machine
    assert c.poll(0.3), "link up before the window"
    c.poll(0.05)
    c.command(1, 400, 1.0, expect_ack=False)  # lost on the way in
    assert c.poll(0.9) == [], "nothing gets through inside the window"
    assert not fleet.state(1).armed
    c.wait_for("GLOBAL_POSITION_INT", timeout=2.0)  # back after the window
    assert fleet.time >= t + 1.8
    s = fleet.stats(1)
    assert s.rx_fault_dropped >= 1 and s.tx_fault_dropped >= 5


def test_drop_probability(mock_fleet: FleetFactory, raw_client: Client) -> None:
    fleet = mock_fleet(1, faults={1: VehicleFaults(drop_probability=0.5, seed=3)})
    c = raw_client(fleet.base_port)
    s0 = fleet.stats(1)  # what was sent before the client listened is lost anyway
    got = c.poll(3.0)
    s1 = fleet.stats(1)
    tx = s1.tx_packets - s0.tx_packets
    lost = s1.tx_fault_dropped - s0.tx_fault_dropped
    assert tx + lost > 80
    assert 0.35 <= lost / (tx + lost) <= 0.65
    # a tick's worth of packets may fall either side of the two snapshots
    assert abs(len(got) - tx) <= 6, "what was not dropped arrived"


@pytest.mark.timeout(60)
async def test_deny_arming_reject_offboard_never_healthy() -> None:
    faults = {
        1: VehicleFaults(deny_arming=True),
        2: VehicleFaults(reject_offboard=True),
        3: VehicleFaults(never_healthy=True),
    }
    async with (
        MockFleet.start(3, config=VehicleConfig.fast(), faults=faults) as fleet,
        mavsdk_fleet(fleet) as (_, systems),
    ):
        tel = {s: TelemetryAsync(systems[s]) for s in systems}
        act = {s: ActionAsync(systems[s]) for s in systems}
        for s in (1, 2):
            await until(tel[s].subscribe_health(), lambda h: bool(h.is_armable), 10, "armable")

        with pytest.raises(ActionError):
            await act[1].arm()
        assert not fleet.state(1).armed

        await act[2].arm()
        await act[2].takeoff()
        await until(tel[2].subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10, "hold")
        off = OffboardAsync(systems[2])
        await off.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(0.6)
        with pytest.raises(OffboardError):
            await off.start()
        assert fleet.state(2).mode is Mode.HOLD

        await asyncio.sleep(0.3)  # long past ready_delay (0.2 s)
        health = await until(tel[3].subscribe_health(), lambda h: True, 3, "health")
        assert not health.is_armable and not health.is_gyrometer_calibration_ok
        assert not await tel[3].health_all_ok()
        with pytest.raises(ActionError):
            await act[3].arm()
        assert not fleet.state(3).armed


def test_gps_loss_descends_and_recovers(mock_fleet: FleetFactory, raw_client: Client) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast(MPC_LAND_SPEED=1.0))
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet, settle=False)
    t = fleet.time
    fleet.inject(1, gps_loss=(t, t + 2.2))
    mark = len(c.received)
    c.wait_for("HEARTBEAT", lambda m: m.custom_mode == LAND_MODE, 1.0, since=mark)
    c.stream(1, (0.0, 0.0, 0.0), rate=10, seconds=0.4)
    assert c.set_mode(1, 6) == mavlink.MAV_RESULT_ACCEPTED
    assert fleet.state(1).mode is Mode.LAND, "no offboard blind: acknowledged, not entered"
    st = c.wait_for("SYS_STATUS", lambda m: True, 1.5)
    assert st.onboard_control_sensors_present & GPS and not st.onboard_control_sensors_health & GPS
    got = Counter(m.get_type() for m in c.poll(0.5))
    assert got["GLOBAL_POSITION_INT"] == 0 and got["LOCAL_POSITION_NED"] == 0
    assert got["ATTITUDE"] > 0, "the rest still streams"
    assert "Failsafe activated\t" in fleet.state(1).statustexts
    fleet.wait_for(lambda f: f.state(1).gps_ok, 3.0, "GPS back")
    c.wait_for("GLOBAL_POSITION_INT", timeout=1.0)


def test_battery_low_warns_and_critical_lands(mock_fleet: FleetFactory, raw_client: Client) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast(COM_LOW_BAT_ACT=2))
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet, settle=False)
    mark = len(c.received)
    fleet.inject(1, battery="low")
    c.wait_for("STATUSTEXT", lambda m: m.text == "Low battery level\t", 1.0, since=mark)
    mark = len(c.received)
    assert c.command(1, 512, mavlink.MAVLINK_MSG_ID_BATTERY_STATUS) == 0  # REQUEST_MESSAGE
    bs = c.wait_for("BATTERY_STATUS", lambda m: m.battery_remaining == 12, 1.0, since=mark)
    assert bs.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_LOW
    assert fleet.state(1).mode is Mode.HOLD, "low is a warning only"
    mark = len(c.received)
    fleet.inject(1, battery="critical")
    c.wait_for("HEARTBEAT", lambda m: m.custom_mode == LAND_MODE, 1.0, since=mark)
    fleet.wait_for(lambda f: not f.state(1).armed, 5.0, "landed and disarmed")
    mark = len(c.received)
    assert c.command(1, 400, 1.0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    c.poll(0.1)
    assert "Preflight Fail: Low battery" in c.texts(mark)
