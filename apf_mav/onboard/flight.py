"""The onboard flight: one vehicle's companion computer flies its own vehicle, on the same
:class:`~apf_mav.flight.sequence.Flight` as the centralised one.

Its links are the vehicle's own (MAVSDK, to its own autopilot only) and one
:class:`~apf_mav.onboard.peer.PeerLink` per other vehicle, fed by the peer bus. Every tick
plans the whole fleet on the same :class:`~apf_mav.planner.Planner` — the peers at their
published positions carried forward by their velocities — and sends only its own row. The
flight's phases become the fleet's barriers, with the peers' announced phases
(:class:`~apf_mav.onboard.bus.Phase`) as their word:

- preflight, arming, take-off and offboard wait for every peer to announce READY, ARMED,
  AIRBORNE and OFFBOARD (a peer that does not is an error before the mission: whoever is up
  lands);
- each vehicle announces AT_START once at its start; the leader starts the mission only
  when every peer has, and each follower starts it when the leader announces MISSION;
- the leader decides arrival (the centralised rule, on what the bus says); followers arrive
  when the leader announces ARRIVED, then each carries out ``on_arrival`` for itself;
- a peer older than ``link_timeout_s`` is lost, and an aborting peer has left the mission:
  the centralised failsafes (:func:`~apf_mav.flight.failsafes.vehicle_faults`) turn either
  into hold, then ``on_abort`` (the leader lost: followers hold, then ``on_abort``). This
  vehicle's own abort is announced (ABORTING, with its reason) every publish period to the
  end.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from typing import Any

import numpy as np

from apf_mav.core.geometry import vector_length
from apf_mav.flight.link import VehicleLink
from apf_mav.flight.result import Abort, FlightOutcome
from apf_mav.flight.sequence import WAYPOINT_TOLERANCE, Flight
from apf_mav.mission import Mission, Origin
from apf_mav.onboard.bus import OwnReport, PeerBus, Phase
from apf_mav.onboard.peer import PeerLink
from apf_mav.planner import PlannerState

__all__ = ["MIN_PUBLISH_HZ", "OnboardFlight", "onboard_flight"]

#: The least publish rate of the peer bus (Hz): position and velocity at ≥ 10 Hz.
MIN_PUBLISH_HZ = 10.0
#: Seconds the bus keeps publishing after the flight ends, so that the peers hear the end
#: (landed, disarmed, holding) even over a lossy radio.
LINGER_S = 2.0


class OnboardFlight(Flight):
    """Fly vehicle ``own`` (mission index) of ``mission``; ``links`` has its own link at
    ``own`` and a :class:`PeerLink` everywhere else."""

    def __init__(
        self,
        mission: Mission,
        links: Sequence[VehicleLink],
        own: int,
        bus: PeerBus | None = None,
        **options: Any,
    ) -> None:
        super().__init__(mission, links, **options)
        self.bus = bus
        self.own = own
        self.flown[:] = False
        self.flown[own] = True
        self.own_ready = False
        self.abort_reason: str | None = None
        self.peers = [i for i in range(self.n) if i != own]

    # -- what this vehicle announces ------------------------------------------------------
    def report(self) -> OwnReport:
        """This vehicle's state and phase for the bus (every publish period)."""
        s = self.links[self.own].state
        sample = s.sample
        return OwnReport(
            phase=self.announced(),
            armed=s.armed,
            landed_state=s.landed_state,
            geodetic=sample.geodetic if sample is not None else None,
            velocity_ned=sample.velocity_ned if sample is not None else (0.0, 0.0, 0.0),
            reason=self.abort_reason,
            sampled=sample.received if sample is not None else None,
        )

    def announced(self) -> Phase:
        """The phase this vehicle is in, as its peers need to know it."""
        i = self.own
        if self.abort_reason is not None:
            return Phase.ABORTING
        if self.arrival_errors is not None:
            return Phase.ARRIVED
        state = self.links[i].state
        match self.phase:
            case "mission":
                return Phase.MISSION
            case "form-up":
                at = self._at_start()
                return Phase.AT_START if at else Phase.OFFBOARD
            case "offboard":
                return Phase.OFFBOARD if self.commanded[i] else Phase.AIRBORNE
            case "take-off":
                start_z = float(self.mission.starts[i, 2])
                if self.climbed(i, start_z):
                    return Phase.AIRBORNE
                return Phase.ARMED if state.armed else Phase.READY
            case "arm":
                return Phase.ARMED if state.armed else Phase.READY
        return Phase.READY if self.own_ready else Phase.BOOT

    def _at_start(self) -> bool:
        s = self.links[self.own].state.sample
        if s is None:
            return False
        d = vector_length(np.asarray(s.enu) - self.mission.starts[self.own])
        return bool(d <= WAYPOINT_TOLERANCE)

    def _peer(self, i: int) -> PeerLink:
        link = self.links[i]
        assert isinstance(link, PeerLink)
        return link

    # -- the barriers and gates -------------------------------------------------------------
    async def _preflight(self) -> None:
        self.phase = "preflight"
        ready = self.limits.ready or self.flight.ready_timeout_s
        await self.links[self.own].wait_ready(ready)
        self.own_ready = True  # announced READY now: the peers wait for it
        await super()._preflight()

    def _formed_up(self, at_starts: bool) -> bool:
        if self.own == self.leader:
            return at_starts and all(self._peer(i).phase >= Phase.AT_START for i in self.peers)
        return self._peer(self.leader).phase >= Phase.MISSION

    def _arrived(self, held: bool) -> bool:
        if self.own == self.leader:
            return held
        return self._peer(self.leader).phase is Phase.ARRIVED

    def _tick(self, targets: Any, state: PlannerState, now: float) -> PlannerState:
        if self.bus is not None and self.bus.error is not None:
            raise Abort(f"peer bus stopped publishing: {self.bus.error}")
        # After this vehicle's own arrival or abort, a peer that has arrived or aborts too
        # is on its own ending: no longer watched (it may land and go silent).
        if self.arrival_errors is not None or self.abort_reason is not None:
            for i in self.peers:
                if self._peer(i).phase >= Phase.ARRIVED:
                    self.commanded[i] = False
        return super()._tick(targets, state, now)

    # -- endings: only this vehicle is flown ----------------------------------------------
    async def _abort(self, a: Abort) -> tuple[FlightOutcome, str, int]:
        self.abort_reason = a.reason
        return await super()._abort(a)

    async def _land_airborne(self) -> None:
        if self.abort_reason is None:
            self.abort_reason = "error before the mission"
        await super()._land_airborne()

    def _layer_order(self, pos: Any, who: Sequence[int]) -> list[int]:
        """Highest first, by height rounded to the metre, ties in mission order: every
        vehicle orders the layers on its own view of the fleet, and views differ by
        decimetres (a flat formation, ordered on the raw heights, would be ordered
        differently on two vehicles, and two could take one layer). Vehicles 1.5 m or
        more apart in height keep their order."""
        return sorted(who, key=lambda i: (-round(float(pos[i, 2])), i))

    async def _fly_to(
        self,
        targets: Any,
        within: float,
        what: str,
        who: Sequence[int] | None = None,
        **kw: Any,
    ) -> None:
        # Return legs: each vehicle flies its own, and each leg is still the fleet's barrier
        # as in the centralised return: the next leg starts when every returning peer is
        # there too, as the bus tells it (on its layer; then above its home on its layer).
        # Without it a vehicle over its home would descend through the layers of peers
        # still crossing its column (bench_onboard: 1.44 m at 20 % loss).
        if what.startswith("return"):
            if who is not None and self.own not in who:
                return
            fleet = range(self.n) if who is None else who
            peers = [i for i in fleet if i != self.own]
            home_leg = what == "return (home)"
            # Latched: a peer seen there may go on (down its column) while this one settles.
            seen = dict.fromkeys(peers, False)

            def all_there(there: bool) -> bool:
                pos = self._last_pos
                for i in peers:
                    d = pos[i] - targets[i]
                    # on the layer leg a peer keeps the xy it had: only its height is known
                    off = vector_length(d) if home_leg else abs(float(d[2]))
                    seen[i] = seen[i] or off <= WAYPOINT_TOLERANCE
                return there and all(seen.values())

            await super()._fly_to(targets, within, what, [self.own], gate=all_there, **kw)
            return
        await super()._fly_to(targets, within, what, who, **kw)

    async def _land(self, who: Sequence[int]) -> None:
        """Land this vehicle if it is one of ``who``; the peers of ``who`` land themselves:
        wait (best effort) until they are down, as a landing column needs."""
        if self.own in who:
            await super()._land([self.own])
            return
        theirs = [i for i in who if i != self.own]
        await self._until_down(theirs, self.limits.landing)


@asynccontextmanager
async def onboard_flight(
    mission: Mission,
    links: Sequence[VehicleLink],
    *,
    own: int,
    listen: str,
    peers: Sequence[str],
    **options: Any,
) -> AsyncIterator[Flight]:
    """The onboard flight of vehicle ``own`` over ``links`` (its own link only), with its
    peer bus listening on ``listen`` and publishing to ``peers``: a
    :class:`~apf_mav.flight.fly.FlightMaker` once ``own``, ``listen`` and ``peers`` are
    bound."""
    (own_link,) = links
    rate = float(options.get("rate_hz") or mission.flight.rate_hz)
    vehicles = mission.vehicles
    holder: list[OnboardFlight] = []

    def report() -> OwnReport:
        return holder[0].report() if holder else OwnReport(Phase.BOOT, False, 0, None, (0, 0, 0))

    bus = PeerBus(
        vehicles[own].system_id,
        [v.system_id for k, v in enumerate(vehicles) if k != own],
        _origin(mission),
        listen,
        peers,
        1.0 / max(rate, MIN_PUBLISH_HZ),
        report,
        horizon=mission.flight.link_timeout_s,
    )
    async with bus:
        lag = own_link.autopilot.lag
        all_links: list[VehicleLink] = [
            own_link
            if k == own
            else PeerLink(
                v.id, v.system_id, bus.table, lag, link_timeout_s=mission.flight.link_timeout_s
            )
            for k, v in enumerate(vehicles)
        ]
        flight = OnboardFlight(mission, all_links, own, bus, **options)
        holder.append(flight)
        try:
            yield flight
        finally:
            # The peers hear how this vehicle ended before the bus goes quiet (a
            # cancellation here goes on to the link, which leaves the vehicle safe).
            await asyncio.sleep(LINGER_S)


def _origin(mission: Mission) -> Origin:
    assert mission.origin is not None  # check_flyable
    return mission.origin

