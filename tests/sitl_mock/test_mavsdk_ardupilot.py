"""Real MAVSDK 4 flies the ArduCopter flavour as the controller will, over loopback UDP.

Vehicle 1: STANDBY -> GUIDED by COMMAND_LONG DO_SET_MODE (MavlinkDirect.send_command) -> the
PREARM bit in GUIDED -> arm -> take-off to the NAV_TAKEOFF height (stays GUIDED) -> offboard
velocity (GUIDED) for a measured displacement -> hold (BRAKE: it stops) -> land -> disarmed in
LAND. Vehicle 2, in the same MAVSDK: SYSID_MYGCS, FS_GCS_ENABLE 5 and FS_GCS_TIMEOUT set with
MAVSDK's parameter calls, up in GUIDED; then the controller dies (its heartbeat stops) and the
GCS failsafe lands it.
"""

from __future__ import annotations

import asyncio
import json
import math

import pytest
from mavsdk.asyncio import System
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import LandedState, TelemetryAsync
from mavsdk.plugins.mavlink_direct import MavlinkMessage
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Mode
from sitl_mock.testing import MockFleet
from tests.sitl_mock.mock_helpers import GCS_COMP, GCS_ID, mavsdk_fleet, until

GUIDED, BRAKE, LAND = 4, 17, 9
TAKEOFF_ALT = 3.0


async def command_long(system: System, target: int, command: int, *params: float) -> int:
    """COMMAND_LONG through MAVSDK's MavlinkDirect.send_command; the final MAV_RESULT."""
    p = list(params) + [0.0] * (7 - len(params))
    fields: dict[str, float] = {
        "target_system": target,
        "target_component": 1,
        "command": command,
        "confirmation": 0,
    }
    fields.update({f"param{k + 1}": float(p[k]) for k in range(7)})
    msg = MavlinkMessage(
        message_name="COMMAND_LONG",
        system_id=GCS_ID,
        component_id=GCS_COMP,
        target_system_id=target,
        target_component_id=1,
        fields_json=json.dumps(fields),
    )
    ack = await MavlinkDirectAsync(system).send_command(msg)
    return int(json.loads(ack.fields_json)["result"])


async def ready_in_guided(fleet: MockFleet, sid: int, system: System) -> TelemetryAsync:
    """Wait for STANDBY, switch to GUIDED, wait for the PREARM bit in GUIDED."""
    tel = TelemetryAsync(system)
    fleet.wait_for(
        lambda f: f.state(sid).system_status >= mavlink.MAV_STATE_STANDBY, 5.0, "STANDBY"
    )
    assert await command_long(system, sid, 176, 1, GUIDED) == mavlink.MAV_RESULT_ACCEPTED
    assert fleet.state(sid).custom_mode == GUIDED
    await until(tel.subscribe_health(), lambda h: bool(h.is_armable), 10, f"{sid} armable")
    assert fleet.state(sid).autopilot_mode == "GUIDED"
    assert await tel.health_all_ok(), "position health from EKF_STATUS_REPORT, as ArduPilot's"
    return tel


async def take_off(fleet: MockFleet, sid: int, system: System, tel: TelemetryAsync) -> None:
    act = ActionAsync(system)
    await tel.set_rate_landed_state(5.0)  # EXTENDED_SYS_STATE: ArduCopter sends it when asked
    await act.arm()
    assert fleet.state(sid).armed  # (its HEARTBEAT shows it only with the next 1 Hz one)
    await act.set_takeoff_altitude(TAKEOFF_ALT)
    await act.takeoff()
    await until(
        tel.subscribe_landed_state(), lambda s: s == LandedState.IN_AIR, 10, f"{sid} in air"
    )
    st = fleet.state(sid)
    assert st.autopilot_mode == "GUIDED", "ArduCopter stays GUIDED after the climb"
    assert -st.position_ned[2] == pytest.approx(TAKEOFF_ALT, abs=0.3)


@pytest.mark.timeout(60)
async def test_mavsdk_flies_arducopter_and_the_gcs_failsafe_lands_it() -> None:
    async with MockFleet.start(2, autopilot="ardupilot", fast=True) as fleet:
        async with mavsdk_fleet(fleet) as (_, systems):
            tels = await asyncio.gather(
                *(ready_in_guided(fleet, sid, systems[sid]) for sid in (1, 2))
            )
            prm = ParamAsync(systems[2])
            await prm.set_param_int("SYSID_MYGCS", GCS_ID)
            await prm.set_param_int("FS_GCS_ENABLE", 5)
            await prm.set_param_float("FS_GCS_TIMEOUT", 1.0)
            assert fleet.state(2).params["SYSID_MYGCS"] == GCS_ID
            await asyncio.gather(*(take_off(fleet, s, systems[s], tels[s - 1]) for s in (1, 2)))

            off = OffboardAsync(systems[1])
            await off.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
            await off.start()  # DO_SET_MODE GUIDED: no stream precondition on ArduCopter
            await asyncio.sleep(0.8)  # the dead time and 1 time constant: close to 1 m/s
            s0 = fleet.state(1)
            await asyncio.sleep(1.0)
            s1 = fleet.state(1)
            assert s1.mode is Mode.OFFBOARD and s1.autopilot_mode == "GUIDED"
            dn = s1.position_ned[0] - s0.position_ned[0]
            assert dn == pytest.approx(1.0 * (s1.time - s0.time), rel=0.1)
            assert s1.velocity_ned[0] == pytest.approx(1.0, abs=0.05)

            await ActionAsync(systems[1]).hold()  # DO_SET_MODE 17: BRAKE
            fleet.wait_for(lambda f: f.state(1).custom_mode == BRAKE, 2.0, "BRAKE")
            await asyncio.sleep(0.8)
            h0 = fleet.state(1).position_ned
            await asyncio.sleep(0.3)
            assert math.dist(h0, fleet.state(1).position_ned) < 0.05, "BRAKE stops and holds"

            await ActionAsync(systems[1]).land()
            fleet.wait_for(lambda f: not f.state(1).armed, 10.0, "1 landed and disarmed in LAND")
            st = fleet.state(1)
            assert st.custom_mode == LAND and not st.in_air
            assert "Disarming motors" in st.statustexts
        # the controller is gone: no more heartbeats from SYSID_MYGCS
        fleet.wait_for(lambda f: f.state(2).custom_mode == LAND, 4.0, "the GCS failsafe")
        st = fleet.state(2)
        assert "GCS Failsafe" in st.statustexts
        assert st.system_status == mavlink.MAV_STATE_CRITICAL
        fleet.wait_for(lambda f: not f.state(2).armed, 10.0, "2 landed by the failsafe")
    assert fleet.summary is not None and fleet.summary["errors"] == []
