"""The coordination rules of the onboard flight, without processes: what a vehicle
announces in each phase, the leader's and the followers' gates, the peers' barriers, and
how the centralised failsafes read a peer that aborts or goes silent."""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
import pytest

from apf_mav.errors import FlightError, FlightTimeoutError, NotReadyError
from apf_mav.flight.failsafes import vehicle_faults
from apf_mav.flight.link import Sample, VehicleState
from apf_mav.flight.result import Abort
from apf_mav.flight.sequence import LAND_TOLERANCE, WAYPOINT_TOLERANCE, Flight
from apf_mav.mavlink import PX4
from apf_mav.mission import Mission, Origin
from apf_mav.onboard.bus import OwnReport, PeerDecoder, PeerEncoder, PeerTable, Phase
from apf_mav.onboard.flight import OnboardFlight
from apf_mav.onboard.peer import PeerLink
from tests.flight.conftest import SHORT

MISSION = Mission.from_dict(SHORT)
assert MISSION.origin is not None
ORIGIN: Origin = MISSION.origin
SIDS = [v.system_id for v in MISSION.vehicles]  # leader 1, f1 2, f2 3


class OwnLink:
    """The vehicle's own link as the flight's rules read it (no commands are sent here)."""

    def __init__(self, system_id: int) -> None:
        self.name = "own"
        self.system_id = system_id
        self.state = VehicleState(system_id)
        self.autopilot = PX4
        self.setpoints_sent = 0
        self.flies_itself = False

    def at(self, enu: np.ndarray, *, landed_state: int = 2, armed: bool = True) -> None:
        import pymap3d

        lat, lon, alt = pymap3d.enu2geodetic(*enu, ORIGIN.lat, ORIGIN.lon, ORIGIN.alt)
        seq = self.state.sample.seq + 1 if self.state.sample else 1
        self.state.sample = Sample(seq, (lat, lon, alt), (0.0, 0.0, 0.0), time.monotonic(), ORIGIN)
        self.state.landed_state = landed_state
        self.state.armed = armed


def _hear(
    table: PeerTable,
    sid: int,
    phase: Phase,
    reason: str | None = None,
    velocity_ned: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> None:
    dec = PeerDecoder([sid])
    at = (ORIGIN.lat, ORIGIN.lon, ORIGIN.alt + 4)
    report = OwnReport(phase, True, 2, at, velocity_ned, reason)
    for p in PeerEncoder(sid).encode(report):
        for pm in dec.feed(p):
            table.apply(pm)


def _flight(own: int) -> tuple[OnboardFlight, PeerTable, OwnLink]:
    table = PeerTable([s for k, s in enumerate(SIDS) if k != own], ORIGIN)
    link = OwnLink(SIDS[own])
    lag = PX4.lag
    links: list[Any] = [
        link
        if k == own
        else PeerLink(v.id, v.system_id, table, lag, link_timeout_s=1.0, barrier_s=0.5)
        for k, v in enumerate(MISSION.vehicles)
    ]
    return OnboardFlight(MISSION, links, own), table, link


def test_the_phases_a_vehicle_announces() -> None:
    flight, _, link = _flight(1)
    start = MISSION.starts[1]
    assert flight.announced() is Phase.BOOT
    flight.own_ready = True
    assert flight.announced() is Phase.READY
    flight.phase = "arm"
    assert flight.announced() is Phase.READY
    link.at(start - [0, 0, 4], landed_state=1)
    assert flight.announced() is Phase.ARMED
    flight.phase = "take-off"
    link.at(start - [0, 0, 2], landed_state=3)  # still climbing
    assert flight.announced() is Phase.ARMED
    link.at(start - [0, 0, 0.5])
    assert flight.announced() is Phase.AIRBORNE
    flight.phase = "offboard"
    assert flight.announced() is Phase.AIRBORNE
    flight.commanded[1] = True
    assert flight.announced() is Phase.OFFBOARD
    flight.phase = "form-up"
    assert flight.announced() is Phase.AT_START  # 0.5 m from it: at it
    link.at(start + np.array([0.8, 0, 0]))
    assert flight.announced() is Phase.OFFBOARD
    flight.phase = "mission"
    assert flight.announced() is Phase.MISSION
    flight.arrival_errors = np.zeros(3)
    flight.phase = "landing"
    assert flight.announced() is Phase.ARRIVED
    flight.abort_reason = "f2: link lost"
    report = flight.report()
    assert report.phase is Phase.ABORTING and report.reason == "f2: link lost"
    assert flight.flown.tolist() == [False, True, False]


def test_the_leader_starts_the_mission_only_when_every_peer_is_at_its_start() -> None:
    flight, table, _ = _flight(0)
    _hear(table, 2, Phase.AT_START)
    _hear(table, 3, Phase.OFFBOARD)
    assert not flight._formed_up(True)
    _hear(table, 3, Phase.AT_START)
    assert flight._formed_up(True)
    assert not flight._formed_up(False)  # its own view of the positions still counts


def test_followers_start_and_arrive_on_the_leaders_word() -> None:
    flight, table, _ = _flight(2)
    _hear(table, 1, Phase.AT_START)
    assert not flight._formed_up(True)
    _hear(table, 1, Phase.MISSION)
    assert flight._formed_up(False)
    assert not flight._arrived(True)  # its own view does not decide
    _hear(table, 1, Phase.ARRIVED)
    assert flight._arrived(False)


def test_the_leader_decides_arrival_itself() -> None:
    flight, table, _ = _flight(0)
    _hear(table, 2, Phase.ARRIVED)
    assert not flight._arrived(False) and flight._arrived(True)


async def test_peer_barriers_wait_for_the_word_and_fail_on_an_abort() -> None:
    flight, table, _ = _flight(0)
    peer = flight.links[1]
    assert isinstance(peer, PeerLink)
    with pytest.raises(NotReadyError, match=r"vehicle f1: not ready within 0\.2 s: no peer heard"):
        await peer.wait_ready(0.2)
    _hear(table, 2, Phase.ARMED)
    await peer.wait_ready(0.2)
    await peer.arm()
    with pytest.raises(FlightTimeoutError, match=r"peer take-off.*the peer says ARMED"):
        await peer.takeoff(4.0)
    _hear(table, 2, Phase.ABORTING, reason="f1: battery low")
    with pytest.raises(FlightError, match=r"vehicle f1: the peer aborts \(f1: battery low\)"):
        await peer.start_offboard()


def test_the_centralised_failsafes_see_an_aborting_peer_and_a_silent_one() -> None:
    flight, table, link = _flight(2)
    for sid in (1, 2):
        _hear(table, sid, Phase.MISSION)
    link.at(MISSION.starts[2])
    link.state.mode = PX4.commanded_mode
    link.state.gps_ok = True
    link.state.last_heard = time.monotonic()
    flight.commanded[:] = True
    states = [ln.state for ln in flight.links]
    modes = [ln.autopilot.commanded_mode for ln in flight.links]
    now = time.monotonic()
    assert vehicle_faults(states, modes, flight.commanded, now, flight.watch) is None
    _hear(table, 2, Phase.ABORTING, reason="f1: GPS lost")
    a = vehicle_faults(states, modes, flight.commanded, time.monotonic(), flight.watch)
    assert a is not None and list(a.lost) == [1] and list(a.abandoned) == [1]
    assert "f1: left FLYING (now ABORTING): f1: GPS lost" in a.reason
    later = time.monotonic() + MISSION.flight.link_timeout_s + 0.1
    table.states[1].last_heard = time.monotonic()  # keep f1's only fault its abort
    link.state.last_heard = later
    assert link.state.sample is not None
    link.state.sample = Sample(9, link.state.sample.geodetic, (0, 0, 0), later, ORIGIN)
    a = vehicle_faults(states, modes, flight.commanded, later, flight.watch)
    assert a is not None and 0 in a.lost
    assert "leader: link lost" in a.reason and "leader lost: followers hold" in a.reason


def test_a_bus_that_stopped_publishing_aborts_the_flight() -> None:
    flight, _, _ = _flight(0)

    class Stopped:
        error = "RuntimeError: no report"

    flight.bus = Stopped()  # type: ignore[assignment]
    with pytest.raises(Abort, match="peer bus stopped publishing: RuntimeError: no report"):
        flight._tick(None, flight.planner.initial_state(), time.monotonic())


async def test_a_peer_that_falls_silent_fails_a_barrier_before_its_timeout() -> None:
    flight, table, _ = _flight(0)
    peer = flight.links[1]
    assert isinstance(peer, PeerLink)
    peer.barrier_s = 30.0
    _hear(table, 2, Phase.ARMED)
    table.states[2].last_heard = time.monotonic() - 1.5  # silent longer than link_timeout_s
    started = time.monotonic()
    with pytest.raises(FlightError, match=r"vehicle f1: peer lost during peer take-off"):
        await peer.takeoff(4.0)
    assert time.monotonic() - started < 1.0


async def test_a_return_leg_waits_for_every_returning_peer(monkeypatch: pytest.MonkeyPatch) -> None:
    """Each vehicle flies only its own return, but each leg ends when the bus has shown
    every returning peer there too (on its layer, its xy its own; then above its home),
    even if a peer has gone on since, while this vehicle settled."""
    flight, _, _ = _flight(1)  # f1's companion
    legs: list[dict[str, Any]] = []

    async def fly_to(self: Flight, targets: Any, within: float, what: str,
                     who: Any = None, **kw: Any) -> None:  # fmt: skip
        legs.append({"who": who, **kw})

    monkeypatch.setattr(Flight, "_fly_to", fly_to)
    targets = np.array([[0.0, 0.0, 20.0], [5.0, 5.0, 17.0], [9.0, 9.0, 14.0]])
    await flight._fly_to(targets, 10.0, "return (layers)", [0, 1, 2])
    assert legs[-1]["who"] == [1]  # only its own vehicle is flown
    gate = legs[-1]["gate"]
    flight._last_pos = np.array([[3.0, 3.0, 20.2], [5.0, 5.0, 17.0], [1.0, 1.0, 12.0]])
    assert not gate(True)  # f2 is still climbing to its layer
    flight._last_pos[2, 2] = 14.3
    assert gate(True) and not gate(False)
    await flight._fly_to(targets, 10.0, "return (home)", [0, 1, 2], settle=True)
    gate = legs[-1]["gate"]
    assert legs[-1]["settle"] and not gate(True)  # the leader is not above its home yet
    flight._last_pos[0] = [0.2, 0.1, 20.0]
    flight._last_pos[2] = [9.0, 9.3, 14.1]
    assert not gate(False)  # its own vehicle still settling
    flight._last_pos[0, 2] = 15.0  # the leader, seen there, went on down its column
    assert gate(True)
    legs.clear()
    await flight._fly_to(targets, 10.0, "return (home)", [0, 2])  # f1 is not returning
    assert legs == []


def test_a_follower_flies_on_with_the_velocity_its_leader_publishes() -> None:
    """A follower's companion does not know its leader's setpoint, only what the leader
    publishes: the leader's measured velocity (ENU) is what its slot moves with. The
    leader's own companion flies its setpoints: no measured velocity for it there."""
    follower, table, _ = _flight(1)
    assert follower._measured_velocity(0) is None  # nothing heard yet
    _hear(table, SIDS[0], Phase.MISSION, velocity_ned=(1.0, 2.0, -0.5))  # north, east, up
    v = follower._measured_velocity(0)
    assert v is not None
    assert v == pytest.approx([2.0, 1.0, 0.5], abs=0.01)  # east, north, up
    leader, _, own = _flight(0)
    own.at(np.array([0.0, 0.0, 4.0]))
    assert leader._measured_velocity(0) is None


def test_every_companion_orders_the_layers_alike_on_its_own_view() -> None:
    """A flat formation seen by two companions whose views differ by decimetres: one order
    (mission order) on both; a stack keeps its order, highest first."""
    flight, _, _ = _flight(0)
    mine = np.array([[0.0, 0.0, 10.2], [4.0, 0.0, 9.9], [8.0, 0.0, 10.1]])
    theirs = mine + np.array([[0.0, 0.0, -0.25], [0.0, 0.0, 0.2], [0.0, 0.0, 0.1]])
    assert flight._layer_order(mine, [0, 1, 2]) == flight._layer_order(theirs, [0, 1, 2])
    assert flight._layer_order(mine, [0, 1, 2]) == [0, 1, 2]
    stack = np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 11.5], [0.0, 0.0, 13.0]])
    assert flight._layer_order(stack, [0, 1, 2]) == [2, 1, 0]


@pytest.mark.parametrize(
    ("off", "velocity_ned", "settled"),
    [
        ((0.15, 0.0), (0.0, 0.0, 0.0), True),
        ((0.35, 0.0), (0.0, 0.0, 0.0), False),  # within a waypoint, not within LAND_TOLERANCE
        ((0.15, 0.0), (0.0, 0.3, 0.0), False),  # drifting east: it would rest 0.3 m further
        ((0.15, 0.0), (0.0, -0.3, 0.0), True),  # drifting back over its home
        ((0.0, 0.0), (0.6, 0.0, 0.0), False),  # over it, too fast
    ],
)
def test_a_vehicle_is_landed_only_where_it_would_rest_near_its_home(
    off: tuple[float, float], velocity_ned: tuple[float, float, float], settled: bool
) -> None:
    """PX4 v1.16 SITL's position moves up to 1.4 m between LAND and touchdown: a vehicle
    is landed only once where it would come to rest (its dead time and lag on) is within
    LAND_TOLERANCE of its home, half a waypoint's tolerance."""
    flight, _, link = _flight(0)
    assert LAND_TOLERANCE <= 0.5 * WAYPOINT_TOLERANCE
    home = np.array([*MISSION.vehicles[0].home_xy, 10.0])
    here = home + np.array([*off, 0.0])
    link.at(here)
    assert link.state.sample is not None
    link.state.sample = dataclasses.replace(link.state.sample, velocity_ned=velocity_ned)
    flight._last_pos[0] = here
    coast = PX4.lag.dead_time + PX4.lag.tau
    assert 0.3 * coast > LAND_TOLERANCE - 0.15  # the drift cases do cross the tolerance
    assert flight._settled(0, home) is settled
