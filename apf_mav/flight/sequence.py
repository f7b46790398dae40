"""The flight sequence: the formation flown for real, one planner tick for the whole fleet.

The sequence (docs/design.md §3)::

    connect ─ preflight ─ arm ─ take off ─ offboard ─ form up ─ mission ─ on_arrival
                                                       │          │        hold | land | return
                                                       └── any failsafe ──> hold ─ on_abort

Every tick (``flight.rate_hz``) reads every vehicle's last position sample, checks the
failsafes (:mod:`~apf_mav.flight.failsafes`), runs :meth:`Planner.step` once for the whole
fleet, turns the directions into velocity setpoints (:class:`~apf_mav.control.SetpointLaw`)
and hands them to MAVSDK. A :class:`~apf_mav.flight.watchdog.Watchdog` thread outside the
event loop zeroes every velocity if a tick is missed, and the flight aborts.

Every failsafe leads to "everyone still commanded holds, then ``on_abort``"; a separation
below ``min_separation`` only holds. Errors before the mission (not ready, arming denied,
offboard rejected, take-off timeout) land whoever is already up and raise a one-line
:class:`~apf_mav.errors.FlightError` naming the vehicle. Views get a frozen
:class:`FlightSnapshot` a few times a second.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from apf_mav.control import SetpointLaw, yaw_degrees
from apf_mav.control.barrier import LATE_TICK_S
from apf_mav.control.response import ResponseFit
from apf_mav.core import formation, geometry
from apf_mav.core.geometry import FloatArray, Obstacles
from apf_mav.errors import FlightError, FlightTimeoutError
from apf_mav.flight.failsafes import FleetWatch, separation_fault, vehicle_faults
from apf_mav.flight.link import POLL_S, Record, VehicleLink, poll_until
from apf_mav.flight.realtime import realtime
from apf_mav.flight.result import (
    EXIT_OK,
    EXIT_SIGINT,
    EXIT_SIGTERM,
    Abort,
    FlightLimits,
    FlightOutcome,
    FlightResult,
    Laps,
    VehicleEnd,
)
from apf_mav.flight.watchdog import Watchdog
from apf_mav.logs import events as log_events
from apf_mav.logs.tlog import (
    GOAL_DISTANCE_DIAGNOSTIC,
    LAG_DIAGNOSTIC,
    LATE_TICK_DIAGNOSTIC,
    TlogWriter,
)
from apf_mav.mavlink import enu_to_ned, geodetic_to_enu, ned_to_enu
from apf_mav.mission import Mission, Policy
from apf_mav.planner import Commands, FleetState, FreshSamples, Planner, PlannerState

__all__ = ["Flight", "FlightSnapshot", "VehicleSnapshot"]

#: Seconds the flight waits at its end for the best-effort HOLD / LAND sent to lost vehicles.
SIDE_TASK_WAIT_S = 2.0
#: Seconds a best-effort HOLD / LAND to a lost vehicle may take.
BEST_EFFORT_S = 10.0
#: Seconds everyone streams zero velocity (hovers) before on_abort.
ABORT_HOLD_S = 0.5
#: Altitude layers of ``return``: spacing (m), and the margins kept under the geofence top
#: and over the altitude floor (m).
LAYER_SPACING = 3.0
LAYER_MARGIN = 2.0
#: A vehicle is "at" an explicit target (form-up, return legs) within this of it (m).
WAYPOINT_TOLERANCE = 0.5
#: A vehicle about to be landed over its home is settled there first: at most this fast
#: (m/s, measured). LAND brakes to its stopping point: PX4's leader, 0.4 m over its home at
#: 2.1 m/s, touched down 1.57 m away. Above the hover noise of PX4's EKF velocity.
SETTLED_SPEED = 0.5
#: ... and where it would come to rest is within this of its home (m): between LAND and
#: touchdown PX4 v1.16 SITL's position moves up to 1.4 m (measured), so landed from the
#: 0.5 m of a waypoint a vehicle touched down up to 1.6 m from home.
LAND_TOLERANCE = 0.25
#: Take-off is complete within this of its target altitude (m).
TAKEOFF_TOLERANCE = 1.0
#: Seconds between the last preflight parameter write and the take-off command.
PARAM_SETTLE_S = 2.0
#: MAV_LANDED_STATE_IN_AIR (not taking off, not landing).
LANDED_STATE_IN_AIR = 2
#: The slowest descent the landing timeout allows for (m/s), and the slack on top (s): PX4
#: may descend at MPC_LAND_SPEED (0.7 m/s by default) all the way down.
LAND_SPEED_MIN = 0.5
LAND_SLACK_S = 20.0
#: How often views are fed (s).
VIEW_PERIOD_S = 0.25
#: STATUSTEXT severities of the flight's events (MAV_SEVERITY).
CRITICAL, ERROR, WARNING, INFO = 2, 3, 4, 6


#: A vehicle's fitted lag (a multiple of its model's) is said in an event when it is back to
#: its model's or has moved this much since last said; the log records every change.
ANNOUNCE_FACTOR = 0.25


@dataclass(frozen=True)
class VehicleSnapshot:
    """One vehicle as a view shows it."""

    id: str
    system_id: int
    mode: str
    armed: bool
    in_air: bool
    position: tuple[float, float, float]
    to_target: float
    setpoints_sent: int
    link_age: float
    commanded: bool
    lost: bool
    said: str | None  # the autopilot's latest STATUSTEXT


@dataclass(frozen=True)
class FlightSnapshot:
    """The flight at one moment, frozen: what a live view draws."""

    mission: str
    phase: str
    elapsed: float
    vehicles: tuple[VehicleSnapshot, ...]
    last_event: str | None


class Flight:
    """Fly ``mission`` with one link per vehicle (in the mission's vehicle order)."""

    def __init__(
        self,
        mission: Mission,
        links: Sequence[VehicleLink],
        *,
        rate_hz: float | None = None,
        tlog: TlogWriter | None = None,
        view: Callable[[FlightSnapshot], None] | None = None,
        limits: FlightLimits | None = None,
        on_tick: Callable[[Flight], None] | None = None,
        realtime_priority: int | None = None,
    ) -> None:
        if len(links) != len(mission.vehicles):
            raise ValueError("one link per vehicle")
        self.mission = mission
        self.flight = mission.flight
        self.links = list(links)
        self.n = len(links)
        self.ids = mission.ids
        self.rate_hz = float(rate_hz or mission.flight.rate_hz)
        self.period = 1.0 / self.rate_hz
        self.tlog = tlog
        self.view = view
        self.limits = limits or FlightLimits()
        self.on_tick = on_tick
        self.realtime_priority = realtime_priority  # SCHED_FIFO for the loop (realtime.py)
        self.ground = float(mission.ground or 0.0)
        assert mission.origin is not None  # check_flyable
        self._origin = mission.origin
        self.planner = Planner.from_mission(mission)
        self.law = SetpointLaw.for_mission(mission)
        self.sent_here = [not link.flies_itself for link in self.links]
        self.motion = self.law.start_motion(self.period, self.sent_here)
        self.response = ResponseFit.start(self.law.lags, self.period, self.sent_here)
        self._refitted: list[int] = []  # the vehicles whose fitted lag changed this tick
        self._announced = np.ones(self.n)  # the fitted lags last said in an event
        self._sent_at: float | None = None  # when the last tick's setpoints went out
        self._late = 0.0  # how late (s) this tick was, as the barrier's model was told
        self.obstacles: Obstacles = self.law.obstacles
        self.leader = mission.leader_index
        self.is_follower = self.law.is_follower
        self.watch = FleetWatch(
            ids=self.ids,
            leader=self.leader,
            link_timeout_s=self.flight.link_timeout_s,
            min_separation=self.flight.min_separation,
        )
        self.records: list[Record] = []
        self.events: list[str] = []
        self.phase = "connect"
        self.lost: set[int] = set()
        self.commanded = np.zeros(self.n, dtype=bool)  # in offboard under our control
        # the vehicles this process sends setpoints to (all; onboard: its own only), for the log
        self.flown = np.ones(self.n, dtype=bool)
        self.setpoint = np.zeros((self.n, 3))  # last ENU velocity commanded
        self.yaw = np.zeros(self.n)
        self.targets = mission.starts.copy()
        self.target_distance = np.full(self.n, np.nan)
        self.watchdog = Watchdog(self.links, self.period)
        self.started = time.monotonic()
        self.held: dict[int, str] = {}  # vehicles left hovering, and why
        self._takeoff_alt = np.zeros(self.n)
        self._params_written = -math.inf
        self._signal: int | None = None
        self._ticking = False
        self._task: asyncio.Task[Any] | None = None
        self._side_tasks: set[asyncio.Task[None]] = set()
        self._last_seq = np.zeros(self.n, dtype=np.int64)
        self._plan_fresh = FreshSamples(self.n, self.mission.planner.step)
        self._last_pos = np.full((self.n, 3), np.nan)
        self._last_vel = np.full((self.n, 3), np.nan)  # as reported with the positions
        self.path_lengths = np.zeros(self.n)
        self.min_clearance = math.inf
        self.min_separation = math.inf
        self.max_formation_error = 0.0
        self._formation_errors: list[FloatArray] = []  # the followers' at every mission tick
        self._slot_errors: list[FloatArray] = []  # the same to the mission's own slots
        self.arrival_errors: FloatArray | None = None
        self.ticks = 0
        self._jitter: list[float] = []
        self._to_sent: list[float] = []
        self._age: list[float] = []
        self._setpoint_counts = np.zeros(self.n)
        self.laps = Laps()

    # -- bookkeeping ------------------------------------------------------------------------
    def event(self, text: str, severity: int = INFO) -> None:
        """Something worth a line: kept for the summary and the .tlog (STATUSTEXT)."""
        stamp = time.monotonic() - self.started
        self.events.append(f"{stamp:7.2f} s  {text}")
        if self.tlog is not None:
            self.tlog.statustext(text, severity)

    def record(self, rec: Record) -> None:
        """MAVSDK threads: a received message for the .tlog (list.append is atomic)."""
        self.records.append(rec)

    def drain_log(self) -> None:
        if self.tlog is None:
            self.records.clear()
            return
        recs, self.records = self.records, []
        for usec, sid, comp, name, fields in recs:
            self.tlog.write_fields(usec, sid, comp, name, fields)
        self.tlog.flush()

    def interrupt(self, code: int) -> None:
        """SIGINT/SIGTERM: hold, then on_abort; a second signal skips straight to the end."""
        if self._signal is not None:
            if self._task is not None:
                self._task.cancel()
            return
        self._signal = code
        name = "SIGINT" if code == EXIT_SIGINT else "SIGTERM"
        self.event(f"{log_events.SIGNAL} {name} received", WARNING)
        if not self._ticking and self._task is not None:
            self._task.cancel()

    def _settled(self, i: int, target: FloatArray) -> bool:
        """Vehicle ``i`` at most :data:`SETTLED_SPEED` fast, and where it would come to rest
        from there (its autopilot's dead time and lag) within :data:`LAND_TOLERANCE` of
        ``target`` horizontally: where LAND will put it down."""
        s = self.links[i].state.sample
        if s is None:
            return False
        vn, ve, vd = s.velocity_ned
        if math.hypot(vn, ve, vd) > SETTLED_SPEED:
            return False
        lag = self.law.lags[i]
        coast = lag.dead_time + lag.tau
        rest = self._last_pos[i, :2] + coast * np.array([ve, vn])
        return geometry.vector_length(rest - target[:2]) <= LAND_TOLERANCE

    def _measured_velocity(self, i: int) -> FloatArray | None:
        """Vehicle ``i``'s last reported ENU velocity where another process commands it
        (a peer's, as published); ``None`` where this one does (its setpoint is known) or
        before its first sample."""
        s = self.links[i].state.sample
        if self.flown[i] or s is None:
            return None
        return np.array(ned_to_enu(s.velocity_ned))

    def positions(self) -> tuple[FloatArray, np.ndarray, FloatArray]:
        """(n, 3) last positions, (n,) fresh since the last call, (n,) sample ages (s); the
        fresh ones' reported ENU velocities into ``_last_vel``."""
        now = time.monotonic()
        pos = self._last_pos.copy()
        fresh = np.zeros(self.n, dtype=bool)
        age = np.full(self.n, np.inf)
        geo = np.zeros((self.n, 3))
        for i, link in enumerate(self.links):
            s = link.state.sample
            if s is None:
                continue
            age[i] = now - s.received
            if s.seq != self._last_seq[i]:
                fresh[i] = True
                self._last_seq[i] = s.seq
                geo[i] = s.geodetic
                self._last_vel[i] = ned_to_enu(s.velocity_ned)
        if fresh.any():
            pos[fresh] = geodetic_to_enu(self._origin, geo[fresh])
        moved = np.where(
            fresh & ~np.isnan(self._last_pos[:, 0]),
            np.linalg.norm(pos - np.nan_to_num(self._last_pos), axis=1),
            0.0,
        )
        self.path_lengths += moved
        self._last_pos = pos
        return pos, fresh, age

    # -- the sequence ---------------------------------------------------------------------
    async def run(self) -> FlightResult:
        """Fly; returns the result of a flight that ended with everyone safe, or raises a
        :class:`FlightError` (with the vehicles already up landed)."""
        self.started = time.monotonic()
        self.watchdog.start()
        with realtime(self.realtime_priority, self.watchdog):
            return await self._run()

    async def _run(self) -> FlightResult:
        pump = asyncio.create_task(self._pump())
        self._task = asyncio.create_task(self._sequence())
        outcome: FlightOutcome = "arrived"
        detail, code = "", EXIT_OK
        try:
            try:
                outcome, detail = await self._task
            except Abort as a:
                outcome, detail, code = await self._abort(a)
            except asyncio.CancelledError:
                if self._signal is None:
                    raise
                outcome, detail, code = await self._abort(self._signal_abort())
            except FlightError as e:
                self.event(f"error: {e}", ERROR)
                await self._land_airborne()
                raise
        finally:
            self.watchdog.stop()
            if self._side_tasks:  # best effort: a lost link rarely answers in time
                _, late = await asyncio.wait(self._side_tasks, timeout=SIDE_TASK_WAIT_S)
                for task in late:
                    task.cancel()
            pump.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await pump
            self.drain_log()
        return self._result(outcome, detail, code)

    def _signal_abort(self) -> Abort:
        assert self._signal is not None
        name = "SIGINT" if self._signal == EXIT_SIGINT else "SIGTERM"
        return Abort(f"interrupted by {name}", code=self._signal)

    async def _pump(self) -> None:
        """Log and view between ticks (preflight, take-off, landing)."""
        last_view = 0.0
        while True:
            await asyncio.sleep(2 * POLL_S)
            if not self._ticking:
                self.drain_log()
                self.positions()
            now = time.monotonic()
            if self.view is not None and now - last_view >= VIEW_PERIOD_S:
                last_view = now
                self.view(self.snapshot(now))

    def snapshot(self, now: float | None = None) -> FlightSnapshot:
        """The flight as it stands, frozen (for views)."""
        now = time.monotonic() if now is None else now
        vehicles = []
        for i, link in enumerate(self.links):
            s = link.state
            vehicles.append(
                VehicleSnapshot(
                    id=self.ids[i],
                    system_id=link.system_id,
                    mode=s.mode,
                    armed=s.armed,
                    in_air=s.in_air,
                    position=s.sample.enu if s.sample is not None else (math.nan,) * 3,
                    to_target=float(self.target_distance[i]),
                    setpoints_sent=link.setpoints_sent,
                    link_age=s.link_age(now),
                    commanded=bool(self.commanded[i]),
                    lost=i in self.lost,
                    said=s.statustexts[-1].strip() if s.statustexts else None,
                )
            )
        return FlightSnapshot(
            mission=self.mission.name,
            phase=self.phase,
            elapsed=now - self.started,
            vehicles=tuple(vehicles),
            last_event=self.events[-1] if self.events else None,
        )

    async def _sequence(self) -> tuple[FlightOutcome, str]:
        await self._preflight()
        await self._arm_and_take_off()
        await self._start_offboard()
        self.phase = "form-up"
        self.event("forming up on the starts")
        starts = self.mission.starts
        await self._fly_to(starts, self.limits.form_up, "form-up", gate=self._formed_up)
        self.phase = "mission"
        self.event(log_events.MISSION_START)
        await self._mission()
        errs = self.arrival_errors
        assert errs is not None
        self.event(
            f"{log_events.ARRIVED}: leader {errs[self.leader]:.2f} m from the goal, worst follower "
            f"{float(np.max(errs[self.is_follower], initial=0.0)):.2f} m from its slot"
        )
        policy = self.flight.on_arrival
        await self._finish(policy, range(self.n))
        return "arrived", f"on_arrival {policy}"

    def _formed_up(self, at_starts: bool) -> bool:
        """Form-up is complete: every vehicle at its start. (The onboard flight also asks
        its peers.)"""
        return at_starts

    def _arrived(self, held: bool) -> bool:
        """The mission is complete: leader and followers within their tolerances for
        ``arrival_hold_s``. (The onboard flight's followers go by the leader's word.)"""
        return held

    def climbed(self, i: int, target: float) -> bool:
        """Vehicle ``i``'s take-off is complete: in the air and climbed to ``target``, or
        to the altitude floor where its autopilot ended its own climb lower (form-up climbs
        the rest in offboard)."""
        link = self.links[i]
        s = link.state
        z = s.sample.enu[2] if s.sample is not None else -math.inf
        if s.landed_state != LANDED_STATE_IN_AIR:
            return False
        if z >= target - TAKEOFF_TOLERANCE:
            return True
        own = link.autopilot.takeoff_mode
        floor = self.ground + self.flight.min_altitude
        return own is not None and s.mode != own and z >= min(target, floor)

    async def _all(self, what: Callable[[int], Awaitable[None]], idx: Sequence[int]) -> None:
        """Run ``what(i)`` for every vehicle at once; the first failure (by vehicle order) is
        raised once all are done."""
        results = await asyncio.gather(*(what(i) for i in idx), return_exceptions=True)
        for r in results:
            if isinstance(r, BaseException):
                raise r

    async def _preflight(self) -> None:
        self.phase = "preflight"
        ready = self.limits.ready or self.flight.ready_timeout_s
        await self._all(lambda i: self.links[i].wait_ready(ready), range(self.n))
        # Each vehicle's barrier plans with its own autopilot's response, known by now.
        self.law = SetpointLaw.for_mission(
            self.mission, [link.autopilot.lag for link in self.links]
        )
        self.motion = self.law.start_motion(self.period, self.sent_here)
        self.response = ResponseFit.start(self.law.lags, self.period, self.sent_here)
        pos, _, _ = self.positions()
        for i in range(self.n):
            for k in range(i):
                gap = geometry.vector_length(pos[i] - pos[k])
                if gap < self.flight.min_separation:
                    raise FlightError(
                        f"stands {gap:.2f} m from {self.ids[k]}, closer than "
                        f"flight.min_separation {self.flight.min_separation:g} m",
                        vehicle=self.ids[i],
                    )
        clear = geometry.min_clearance(pos, self.obstacles)
        for i in range(self.n):
            if clear[i] < self.mission.planner.vehicle_radius:
                raise FlightError("stands inside an obstacle", vehicle=self.ids[i])
        self._takeoff_alt = np.maximum(self.mission.starts[:, 2] - pos[:, 2], 0.0)

        async def params(i: int) -> None:
            link = self.links[i]
            v = self.mission.vehicles[i]
            ap = link.autopilot
            await link.set_params(
                ap.failsafe_params(
                    self.flight, v.home_xy, self.ground, self.flight.controller_system_id
                )
                + ap.takeoff_params(float(self._takeoff_alt[i]))
            )
            await link.request_rates(self.rate_hz)

        await self._all(params, range(self.n))
        self._params_written = time.monotonic()
        self.event(
            f"preflight ok: {self.n} vehicle(s) ready, failsafes set "
            f"(on_abort {self.flight.on_abort}), positions at {self.rate_hz:g} Hz"
        )

    async def _arm_and_take_off(self) -> None:
        self.phase = "arm"
        await self._all(lambda i: self.links[i].arm(), range(self.n))
        self.event("armed")
        self.phase = "take-off"
        # PX4's navigator may take off to a stale MIS_TAKEOFF_ALT written less than ~1 s
        # before (docs/design.md §5): the parameters settle first.
        await asyncio.sleep(max(0.0, self._params_written + PARAM_SETTLE_S - time.monotonic()))
        starts = self.mission.starts
        pos, _, _ = self.positions()

        async def up(i: int) -> None:
            link = self.links[i]
            target = float(pos[i, 2] + self._takeoff_alt[i])
            await link.takeoff(float(self._takeoff_alt[i]))
            if not await poll_until(lambda: self.climbed(i, target), self.limits.takeoff):
                s = link.state
                z = s.sample.enu[2] if s.sample is not None else -math.inf
                raise FlightTimeoutError(
                    "take-off",
                    self.limits.takeoff,
                    vehicle=self.ids[i],
                    detail=f"at z = {z:.1f} m of {starts[i, 2]:g} m, mode {s.mode}",
                )

        await self._all(up, range(self.n))
        self.event("airborne")

    async def _start_offboard(self) -> None:
        self.phase = "offboard"

        async def start(i: int) -> None:
            await self.links[i].start_offboard()
            self.commanded[i] = True

        await self._all(start, range(self.n))
        self.event("offboard: streaming setpoints")

    async def _mission(self) -> None:
        inside_since: float | None = None
        goal = self.mission.goal_array
        tol_goal, tol_slot = self.flight.goal_tolerance, self.flight.slot_tolerance
        hold_s = self.flight.arrival_hold_s

        def done(pos: FloatArray, now: float) -> bool:
            nonlocal inside_since
            errs = self.law.formation_errors(pos)
            errs[self.leader] = geometry.vector_length(pos[self.leader] - goal)
            ok = errs[self.leader] <= tol_goal and bool(np.all(errs[self.is_follower] <= tol_slot))
            if not ok:
                inside_since = None
            elif inside_since is None:
                inside_since = now
            held = inside_since is not None and now - inside_since >= hold_s
            if self._arrived(held):
                self.arrival_errors = errs
                return True
            return False

        await self._loop(None, done, self.limits.mission, "mission")

    async def _fly_to(
        self,
        targets: FloatArray,
        within: float,
        what: str,
        who: Sequence[int] | None = None,
        *,
        settle: bool = False,
        gate: Callable[[bool], bool] | None = None,
    ) -> None:
        """Every vehicle of ``who`` to its explicit target (the others keep theirs: where
        they are); with ``settle``, also slowed to :data:`SETTLED_SPEED` there; with
        ``gate``, done when ``gate(all there)`` says so."""
        active = np.zeros(self.n, dtype=bool)
        active[list(range(self.n) if who is None else who)] = True

        def done(pos: FloatArray, now: float) -> bool:
            d = np.linalg.norm(pos - targets, axis=1)
            there = bool(np.all(d[active] <= WAYPOINT_TOLERANCE)) and (
                not settle or all(self._settled(int(i), targets[i]) for i in np.flatnonzero(active))
            )
            return there if gate is None else gate(there)

        await self._loop(targets, done, within, what)

    async def _loop(
        self,
        targets: FloatArray | None,
        done: Callable[[FloatArray, float], bool],
        within: float,
        what: str,
    ) -> None:
        """Tick at ``rate_hz`` until ``done`` (or raise :class:`Abort`)."""
        state: PlannerState = self.planner.initial_state()
        self._plan_fresh = FreshSamples(self.n, self.mission.planner.step)
        start = time.monotonic()
        k = 0
        self._sent_at = None
        self._ticking = True
        self.watchdog.arm()
        try:
            while True:
                scheduled = start + k * self.period
                now = time.monotonic()
                if now - scheduled > self.period:  # fell behind: skip, do not burst
                    k = int((now - start) / self.period)
                    scheduled = start + k * self.period
                self._jitter.append(now - scheduled)
                state = self._tick(targets, state, now)
                pos = self._last_pos
                if done(pos, now):
                    return
                if now - start > within:
                    raise Abort(f"{what} not complete within {within:g} s")
                k += 1
                delay = start + k * self.period - time.monotonic()
                await asyncio.sleep(max(delay, 0.0))
        finally:
            self.watchdog.disarm()
            self._ticking = False

    def _tick(self, targets: FloatArray | None, state: PlannerState, now: float) -> PlannerState:
        if self._signal is not None:
            raise self._signal_abort()
        if self.watchdog.tripped:
            stall = (self.watchdog.tripped_at or now) - (self.watchdog.stall_started or now)
            raise Abort(
                f"watchdog: control loop stalled (tripped {stall:.2f} s after a missed tick)"
            )
        laps = self.laps
        laps.start()
        pos, fresh, age = self.positions()
        self._age.extend(age[self.commanded].tolist())
        laps.lap("positions")
        fault = vehicle_faults(
            [link.state for link in self.links],
            [link.autopilot.commanded_mode for link in self.links],
            self.commanded,
            now,
            self.watch,
        )
        if fault is not None:
            raise fault
        flying = self.commanded.copy()
        gap, fault = separation_fault(pos, flying, self.watch)
        self.min_separation = min(self.min_separation, gap)
        if fault is not None:
            raise fault
        laps.lap("failsafes")
        tick_targets = targets
        if targets is not None:
            tick_targets = np.where(self.commanded[:, None], targets, pos)
        plan_fresh = self._plan_fresh(pos, fresh)  # new, and a planner step d away (§4.10)
        try:
            cmds, state = self.planner.step(
                FleetState(pos, fresh=plan_fresh, targets=tick_targets), state
            )
        except Exception as e:
            raise Abort(f"planner error: {type(e).__name__}: {e}") from e
        if not (np.all(np.isfinite(cmds.direction)) and np.all(np.isfinite(cmds.goal_distance))):
            bad = [self.ids[i] for i in np.flatnonzero(~np.isfinite(cmds.direction).all(axis=1))]
            raise Abort(f"planner output not finite (for {', '.join(bad) or 'the fleet'})")
        for ev in cmds.events:
            self.event(f"{log_events.PLANNER} {self.ids[ev.drone]} {ev.kind} {ev.detail}")
        laps.lap("planner")
        self.targets = cmds.targets
        self.target_distance = cmds.goal_distance
        self._late = 0.0
        if self._sent_at is not None:  # a late tick: the vehicles flew on meanwhile
            late = now - self._sent_at - self.period
            if late > LATE_TICK_S:
                self._late = float(np.float32(late))  # as the log records it (float32)
                self.motion = self.motion.later(self._late)
                self.response = self.response.later(self._late)
        self._refit(fresh)
        if targets is None:
            v = self.law.mission(
                cmds, pos, self.setpoint, self.period, self.commanded, self.motion,
                leader_velocity=self._measured_velocity(self.leader),
            )  # fmt: skip
            followers = self.is_follower & self.commanded
            if followers.any():
                # to the slots the planner flies them to (narrowed past obstacles) and to
                # the mission's own
                self._formation_errors.append(cmds.goal_distance[followers].copy())
                errs = self.law.formation_errors(pos)[followers]
                self._slot_errors.append(errs)
                self.max_formation_error = max(self.max_formation_error, float(errs.max()))
        else:
            v = self.law.explicit(
                cmds, pos, self.setpoint, self.period, self.commanded, self.motion
            )
        v[~self.commanded] = 0.0
        if not np.all(np.isfinite(v)):
            raise Abort("setpoint not finite")
        laps.lap("setpoint law")
        rows, yaws = v.tolist(), self.yaw.tolist()  # Python floats: no numpy scalars a vehicle
        for i in np.flatnonzero(self.commanded).tolist():
            yaws[i] = yaw_degrees(rows[i], yaws[i], self.flight)
            self.links[i].send_velocity(enu_to_ned(rows[i]), yaws[i])
        self.yaw[:] = yaws
        self._sent_at = time.monotonic()
        self._to_sent.append(self._sent_at - now)
        laps.lap("setpoints out")
        if flying.any():  # statistics: after the setpoints are out
            clear = geometry.min_clearance(pos[flying], self.obstacles)
            self.min_clearance = min(self.min_clearance, float(clear.min()))
        sent = v.astype(np.float32).astype(float)  # what the autopilots got (and the log has)
        self.setpoint = sent
        self.motion = self.motion.sent(sent)
        self.response = self.response.sent(sent)
        self._setpoint_counts += self.commanded
        self.ticks += 1
        self.watchdog.beat()
        laps.lap("statistics")
        if self.tlog is not None:
            self._log_tick(v, cmds)
        laps.lap("tlog records")
        self.drain_log()
        laps.lap("tlog telemetry")
        if self.on_tick is not None:
            self.on_tick(self)
        return state

    def _refit(self, fresh: np.ndarray) -> None:
        """Takes this tick's fresh velocities into the fit of each commanded vehicle's lag
        (:mod:`apf_mav.control.response`); where the fit changes, the barrier plans with the
        new one from this tick on."""
        self.response = self.response.observed(self._last_vel, fresh & self.commanded)
        tau = self.response.tau
        changed = np.flatnonzero(tau != self.motion.tau)
        self._refitted = changed.tolist()
        if not len(changed):
            return
        self.motion = self.motion.with_tau(tau)
        factor = self.response.factor
        for i in self._refitted:  # an event when it moved by ANNOUNCE_FACTOR since the last
            if abs(factor[i] - self._announced[i]) < ANNOUNCE_FACTOR and factor[i] != 1.0:
                continue
            self._announced[i] = factor[i]
            model = self.law.lags[i].tau
            self.event(  # ASCII: a ground station shows each 50-byte chunk on its own
                f"{log_events.BARRIER} {self.ids[i]} follows its setpoints with tau "
                f"{tau[i]:.2f} s (its autopilot's model: {model:.2f} s); planned with that"
            )

    def _log_tick(self, v: FloatArray, cmds: Commands) -> None:
        tlog = self.tlog
        assert tlog is not None
        # before the setpoints, every tick (0 when on time): replan reads it as this tick's
        tlog.named_value(LATE_TICK_DIAGNOSTIC, self._late)
        factor = self.response.factor
        for i in self._refitted:  # before the setpoints too, when it changed
            tlog.named_value(f"{LAG_DIAGNOSTIC}{self.links[i].system_id}", float(factor[i]))
        rows, yaws = v.tolist(), self.yaw.tolist()
        goal, escape = cmds.goal_distance.tolist(), cmds.escape.astype(float).tolist()
        speed = np.linalg.norm(v, axis=1).tolist()
        for i in np.flatnonzero(self.commanded & self.flown).tolist():
            sid = self.links[i].system_id
            tlog.setpoint(sid, enu_to_ned(rows[i]), math.radians(yaws[i]))
            tlog.debug_vect(f"{GOAL_DISTANCE_DIAGNOSTIC}{sid}", goal[i], escape[i], speed[i])
        if math.isfinite(self.min_separation):
            tlog.named_value("min_sep", self.min_separation)
        tlog.named_value("form_err", self.max_formation_error)
        if self.ticks % max(1, int(self.rate_hz)) == 0:
            tlog.heartbeat()

    # -- endings --------------------------------------------------------------------------
    async def _abort(self, a: Abort) -> tuple[FlightOutcome, str, int]:
        """Everyone still commanded holds (zero velocity), the lost ones are sent zero and
        HOLD (or LAND) on a best-effort basis, then ``on_abort`` (or ``a.policy``)."""
        self.phase = "abort"
        self._ticking = False
        self.event(f"{log_events.ABORT}: {a.reason}", CRITICAL)
        for i in range(self.n):
            self.links[i].emergency_zero()
        self.setpoint[:] = 0.0
        policy: Policy = a.policy or self.flight.on_abort
        lost = set(a.lost)
        self.lost |= lost
        for i in lost:
            self.commanded[i] = False
        # Lost links get HOLD / LAND on a best-effort basis; a vehicle that left the mode on
        # its own (a pilot, an autopilot failsafe) is not commanded at all any more.
        for i in sorted(lost - set(a.abandoned)):
            self._side_tasks.add(asyncio.create_task(self._best_effort(i, policy)))
        try:
            if policy != "hold":  # holding on the autopilot brakes at once; else hover first
                await asyncio.sleep(ABORT_HOLD_S)
            healthy = [i for i in range(self.n) if i not in self.lost]
            await self._finish(policy, healthy)
        except Abort as again:
            self.event(f"abort during abort: {again.reason}; landing everyone", CRITICAL)
            await self._land_airborne()
        except asyncio.CancelledError:
            self.event("second signal: leaving every vehicle holding", CRITICAL)
            for i in range(self.n):
                self.links[i].emergency_zero()
                if self.links[i].state.in_air:
                    self.held.setdefault(i, "a second signal: left holding at once")
        outcome: FlightOutcome = (
            "interrupted" if a.code in (EXIT_SIGINT, EXIT_SIGTERM) else "aborted"
        )
        return outcome, a.reason, a.code

    async def _best_effort(self, i: int, policy: Policy) -> None:
        link = self.links[i]
        with contextlib.suppress(Exception):
            async with asyncio.timeout(BEST_EFFORT_S):
                if policy == "hold":
                    await link.hold()
                else:
                    await link.land()

    async def _finish(self, policy: Policy, who: Sequence[int]) -> None:
        who = [i for i in who if self.links[i].state.in_air]
        if not who:
            return
        if policy == "hold":
            self.phase = "hold"
            await self._all(self._hold, who)
            modes = sorted({self.links[i].autopilot.hold_mode for i in who})
            for i in who:
                self.held.setdefault(i, "holding, as the mission's policy says")
            self.event(f"holding: vehicles left hovering in {' / '.join(modes)}")
            return
        if policy == "return":
            self.phase = "return"
            await self._return(who)
            self.phase = "landing"
            await self._land(who)
            return
        await self._land_in_columns(who)

    async def _land_in_columns(self, who: Sequence[int]) -> None:
        """Land in place, a column bottom first: landing must not bring a vehicle down onto
        another one below it (an abort: preflight refuses on_arrival land for shared
        columns), so a vehicle above another holds until the one below is down."""
        remaining = list(who)
        while remaining:
            above = set(self._above_another(remaining))
            going = [i for i in remaining if i not in above]
            waiting = [i for i in remaining if i in above]
            if not going:
                # What is below does not land (a lost vehicle): these stay holding.
                names = ", ".join(self.ids[i] for i in waiting)
                for i in waiting:
                    self.held[i] = "above a vehicle that did not land"
                self.event(f"left holding above a vehicle that did not land: {names}", WARNING)
                return
            if waiting:
                names = ", ".join(self.ids[i] for i in waiting)
                self.event(f"holding until the vehicle below has landed: {names}", WARNING)
                await self._all(self._hold, [i for i in waiting if self.commanded[i]])
            self.phase = "landing"
            await self._land(going)
            remaining = waiting

    def _above_another(self, who: Sequence[int]) -> list[int]:
        """The vehicles of ``who`` with another airborne vehicle below them, closer than
        ``min_separation`` horizontally."""
        pos, _, _ = self.positions()
        airborne = [k for k in range(self.n) if self.links[k].state.in_air]
        out = []
        for i in who:
            for k in airborne:
                if k == i or np.isnan(pos[k, 0]) or np.isnan(pos[i, 0]):
                    continue
                flat = float(np.hypot(*(pos[i, :2] - pos[k, :2])))
                if flat < self.flight.min_separation and pos[k, 2] < pos[i, 2]:
                    out.append(i)
                    break
        return out

    async def _hold(self, i: int) -> None:
        self.commanded[i] = False
        await self.links[i].hold()

    def _layer_order(self, pos: FloatArray, who: Sequence[int]) -> list[int]:
        """The returning vehicles, highest first: the order of their layers."""
        return sorted(who, key=lambda i: -pos[i, 2])

    async def _return(self, who: Sequence[int]) -> None:
        """Each vehicle to its own altitude layer, over to above its home, on the planner."""
        pos, _, _ = self.positions()
        fence = self.flight.geofence
        fence_top = fence.max[2] - LAYER_MARGIN if fence is not None else math.inf
        floor = self.ground + self.flight.min_altitude + LAYER_MARGIN
        order = self._layer_order(pos, who)
        top = min(float(max(pos[i, 2] for i in who)), fence_top)
        layers = {i: top - r * LAYER_SPACING for r, i in enumerate(order)}
        lowest = min(layers.values())
        if lowest < floor:
            layers = {i: z + floor - lowest for i, z in layers.items()}
        self.event("return: layers " + ", ".join(f"{self.ids[i]} {layers[i]:.1f} m" for i in order))
        targets = pos.copy()
        for i in who:
            targets[i, 2] = layers[i]
        await self._fly_to(targets, self.limits.return_leg, "return (layers)", who)
        for i in who:
            hx, hy = self.mission.vehicles[i].home_xy
            targets[i, :2] = (hx, hy)
        await self._fly_to(targets, self.limits.return_leg, "return (home)", who, settle=True)
        self.event("return: above the homes")

    async def _land(self, who: Sequence[int]) -> None:
        async def down(i: int) -> None:
            self.commanded[i] = False
            await self.links[i].land()

        await self._all(down, who)
        self.event("landing")
        pos, _, _ = self.positions()
        height = float(np.nanmax(pos[list(who), 2]) - self.ground) if who else 0.0
        within = max(self.limits.landing, height / LAND_SPEED_MIN + LAND_SLACK_S)
        if not await self._until_down(who, within):
            up = [self.ids[i] for i in who if self.links[i].state.in_air]
            raise FlightTimeoutError(
                "landing", within, detail=f"still in the air: {', '.join(up) or 'none'}"
            )
        self.event("landed and disarmed")

    async def _until_down(self, who: Sequence[int], within: float) -> bool:
        """Wait until every vehicle of ``who`` is on the ground and disarmed (False: not
        within ``within`` s)."""

        def down() -> bool:
            return not any(self.links[i].state.in_air or self.links[i].state.armed for i in who)

        return await poll_until(down, within)

    async def _land_airborne(self) -> None:
        """After an error before or during the mission: land whoever is up."""
        up = [i for i in range(self.n) if self.links[i].state.in_air]
        on_ground = [i for i in range(self.n) if self.links[i].state.armed and i not in up]
        for i in up:
            self.links[i].emergency_zero()

        async def disarm(i: int) -> None:
            with contextlib.suppress(FlightError):
                await self.links[i].disarm()

        await asyncio.gather(*(disarm(i) for i in on_ground))
        if not up:
            return

        async def down(i: int) -> None:
            self.commanded[i] = False
            with contextlib.suppress(FlightError):
                await self.links[i].land()

        await asyncio.gather(*(down(i) for i in up))
        self.event("landing the vehicles already up: " + ", ".join(self.ids[i] for i in up))
        await self._until_down(up, self.limits.landing)

    def _result(self, outcome: FlightOutcome, detail: str, code: int) -> FlightResult:
        def arr(x: list[float]) -> FloatArray:
            out: FloatArray = np.asarray(x, dtype=float)
            return out

        elapsed = time.monotonic() - self.started
        return FlightResult(
            outcome=outcome,
            detail=detail,
            exit_code=code,
            duration_s=elapsed,
            ids=self.ids,
            path_lengths=self.path_lengths.copy(),
            min_clearance=self.min_clearance,
            min_separation=self.min_separation,
            max_formation_error=self.max_formation_error,
            formation_stats=_stats(self._formation_errors),
            mission_slot_stats=_stats(self._slot_errors),
            arrival_errors=self.arrival_errors,
            tlog=self.tlog.path if self.tlog is not None else None,
            final_states=[
                VehicleEnd(
                    ln.state.mode,
                    ln.state.armed,
                    ln.state.in_air,
                    ln.autopilot.doing(ln.state.view(), ln.state.in_air),
                )
                for ln in self.links
            ],
            events=list(self.events),
            held={self.ids[i]: why for i, why in self.held.items()},
            ticks=self.ticks,
            tick_jitter=arr(self._jitter),
            tick_to_sent=arr(self._to_sent),
            position_age=arr(self._age),
            setpoints=self._setpoint_counts.copy(),
            stage_s=dict(self.laps.total),
            telemetry_s=sum(link.telemetry_s for link in self.links),
        )


def _stats(samples: list[FloatArray]) -> tuple[float, float, float] | None:
    """(mean, p95, max) of every sample pooled; None without any."""
    return formation.error_stats(np.concatenate(samples)) if samples else None
