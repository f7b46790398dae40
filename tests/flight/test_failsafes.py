"""Every failsafe of the flight, provoked with the mock's fault injection (or a second MAVLink
peer on the real link) during a short real flight; each test asserts what every vehicle
was doing at the end: holding, landing or landed — never still flying the mission."""

from __future__ import annotations

import asyncio
import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from apf_mav.errors import FlightError
from apf_mav.flight import Flight, FlightLimits, FlightResult, fly
from apf_mav.flight.mavsdk_link import MavsdkFleet
from apf_mav.mission import Mission, Origin
from apf_mav.planner import Commands, FleetState, PlannerState
from sitl_mock.testing import MockFleet
from sitl_mock.vehicle import Mode, VehicleConfig
from tests.flight.helpers import FleetFactory, MissionFactory
from tests.support.tlog import tlog_messages

SIDS = (1, 2, 3)
NAMES = {1: "leader", 2: "f1", 3: "f2"}


async def run(
    fleet: MockFleet,
    path: Path,
    tmp_path: Path,
    *,
    at_mission: Callable[[Flight], None] | None = None,
    after_s: float = 1.0,
    **kw: Any,
) -> FlightResult:
    """Fly ``path`` on ``fleet``; ``at_mission(flight)`` runs once, ``after_s`` into the
    mission phase, inside a tick."""
    mission = Mission.from_yaml(path)
    state: dict[str, float] = {}

    def on_tick(flight: Flight) -> None:
        if flight.phase != "mission" or at_mission is None or "done" in state:
            return
        state.setdefault("t0", time.monotonic())
        if time.monotonic() - state["t0"] >= after_s:
            state["done"] = 1.0
            at_mission(flight)

    urls = [fleet.url(v.system_id) for v in mission.vehicles]
    return await fly(mission, urls, log_dir=tmp_path / "logs", on_tick=on_tick, **kw)


def final(fleet: MockFleet) -> dict[int, tuple[Mode, bool, bool]]:
    out = {}
    for s in SIDS:
        st = fleet.state(s)
        out[s] = (st.mode, st.armed, st.in_air)
    return out


def assert_landed(fleet: MockFleet, sids: tuple[int, ...] = SIDS) -> None:
    for s in sids:
        st = fleet.state(s)
        assert not st.in_air and not st.armed, (s, st.mode, st.armed, st.in_air)


def assert_safe(fleet: MockFleet, within: float = 3.0) -> None:
    """Nobody flies the mission any more: each is landed, or in the air in HOLD or LAND, and
    those in the air stop (hover or descend, not cruise) within ``within`` seconds."""
    for s in SIDS:
        st = fleet.state(s)
        if st.in_air:
            assert st.mode in (Mode.HOLD, Mode.LAND), (s, st.mode)

    def stopped(f: MockFleet) -> bool:
        states = [f.state(s) for s in SIDS]
        return all(not st.in_air or math.hypot(*st.velocity_ned[:2]) < 0.5 for st in states)

    fleet.wait_for(stopped, within, "every vehicle in the air stopped")
    for s in SIDS:
        st = fleet.state(s)
        assert not st.in_air or st.mode in (Mode.HOLD, Mode.LAND), (s, st.mode)


# --- lost links, lost vehicles -------------------------------------------------------------
@pytest.mark.timeout(60)
async def test_link_timeout_rest_land_lost_one_fails_safe_itself(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission()
    fleet = fast_fleet(path)

    def cut(flight: Flight) -> None:
        fleet.inject(2, link_loss=(fleet.time, fleet.time + 30.0))

    result = await run(fleet, path, tmp_path, at_mission=cut)
    assert result.outcome == "aborted", result.detail
    assert "f1: link lost" in result.detail
    assert_landed(fleet, (1, 3))  # on_abort land
    # f1 heard nothing more: its own failsafe, set by preflight (COM_OBL_RC_ACT 4 = land)
    assert fleet.state(2).params["COM_OBL_RC_ACT"] == 4
    assert fleet.state(2).params["COM_OF_LOSS_T"] == pytest.approx(1.0)
    # PX4 says only "Failsafe activated", lands, disarms, and goes back to OFFBOARD
    fleet.wait_for(
        lambda f: "Failsafe activated\t" in f.state(2).statustexts and not f.state(2).in_air,
        10.0,
        "f1 lands by itself",
    )
    assert_safe(fleet)


@pytest.mark.timeout(60)
async def test_leader_lost_followers_hold_then_on_abort_hold(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission(on_abort="hold")
    fleet = fast_fleet(path)

    def cut(flight: Flight) -> None:
        fleet.inject(1, link_loss=(fleet.time, fleet.time + 30.0))

    result = await run(fleet, path, tmp_path, at_mission=cut)
    assert result.outcome == "aborted"
    assert "leader: link lost" in result.detail and "followers hold" in result.detail
    for s in (2, 3):
        st = fleet.state(s)
        assert st.in_air and st.mode is Mode.HOLD, (s, st.mode)
    assert fleet.state(1).params["COM_OBL_RC_ACT"] == 5  # hold
    fleet.wait_for(lambda f: f.state(1).mode is Mode.HOLD, 5.0, "leader holds by itself")
    assert_safe(fleet)


@pytest.mark.timeout(60)
async def test_vehicle_leaving_offboard_is_no_longer_commanded(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    """A pilot (a second ground station) switches f2 to POSCTL-less HOLD: f2 is counted as
    lost and left alone (it stays in the pilot's HOLD), the rest land."""
    path = short_mission()
    fleet = fast_fleet(path)
    pilot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = mavlink.MAVLink(None, srcSystem=250, srcComponent=190)

    def take_over(flight: Flight) -> None:
        hold = mav.command_long_encode(3, 1, 176, 0, 1.0, 4.0, 3.0, 0, 0, 0, 0)
        pilot.sendto(hold.pack(mav), fleet.vehicle(3).address)

    try:
        result = await run(fleet, path, tmp_path, at_mission=take_over)
    finally:
        pilot.close()
    assert result.outcome == "aborted"
    assert "f2: left OFFBOARD (now HOLD)" in result.detail
    assert_landed(fleet, (1, 2))
    st = fleet.state(3)
    assert st.in_air and st.mode is Mode.HOLD, "nobody overrode the pilot"
    assert_safe(fleet)


# --- vehicle health --------------------------------------------------------------------------
@pytest.mark.timeout(60)
async def test_gps_loss_aborts_and_lands(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission()
    fleet = fast_fleet(path)

    def lose_gps(flight: Flight) -> None:
        fleet.inject(2, gps_loss=(fleet.time, math.inf))

    result = await run(fleet, path, tmp_path, at_mission=lose_gps)
    assert result.outcome == "aborted"
    assert "f1" in result.detail
    # the flight's own GPS check, or PX4's failsafe (it names no cause outside its events)
    assert "GPS lost" in result.detail or "Failsafe activated" in result.detail, result.detail
    assert_landed(fleet, (1, 3))
    fleet.wait_for(lambda f: not f.state(2).in_air, 10.0, "f1 descends without GPS")
    assert_safe(fleet)


@pytest.mark.timeout(60)
async def test_low_battery_aborts_to_on_abort(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission()
    fleet = fast_fleet(path)

    def drain(flight: Flight) -> None:
        fleet.inject(3, battery="low")

    result = await run(fleet, path, tmp_path, at_mission=drain)
    assert result.outcome == "aborted"
    assert "f2: battery low" in result.detail
    assert_landed(fleet)


# --- the controller itself ---------------------------------------------------------------
class FaultyPlanner:
    """Wraps the flight's planner; from ``after`` ticks into the mission it raises or returns
    non-finite directions."""

    def __init__(self, flight: Flight, how: str) -> None:
        self.inner = flight.planner
        self.flight = flight
        self.how = how
        self.mission_ticks = 0

    def initial_state(self) -> PlannerState:
        return self.inner.initial_state()

    def step(self, fleet: FleetState, state: PlannerState) -> tuple[Commands, PlannerState]:
        cmds, new = self.inner.step(fleet, state)
        if self.flight.phase == "mission":
            self.mission_ticks += 1
            if self.mission_ticks > 20:
                if self.how == "raise":
                    raise ZeroDivisionError("injected")
                bad = cmds.direction.copy()
                bad[1] = np.nan
                return replace(cmds, direction=bad), new
        return cmds, new


@pytest.mark.timeout(60)
@pytest.mark.parametrize("how", ["raise", "nan"])
async def test_planner_failure_holds_then_lands(
    how: str, short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission()
    fleet = fast_fleet(path)

    def install(flight: Flight) -> None:
        flight.planner = FaultyPlanner(flight, how)  # type: ignore[assignment]

    result = await run(fleet, path, tmp_path, started=install)
    assert result.outcome == "aborted"
    if how == "raise":
        assert "planner error: ZeroDivisionError: injected" in result.detail
    else:
        assert "planner output not finite (for f1)" in result.detail
    assert_landed(fleet)


@pytest.mark.timeout(60)
async def test_watchdog_zeroes_velocity_within_0_3_s_of_a_stalled_loop(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission()
    mock_log = tmp_path / "mock.tlog"
    fleet = fast_fleet(path, tlog=mock_log)
    stall: dict[str, float] = {}

    def block(flight: Flight) -> None:
        stall["wall"] = time.time()
        stall["period"] = flight.period
        time.sleep(1.5)  # the event loop hangs: no tick, MAVSDK keeps re-sending

    result = await run(fleet, path, tmp_path, at_mission=block, after_s=1.5)
    assert result.outcome == "aborted"
    assert "watchdog" in result.detail
    assert_landed(fleet)
    fleet.stop()
    # the mock's own log: when did each vehicle get a zero setpoint after the stall began?
    deadline = stall["wall"] + stall["period"]  # the tick that was missed
    first_zero: dict[int, float] = {}
    moving_before: set[int] = set()
    for usec, msg in tlog_messages(mock_log):
        if msg.get_type() != "SET_POSITION_TARGET_LOCAL_NED" or msg.get_srcSystem() != 245:
            continue
        t = usec * 1e-6
        speed = math.sqrt(msg.vx**2 + msg.vy**2 + msg.vz**2)
        s = msg.target_system
        if stall["wall"] - 0.5 < t < stall["wall"] and speed > 0.2:
            moving_before.add(s)
        if t >= stall["wall"] and speed == 0.0 and s not in first_zero:
            first_zero[s] = t
    assert moving_before == set(SIDS), "the fleet was flying when the loop stalled"
    for s in SIDS:
        assert s in first_zero, f"vehicle {s} never got a zero setpoint"
        assert first_zero[s] - deadline <= 0.3, (s, first_zero[s] - deadline)


@pytest.mark.timeout(60)
async def test_separation_below_minimum_all_hold(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    """A rogue second controller streams setpoints to f1 (at 5× our rate) that drift it into
    the leader at 2.5 m/s: below flight.min_separation the whole fleet holds, in time."""
    path = short_mission()
    fleet = fast_fleet(path)
    rogue = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = mavlink.MAVLink(None, srcSystem=251, srcComponent=190)
    stop = threading.Event()

    def push() -> None:
        while not stop.wait(1 / 100):
            st = fleet.state(2)
            if st.mode is not Mode.OFFBOARD:
                continue
            lead, me = np.array(fleet.state(1).world_enu), np.array(st.world_enu)
            d = (lead - me) / max(float(np.linalg.norm(lead - me)), 1e-6) * 2.5
            sp = mav.set_position_target_local_ned_encode(
                0, 2, 1, 1, 0x9C7, 0, 0, 0, d[1], d[0], -d[2], 0, 0, 0, 0, 0
            )
            rogue.sendto(sp.pack(mav), fleet.vehicle(2).address)

    pusher = threading.Thread(target=push, daemon=True)

    def start(flight: Flight) -> None:
        pusher.start()

    try:
        result = await run(fleet, path, tmp_path, at_mission=start)
    finally:
        stop.set()
        if pusher.is_alive():
            pusher.join(2.0)
        rogue.close()
    assert result.outcome == "aborted"
    assert "separation" in result.detail and "all hold" in result.detail
    assert result.min_separation < 1.5
    for s in SIDS:
        st = fleet.state(s)
        assert st.in_air and st.mode is Mode.HOLD, (s, st.mode)
    assert fleet.contacts == []
    assert_safe(fleet)


# --- before the mission: one-line errors, whoever is up lands ------------------------------
@pytest.mark.timeout(60)
async def test_arming_denied_names_the_vehicle_and_disarms_the_rest(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission()
    fleet = fast_fleet(path)
    fleet.wait_ready()
    fleet.inject(2, deny_arming=True)
    with pytest.raises(FlightError) as info:
        await run(fleet, path, tmp_path)
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith("vehicle f1: ") and "arm" in text, text
    assert_landed(fleet)


@pytest.mark.timeout(60)
async def test_offboard_rejected_lands_the_vehicles_already_up(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission()
    fleet = fast_fleet(path)
    fleet.inject(3, reject_offboard=True)
    with pytest.raises(FlightError) as info:
        await run(fleet, path, tmp_path)
    text = str(info.value)
    assert text.startswith("vehicle f2: offboard start failed"), text
    assert "\n" not in text
    assert_landed(fleet)


@pytest.mark.timeout(60)
async def test_takeoff_timeout_lands_the_vehicles_already_up(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission()
    fleet = fast_fleet(path)
    with pytest.raises(FlightError) as info:
        await run(fleet, path, tmp_path, limits=FlightLimits(takeoff=0.3))
    text = str(info.value)
    assert "take-off not complete within 0.3 s" in text and text.startswith("vehicle "), text
    assert any(fleet.state(s).flight_time > 0 for s in SIDS), "someone was up"
    assert_landed(fleet)


def hear_a_ground_station(fleet: MockFleet, seconds: float) -> None:
    """A ground station's HEARTBEATs to every vehicle for ``seconds``, from its own socket:
    the vehicles' data link is up before the controller connects (as after the controller
    of a flight that ended less than COM_DL_LOSS_T ago)."""
    mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    beat = mav.heartbeat_encode(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
    ).pack(mav)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for s in SIDS:
                sock.sendto(beat, fleet.vehicle(s).address)
            time.sleep(0.1)


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    ("text_latency", "link_already_up"),
    [(0.0, False), (1.2, True)],
    ids=["given_once_at_connect", "slow_to_say_it_link_already_up"],
)
async def test_not_ready_says_px4s_reason(
    text_latency: float,
    link_already_up: bool,
    short_mission: MissionFactory,
    fast_fleet: FleetFactory,
    tmp_path: Path,
) -> None:
    """The one line carries PX4's reason (COM_ARMABLE=0):

    - PX4 names a failing check when a ground station connects, and not again while it
      fails (as SITL did);
    - the CI case: the data link was already up (no text at connect), and a loaded PX4
      said nothing within half a second of being asked to run its pre-arm checks: it is
      asked again until it names the check."""
    path = short_mission()
    config = replace(VehicleConfig.fast(COM_ARMABLE=0), text_latency=text_latency)
    fleet = fast_fleet(path, config=config)
    if link_already_up:
        fleet.wait_ready()
        hear_a_ground_station(fleet, seconds=2.0)  # what they said then has gone out to it
    with pytest.raises(FlightError) as info:
        await run(fleet, path, tmp_path, limits=FlightLimits(ready=2.0))
    text = str(info.value)
    assert text.startswith("vehicle leader: not ready within 2 s: no armable"), text
    assert text.endswith("(PX4: Preflight Fail: Vehicle is in safety configuration)"), text
    assert not any(fleet.state(s).flight_time > 0 for s in SIDS)


@pytest.mark.timeout(60)
async def test_not_ready_names_what_is_missing(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission()
    fleet = fast_fleet(path)
    fleet.inject(1, never_healthy=True)
    with pytest.raises(FlightError) as info:
        await run(fleet, path, tmp_path, limits=FlightLimits(ready=2.0))
    assert str(info.value).startswith("vehicle leader: not ready within 2 s: no sensors healthy")
    assert_landed(fleet)
    assert not any(fleet.state(s).flight_time > 0 for s in SIDS)
    await asyncio.sleep(0)


@pytest.mark.timeout(60)
async def test_a_missed_arducopter_home_is_asked_for_until_it_comes() -> None:
    """ArduCopter sends HOME_POSITION once, when home is set, and then only when asked, and
    MAVSDK stops asking once its own telemetry has it: an answer that reached MAVSDK before
    the link listened was missed for good (real ArduCopter SITL once left a companion
    120 s without home). Home forgotten after MAVSDK has it, the link asks for it itself."""
    async with MockFleet.start(1, autopilot="ardupilot", fast=True) as fleet:
        vehicles = [("copter", 1, fleet.url(1))]
        origin = Origin(lat=47.397742, lon=8.545594, alt=489.4)
        async with MavsdkFleet(origin, 245, vehicles) as links:
            link = links.links[0]
            await link.wait_ready(30.0)
            link.state.home = None  # as if its one answer had come before the link listened
            await link.wait_ready(10.0)
            assert link.state.home is not None


@pytest.mark.timeout(60)
async def test_abort_landing_in_place_lands_a_column_bottom_first(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    """The leader flies stacked 3 m over f1: on an abort with on_abort land, f1 and f2 land
    first while the leader holds above (landing in place at once would bring it down onto
    f1), then the leader lands too: nobody is left in the air."""
    vehicles = [
        {"id": "leader", "role": "leader", "start": [0, 0, 7], "home": [0, 0],
         "system_id": 1, "connection": "mock"},
        {"id": "f1", "role": "follower", "start": [0, 0, 4], "home": [-3, 0],
         "slot": {"offset": [0, 0, -3]}, "system_id": 2, "connection": "mock"},
        {"id": "f2", "role": "follower", "start": [0, -3, 4], "home": [0, -3],
         "slot": {"offset": [0, -3, -3]}, "system_id": 3, "connection": "mock"},
    ]  # fmt: skip
    path = short_mission("stacked", vehicles=vehicles, on_arrival="hold", goal=[10.0, 6.0, 8.0])
    fleet = fast_fleet(path)

    def install(flight: Flight) -> None:
        flight.planner = FaultyPlanner(flight, "raise")  # type: ignore[assignment]

    result = await run(fleet, path, tmp_path, started=install)
    assert result.outcome == "aborted"
    assert_landed(fleet, (1, 2, 3))
    events = [e.partition(" s  ")[2] for e in result.events]
    waited = next(k for k, e in enumerate(events) if e.startswith("holding until"))
    assert "leader" in events[waited] and "f1" not in events[waited], events
    landed = [k for k, e in enumerate(events) if e == "landed and disarmed"]
    assert len(landed) == 2 and landed[0] > waited, events  # f1 and f2 first, then the leader
