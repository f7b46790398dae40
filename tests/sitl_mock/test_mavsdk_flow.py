"""Real MAVSDK 4, connected as a ground station, flies the PX4 flavour through the whole
offboard flow over loopback UDP, 6 vehicles in one ``Mavsdk``.

connect -> health all ok and armable -> arm (PX4's STATUSTEXT reaches the ground station) ->
takeoff to MIS_TAKEOFF_ALT (AUTO.LOITER NAV_MC_ALT_RAD below, then the height) -> offboard
velocity NED for a measured displacement -> offboard stop -> HOLD -> land -> landed ->
auto-disarm -> the mode back to the one before the landing.
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest
from mavsdk.asyncio import System
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync

from sitl_mock.autopilot import Mode
from sitl_mock.testing import MockFleet
from sitl_mock.vehicle import VehicleConfig
from tests.sitl_mock.mock_helpers import mavsdk_fleet, until

#: Seconds of offboard flight over which the displacement is measured.
MEASURE_S = 1.5
#: Telemetry-based tolerance: each of the two samples can be up to one scheduling hiccup of a
#: loaded 2-core machine (≤ 75 ms) older than its receive time, plus 5 cm of rounding.
TELEMETRY_LAG_S = 0.15
TELEMETRY_ROUND_M = 0.05
#: Truth-based tolerance: after 0.8 s of settling (4 time constants of the fast airframe) the
#: velocity error is below e^-4 < 2 %; positions and times come from the same simulation step.
TRUTH_REL = 0.02


async def fly_flow(fleet: MockFleet, sid: int, system: System, v: tuple[float, float]) -> None:
    tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
    await tel.set_rate_landed_state(5.0)  # as the controller does (MAVSDK's own is 1 Hz)
    await until(
        tel.subscribe_health(),
        lambda h: bool(
            h.is_gyrometer_calibration_ok
            and h.is_accelerometer_calibration_ok
            and h.is_magnetometer_calibration_ok
            and h.is_local_position_ok
            and h.is_global_position_ok
            and h.is_home_position_ok
            and h.is_armable
        ),
        10,
        f"vehicle {sid} healthy and armable",
    )
    assert await tel.health_all_ok()
    alt = await act.get_takeoff_altitude()
    assert alt == pytest.approx(fleet.state(sid).params["MIS_TAKEOFF_ALT"])

    armed_text = asyncio.Event()

    async def listen() -> None:
        async for t in tel.subscribe_status_text():
            if t.text == "Armed by external command\t":
                armed_text.set()

    listener = asyncio.create_task(listen())
    await asyncio.sleep(0.1)
    assert fleet.fleet.link(sid).telemetry.gcs_heard, "MAVSDK's HEARTBEAT is a ground station's"
    await act.arm()
    await until(tel.subscribe_armed(), bool, 5, f"vehicle {sid} armed")
    async with asyncio.timeout(3):
        await armed_text.wait()  # PX4's STATUSTEXT reaches a ground station
    listener.cancel()
    await act.takeoff()
    await until(tel.subscribe_in_air(), bool, 5, f"vehicle {sid} in air")
    await until(
        tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 15, f"{sid} takeoff done"
    )
    pos = await until(tel.subscribe_position(), lambda p: True, 3, "position")
    assert alt - 0.8 <= pos.relative_altitude_m < alt, "LOITER within NAV_MC_ALT_RAD"
    await until(
        tel.subscribe_position(),
        lambda p: abs(p.relative_altitude_m - alt) < 0.1,
        3,
        f"{sid} at the take-off height",
    )

    vn, ve = v
    await off.set_velocity_ned(VelocityNedYaw(vn, ve, 0.0, 0.0))
    await asyncio.sleep(0.4)  # PX4 wants the stream flowing (above 2 Hz) before the switch
    await off.start()
    await until(
        tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD, 5, f"{sid} offboard"
    )
    await asyncio.sleep(0.8)  # settle: 4 time constants

    s0 = fleet.state(sid)
    p0 = await until(tel.subscribe_position_velocity_ned(), lambda p: True, 2, "sample")
    t0 = time.monotonic()
    await asyncio.sleep(MEASURE_S)
    p1 = await until(tel.subscribe_position_velocity_ned(), lambda p: True, 2, "sample")
    t1 = time.monotonic()
    s1 = fleet.state(sid)

    speed = math.hypot(vn, ve)
    dt = t1 - t0
    dn = p1.position.north_m - p0.position.north_m
    de = p1.position.east_m - p0.position.east_m
    tol = speed * TELEMETRY_LAG_S + TELEMETRY_ROUND_M
    assert abs(dn - vn * dt) <= tol, (dn, vn * dt, tol)
    assert abs(de - ve * dt) <= tol, (de, ve * dt, tol)
    assert abs(p1.position.down_m - p0.position.down_m) <= TELEMETRY_ROUND_M + 0.05

    tdt = s1.time - s0.time
    tn = s1.position_ned[0] - s0.position_ned[0]
    te = s1.position_ned[1] - s0.position_ned[1]
    assert tn == pytest.approx(vn * tdt, rel=TRUTH_REL, abs=0.02)
    assert te == pytest.approx(ve * tdt, rel=TRUTH_REL, abs=0.02)

    await off.stop()
    await until(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 5, f"{sid} hold")
    await asyncio.sleep(0.8)
    h0 = fleet.state(sid).position_ned
    await asyncio.sleep(0.3)
    h1 = fleet.state(sid).position_ned
    assert math.dist(h0, h1) < 0.06, "HOLD keeps the vehicle in place"

    await act.land()
    await until(
        tel.subscribe_landed_state(),
        lambda s: s == LandedState.ON_GROUND,
        15,
        f"vehicle {sid} landed",
    )
    await until(tel.subscribe_armed(), lambda a: not a, 5, f"vehicle {sid} auto-disarmed")
    st = fleet.state(sid)
    assert not st.armed and not st.in_air
    assert st.mode is Mode.HOLD and st.autopilot_mode == "AUTO.LOITER", "back from LAND"
    assert st.position_ned[2] == pytest.approx(0.0, abs=0.02)


@pytest.mark.timeout(90)
async def test_six_vehicles_one_mavsdk() -> None:
    async with (
        MockFleet.start(6, config=VehicleConfig.fast()) as fleet,
        mavsdk_fleet(fleet) as (_, systems),
    ):
        assert sorted(systems) == [1, 2, 3, 4, 5, 6]
        homes = {fleet.state(s).home for s in systems}
        assert len(homes) == 6, "each vehicle has its own geodetic home"
        await TelemetryAsync(systems[1]).set_rate_position(20.0)  # SET_MESSAGE_INTERVAL, acked
        assert fleet.fleet.link(1).telemetry.intervals[33] == pytest.approx(0.05)
        # all fly north-east-ish at different speeds; the 5 m home spacing keeps them apart
        await asyncio.gather(
            *(fly_flow(fleet, sid, systems[sid], (0.5 + 0.2 * sid, 0.3)) for sid in sorted(systems))
        )
    summary = fleet.summary
    assert summary is not None
    assert summary["collisions"] == 0 and summary["errors"] == []
    assert all(v["armed"] is False for v in summary["vehicles"])
    one = summary["vehicles"][0]
    assert one["flight_time_s"] > 3.0 and one["distance_m"] > 0.7 * MEASURE_S
    assert one["dropped_packets"] == 0
