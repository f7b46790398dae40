"""``apf-mav fly``: the formation flown for real, one planner tick for the whole fleet.

The sequence (DESIGN.md §3, issue 4)::

    connect ─ preflight ─ arm ─ take off ─ offboard ─ form up ─ mission ─ on_arrival
                                                       │          │        hold | land | return
                                                       └── any failsafe ──> hold ─ on_abort

Every tick (``flight.rate_hz``) reads every vehicle's last position sample, checks the
failsafes, runs :meth:`Planner.step` once for the whole fleet, turns the directions into
velocity setpoints (:func:`velocity_commands`: cruise speed, slow-down near the target,
followers catching up to ``max_speed``, acceleration-limited, then ``min_altitude`` and the
geofence enforced on every command) and hands them to MAVSDK. A :class:`Watchdog` thread
outside the event loop zeroes every velocity if a tick is missed by more than
:data:`WATCHDOG_GRACE_S` (MAVSDK re-sends the last setpoint by itself, so a stalled loop
would otherwise leave the fleet flying) and the flight aborts.

Failsafes, each leading to "everyone still commanded holds, then ``on_abort``":

- a vehicle's telemetry older than ``link_timeout_s`` (the leader too: followers hold);
- a vehicle that left the commanded mode without being told (pilot, autopilot failsafe):
  no longer commanded, counted as lost;
- GPS lost, or battery below :data:`BATTERY_ABORT` (the mission schema has no threshold of
  its own; 15 % is PX4's default ``BAT_LOW_THR`` warning level);
- a planner exception or non-finite output; the watchdog; SIGINT / SIGTERM (exit 130/143);
- separation below ``min_separation``: all hold, and nothing more (moving is the danger).

Errors before the mission (not ready, arming denied, offboard rejected, take-off timeout)
land whoever is already up and raise a one-line :class:`FlightError` naming the vehicle.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from apf_mav import geometry
from apf_mav.errors import FlightError
from apf_mav.geometry import FloatArray, Obstacles
from apf_mav.link import MavsdkFleet, Record, VehicleLink, enu_to_ned, to_enu
from apf_mav.mission import FlightConfig, Mission
from apf_mav.planner import Commands, FleetState, Planner, PlannerState
from apf_mav.preflight import check_flyable
from apf_mav.tlog import TlogWriter

if TYPE_CHECKING:
    from rich.console import Console

__all__ = [
    "Flight",
    "FlightLimits",
    "FlightResult",
    "Watchdog",
    "add_fly_parser",
    "fly",
    "velocity_commands",
]

#: Acceleration limit of the setpoints (m/s²).
ACCEL_LIMIT = 3.0
#: Deceleration the slow-down profile plans with (m/s²): speed ≤ √(2·a·ρ).
DECEL = 1.5
#: Near its target a vehicle's speed is at most this gain × distance (1/s).
FINISH_GAIN = 1.0
#: A follower's feed-forward share of the leader's speed reaches 1 at this fraction of
#: ``slot_tolerance`` from its slot; on top of it comes CATCH_GAIN × its error.
CATCH_RADIUS_SHARE = 0.5
CATCH_GAIN = 1.0
#: The leader waits for a follower far out of its slot: its speed falls linearly from 1 at
#: LEADER_WAIT_FROM × ``slot_tolerance`` to LEADER_WAIT_FLOOR, LEADER_WAIT_SPAN × (1 −
#: floor) slot tolerances further. Followers detour round obstacles (their paths are up to a
#: third longer, offline too) and fly up to max_speed to catch up, so the leader only slows.
LEADER_WAIT_FROM = 4.0
LEADER_WAIT_SPAN = 8.0
LEADER_WAIT_FLOOR = 0.8
#: The velocity barrier (:func:`safety_barrier`). The planner's collision guard plans steps
#: of ``planner.step`` on ideal kinematics; a vehicle moves speed/rate_hz per tick and lags
#: its setpoint, so the flight keeps its own margin at the velocity level: toward an obstacle
#: at most (clearance − keep) / BARRIER_TIME_S with keep = vehicle_radius + OBSTACLE_MARGIN,
#: and away from it where it is closer than keep; between two vehicles the same with keep =
#: min_separation + SEPARATION_MARGIN, each vehicle taking half. The approach this allows is
#: a first-order one with time constant BARRIER_TIME_S, in series with the airframe's own
#: velocity lag τ: it does not overshoot for BARRIER_TIME_S ≥ 4τ. At 0.5 s, PX4-like lag
#: (τ = 0.35 s, the mock's default airframe) took followers to 0.17 m of a cylinder.
BARRIER_TIME_S = 1.5
OBSTACLE_MARGIN = 0.3
SEPARATION_MARGIN = 0.3
BARRIER_PASSES = 4
#: Altitude floor and geofence: the velocity toward a limit is at most (distance / this) (s).
LIMIT_LOOKAHEAD_S = 1.0
#: The watchdog zeroes velocities when no tick has ended for a period plus this (s).
WATCHDOG_GRACE_S = 0.2
#: ... and commands HOLD itself when the loop stays silent this long after tripping (s).
WATCHDOG_HOLD_S = 2.0
#: Seconds the flight waits at its end for the best-effort HOLD / LAND sent to lost vehicles.
SIDE_TASK_WAIT_S = 2.0
#: Seconds everyone streams zero velocity (hovers) before on_abort.
ABORT_HOLD_S = 0.5
#: Altitude layers of ``return``: spacing (m) and the margin kept under the geofence top.
LAYER_SPACING = 3.0
#: A vehicle is "at" an explicit target (form-up, return legs) within this of it (m).
WAYPOINT_TOLERANCE = 0.5
#: Python's GIL switch interval while flying (s; the default is 5 ms). MAVSDK's callback
#: threads parse every vehicle's telemetry in Python; with the default a tick waiting for
#: the GIL behind a burst of 50 vehicles' positions waits up to 5 ms more.
GIL_SWITCH_INTERVAL_S = 0.001
#: Battery fraction below which the flight aborts (PX4's default BAT_LOW_THR).
BATTERY_ABORT = 0.15
#: The slowest descent the landing timeout allows for (m/s).
LAND_SPEED_MIN = 0.5
#: Exit codes.
EXIT_OK, EXIT_ERROR, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 130, 143


@dataclass(frozen=True)
class FlightLimits:
    """Timeouts (s) of the phases; tests shorten them."""

    ready: float = 30.0
    takeoff: float = 40.0
    form_up: float = 60.0
    mission: float = 600.0
    return_leg: float = 300.0
    landing: float = 90.0


@dataclass
class FlightResult:
    """What a flight did: outcome, figures, the log."""

    outcome: str  # "arrived" | "aborted" | "interrupted"
    detail: str
    exit_code: int
    duration_s: float
    ids: tuple[str, ...]
    path_lengths: FloatArray
    min_clearance: float
    min_separation: float
    max_formation_error: float
    arrival_errors: FloatArray | None
    tlog: Path | None
    final_states: list[tuple[str, bool, bool]]  # mode, armed, in air
    events: list[str] = field(default_factory=list)
    ticks: int = 0
    tick_jitter: FloatArray = field(default_factory=lambda: np.zeros(0))
    tick_to_sent: FloatArray = field(default_factory=lambda: np.zeros(0))
    position_age: FloatArray = field(default_factory=lambda: np.zeros(0))
    setpoints: FloatArray = field(default_factory=lambda: np.zeros(0))


class Abort(Exception):  # noqa: N818 - a control-flow signal, not an error
    """A failsafe fired: who is lost, why, and the policy (``None``: ``on_abort``)."""

    def __init__(
        self,
        reason: str,
        lost: Sequence[int] = (),
        policy: str | None = None,
        code: int = 1,
        abandoned: Sequence[int] = (),
    ) -> None:
        super().__init__(reason)
        self.reason = reason
        self.lost = tuple(lost)
        self.abandoned = tuple(abandoned)
        self.policy = policy
        self.code = code


# --------------------------------------------------------------------------------------------
# Setpoints


def velocity_commands(
    commands: Commands,
    positions: FloatArray,
    previous: FloatArray,
    flight: FlightConfig,
    ground: float,
    dt: float,
    *,
    followers: np.ndarray | None,
    leader: int,
    formation_error: FloatArray | None = None,
    obstacles: Obstacles | None = None,
    vehicle_radius: float = 0.2,
    active: np.ndarray | None = None,
) -> FloatArray:
    """ENU velocity setpoints (n, 3) from one planner tick.

    Parameters
    ----------
    commands : the planner's output (directions, distances to the targets)
    positions : (n, 3) positions the tick planned on
    previous : (n, 3) the last setpoints (for the acceleration limit)
    followers : (n,) bool, followers flying their slots (``None``: every vehicle flies to an
        explicit target on its own, as in form-up and return)
    formation_error : (n,) followers' distance to their slots; the leader slows down while
        a follower is out of ``slot_tolerance``
    obstacles, vehicle_radius, active : for :func:`safety_barrier` (``active``: the vehicles
        commanded, the others are only kept away from)
    """
    rho = commands.goal_distance
    speed = np.minimum(flight.cruise_speed, np.sqrt(2.0 * DECEL * rho))
    speed = np.minimum(speed, FINISH_GAIN * rho)
    if followers is not None and followers.any():
        if formation_error is not None:
            worst = float(np.max(formation_error[followers], initial=0.0))
            tol = flight.slot_tolerance
            slow = 1.0 - (worst - LEADER_WAIT_FROM * tol) / (LEADER_WAIT_SPAN * tol)
            speed[leader] *= float(np.clip(slow, LEADER_WAIT_FLOOR, 1.0))
        lead = float(np.linalg.norm(previous[leader]))
        share = np.clip(rho / (CATCH_RADIUS_SHARE * flight.slot_tolerance), 0.0, 1.0)
        catch = np.minimum(flight.max_speed, lead * share + CATCH_GAIN * rho)
        speed = np.where(followers, catch, speed)
    v = commands.direction * speed[:, None]
    # acceleration limit
    dv = v - previous
    mag = np.linalg.norm(dv, axis=1)
    cap = ACCEL_LIMIT * dt
    scale = np.where(mag > cap, cap / np.maximum(mag, 1e-12), 1.0)
    v = previous + dv * scale[:, None]
    if obstacles is not None:
        v = safety_barrier(v, positions, obstacles, vehicle_radius, flight.min_separation, active)
    v = enforce_limits(v, positions, flight, ground)
    # no setpoint faster than max_speed
    mag = np.linalg.norm(v, axis=1)
    over = mag > flight.max_speed
    v[over] *= (flight.max_speed / mag[over])[:, None]
    return v


def safety_barrier(
    v: FloatArray,
    positions: FloatArray,
    obstacles: Obstacles,
    vehicle_radius: float,
    min_separation: float,
    active: np.ndarray | None = None,
) -> FloatArray:
    """The least change to ENU velocities (n, 3) that keeps every vehicle's approach to
    obstacles and to the other vehicles within the barrier (see BARRIER_TIME_S).

    Constraints ``v_i · n ≥ (keep − gap) / T`` (n the outward normal) are met by repeated
    projection, as the planner's guard does with steps.
    """
    n = len(positions)
    on = np.ones(n, dtype=bool) if active is None else active
    keep_o = vehicle_radius + OBSTACLE_MARGIN
    reach = keep_o + 3.0 * BARRIER_TIME_S * float(np.max(np.linalg.norm(v, axis=1), initial=0.0))
    idx: list[np.ndarray] = []  # per constraint: the vehicle, its unit normal, the least v·n
    units: list[FloatArray] = []
    least: list[FloatArray] = []
    if len(obstacles):
        pi, pj = geometry.dense_pairs(n, len(obstacles))
        dist, normal = geometry.clearance(positions, obstacles, pi, pj)
        near = (dist < reach) & on[pi]
        idx.append(pi[near])
        units.append(normal[near])
        least.append((keep_o - dist[near]) / BARRIER_TIME_S)
    keep_s = min_separation + SEPARATION_MARGIN
    if n > 1:
        diff = positions[:, None, :] - positions[None, :, :]
        d = np.linalg.norm(diff, axis=2)
        ii, kk = np.nonzero(np.triu(d < keep_s + 2.0, 1))
        if len(ii):
            u = diff[ii, kk] / np.maximum(d[ii, kk], 1e-9)[:, None]
            need = (keep_s - d[ii, kk]) / BARRIER_TIME_S
            share = np.where(on[ii] & on[kk], 0.5, 1.0) * need  # each takes half if both fly
            for a, sign, mask in ((ii, 1.0, on[ii]), (kk, -1.0, on[kk])):
                idx.append(a[mask])
                units.append(sign * u[mask])
                least.append(share[mask])
    if not idx:
        return v
    who = np.concatenate(idx)
    if len(who) == 0:
        return v
    U = np.concatenate(units)
    L = np.concatenate(least)
    out = v.copy()
    for _ in range(BARRIER_PASSES):
        dots = np.einsum("ij,ij->i", out[who], U)
        bad = np.flatnonzero(dots < L - 1e-9)
        if len(bad) == 0:
            break
        for r in bad.tolist():  # sequential: a correction changes the next row's dot
            i = int(who[r])
            dot = float(out[i] @ U[r])
            if dot < L[r] - 1e-9:
                out[i] += (L[r] - dot) * U[r]
    return out


def enforce_limits(
    v: FloatArray, positions: FloatArray, flight: FlightConfig, ground: float
) -> FloatArray:
    """Clamp ENU velocities (n, 3) so that nobody heads below ``ground + min_altitude`` or out
    of the geofence: toward a limit at most (distance to it) / :data:`LIMIT_LOOKAHEAD_S`,
    and straight back where it is already beyond it."""
    v = v.copy()
    lo = np.full(3, -np.inf)
    hi = np.full(3, np.inf)
    if flight.geofence is not None:
        lo[:] = flight.geofence.min
        hi[:] = flight.geofence.max
    lo[2] = max(lo[2], ground + flight.min_altitude)
    room_lo = (lo - positions) / LIMIT_LOOKAHEAD_S  # ≤ 0 inside: the most negative velocity
    room_hi = (hi - positions) / LIMIT_LOOKAHEAD_S  # ≥ 0 inside
    v = np.maximum(v, room_lo)
    v = np.minimum(v, np.maximum(room_hi, room_lo))
    return v


def yaw_degrees(v_enu: FloatArray, previous: float, flight: FlightConfig) -> float:
    """MAVLink yaw (degrees clockwise from north) for one setpoint: ``fixed`` keeps north;
    ``along_track`` faces the horizontal velocity (``yaw_ned = π/2 − ψ_enu``)."""
    if flight.yaw == "fixed":
        return 0.0
    if math.hypot(v_enu[0], v_enu[1]) < 0.3:
        return previous
    return math.degrees(math.pi / 2 - math.atan2(v_enu[1], v_enu[0])) % 360.0


# --------------------------------------------------------------------------------------------
# The watchdog


class Watchdog(threading.Thread):
    """Outside the event loop: zero every velocity when the loop misses a tick.

    The loop calls :meth:`beat` at the end of every tick while it streams setpoints
    (between :meth:`arm` and :meth:`disarm`). If no beat comes for ``period +
    WATCHDOG_GRACE_S``, this thread hands zero velocity to MAVSDK for every vehicle (from
    its own thread, through the synchronous plugin), marks itself :attr:`tripped` (the loop
    aborts when it wakes up), and after :data:`WATCHDOG_HOLD_S` more of silence commands
    HOLD on every vehicle itself.
    """

    def __init__(self, links: Sequence[VehicleLink], period: float) -> None:
        super().__init__(name="apf-mav-watchdog", daemon=True)
        self.links = list(links)
        self.period = period
        self._last = time.monotonic()
        self._armed = False
        self._stop = threading.Event()
        self.tripped_at: float | None = None
        self.stall_started: float | None = None
        self.held = False

    @property
    def tripped(self) -> bool:
        return self.tripped_at is not None

    def beat(self) -> None:
        self._last = time.monotonic()

    def arm(self) -> None:
        self._last = time.monotonic()
        self._armed = True

    def disarm(self) -> None:
        self._armed = False

    def stop(self) -> None:
        self._stop.set()

    def run(self) -> None:
        while not self._stop.wait(0.01):
            if not self._armed:
                continue
            now = time.monotonic()
            silent = now - self._last
            if self.tripped_at is None and silent > self.period + WATCHDOG_GRACE_S:
                for link in self.links:
                    link.emergency_zero()
                self.stall_started = self._last + self.period
                self.tripped_at = time.monotonic()
            elif (
                self.tripped_at is not None
                and not self.held
                and now - self.tripped_at > WATCHDOG_HOLD_S
                and self._last < self.tripped_at
            ):
                self.held = True
                for link in self.links:
                    link.emergency_hold()


# --------------------------------------------------------------------------------------------
# The flight


class Flight:
    """Fly ``mission`` with one link per vehicle (in the mission's vehicle order)."""

    def __init__(
        self,
        mission: Mission,
        links: Sequence[VehicleLink],
        *,
        rate_hz: float | None = None,
        tlog: TlogWriter | None = None,
        view: Callable[[Flight], None] | None = None,
        limits: FlightLimits | None = None,
        on_tick: Callable[[Flight], None] | None = None,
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
        self.ground = float(mission.ground or 0.0)
        assert mission.origin is not None  # check_flyable
        self._origin = mission.origin
        self.planner = Planner.from_mission(mission)
        self.obstacles = Obstacles.from_specs(mission.obstacles)
        self.leader = mission.leader_index
        self.is_follower = np.array([not v.is_leader for v in mission.vehicles])
        self.offsets = mission.slot_offsets
        self.records: list[Record] = []
        self.events: list[str] = []
        self.phase = "connect"
        self.lost: set[int] = set()
        self.commanded = np.zeros(self.n, dtype=bool)  # in offboard under our control
        self.setpoint = np.zeros((self.n, 3))  # last ENU velocity commanded
        self.yaw = np.zeros(self.n)
        self.targets = mission.starts.copy()
        self.target_distance = np.full(self.n, np.nan)
        self.bat_low = np.full(self.n, BATTERY_ABORT)
        self.watchdog = Watchdog(self.links, self.period)
        self.started = time.monotonic()
        self._signal: int | None = None
        self._ticking = False
        self._task: asyncio.Task[Any] | None = None
        self._side_tasks: set[asyncio.Task[None]] = set()
        self._last_seq = np.zeros(self.n, dtype=np.int64)
        self._plan_ref = np.full((self.n, 3), np.nan)
        self._last_pos = np.full((self.n, 3), np.nan)
        self.path_lengths = np.zeros(self.n)
        self.min_clearance = math.inf
        self.min_separation = math.inf
        self.max_formation_error = 0.0
        self.arrival_errors: FloatArray | None = None
        self.ticks = 0
        self._jitter: list[float] = []
        self._to_sent: list[float] = []
        self._age: list[float] = []
        self._sent_window: list[tuple[float, np.ndarray]] = []
        self._setpoint_counts = np.zeros(self.n)

    # -- bookkeeping ------------------------------------------------------------------------
    def event(self, text: str, severity: int = 6) -> None:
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
        self.event(f"signal: {'SIGINT' if code == EXIT_SIGINT else 'SIGTERM'} received", 4)
        if not self._ticking and self._task is not None:
            self._task.cancel()

    def positions(self) -> tuple[FloatArray, np.ndarray, FloatArray]:
        """(n, 3) last positions, (n,) fresh since the last call, (n,) sample ages (s)."""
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
        if fresh.any():
            pos[fresh] = to_enu(self._origin, geo[fresh])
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
        pump = asyncio.create_task(self._pump())
        self._task = asyncio.create_task(self._sequence())
        outcome, detail, code = "arrived", "", EXIT_OK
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
                self.event(f"error: {e}", 3)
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
            await asyncio.sleep(0.1)
            if not self._ticking:
                self.drain_log()
                self.positions()
            now = time.monotonic()
            if self.view is not None and now - last_view >= 0.25:
                last_view = now
                self.view(self)

    async def _sequence(self) -> tuple[str, str]:
        await self._preflight()
        await self._arm_and_take_off()
        await self._start_offboard()
        self.phase = "form-up"
        self.event("forming up on the starts")
        await self._fly_to(self.mission.starts, self.limits.form_up, "form-up")
        self.phase = "mission"
        self.event("mission: to the goal")
        await self._mission()
        errs = self.arrival_errors
        assert errs is not None
        self.event(
            f"arrived: leader {errs[self.leader]:.2f} m from the goal, worst follower "
            f"{float(np.max(errs[self.is_follower], initial=0.0)):.2f} m from its slot"
        )
        policy = self.flight.on_arrival
        await self._finish(policy, range(self.n))
        return "arrived", f"on_arrival {policy}"

    async def _all(self, what: Callable[[int], Awaitable[None]], idx: Sequence[int]) -> None:
        """Run ``what(i)`` for every vehicle at once; the first failure (by vehicle order) is
        raised once all are done."""
        results = await asyncio.gather(*(what(i) for i in idx), return_exceptions=True)
        for r in results:
            if isinstance(r, BaseException):
                raise r

    async def _preflight(self) -> None:
        self.phase = "preflight"
        await self._all(lambda i: self.links[i].wait_ready(self.limits.ready), range(self.n))
        pos, _, _ = self.positions()
        for i in range(self.n):
            for k in range(i):
                gap = float(np.linalg.norm(pos[i] - pos[k]))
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

        async def params(i: int) -> None:
            link = self.links[i]
            v = self.mission.vehicles[i]
            await link.set_params(
                link.autopilot.failsafe_params(self.flight, v.home_xy, self.ground)
            )
            await link.request_position_rate(self.rate_hz)

        await self._all(params, range(self.n))
        self.event(
            f"preflight ok: {self.n} vehicle(s) ready, failsafes set "
            f"(on_abort {self.flight.on_abort}), positions at {self.rate_hz:g} Hz"
        )

    async def _arm_and_take_off(self) -> None:
        self.phase = "arm"
        await self._all(lambda i: self.links[i].arm(), range(self.n))
        self.event("armed")
        self.phase = "take-off"
        starts = self.mission.starts
        pos, _, _ = self.positions()

        async def up(i: int) -> None:
            link = self.links[i]
            alt = float(starts[i, 2] - pos[i, 2])
            await link.takeoff(alt)
            end = time.monotonic() + self.limits.takeoff
            while True:
                s = link.state
                z = s.sample.enu[2] if s.sample is not None else -math.inf
                if s.in_air and s.mode == "HOLD" and z > starts[i, 2] - 1.0:
                    return
                if time.monotonic() > end:
                    raise FlightError(
                        f"take-off not complete within {self.limits.takeoff:g} s "
                        f"(at z = {z:.1f} m of {starts[i, 2]:g} m, mode {s.mode})",
                        vehicle=self.ids[i],
                    )
                await asyncio.sleep(0.05)

        await self._all(up, range(self.n))
        self.event("airborne at the start altitudes")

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
            errs = self._formation_errors(pos)
            errs[self.leader] = float(np.linalg.norm(pos[self.leader] - goal))
            ok = errs[self.leader] <= tol_goal and bool(np.all(errs[self.is_follower] <= tol_slot))
            if not ok:
                inside_since = None
                return False
            if inside_since is None:
                inside_since = now
            if now - inside_since >= hold_s:
                self.arrival_errors = errs
                return True
            return False

        await self._loop(None, done, self.limits.mission, "mission")

    def _formation_errors(self, pos: FloatArray) -> FloatArray:
        slots = pos[self.leader] + self.offsets
        errs: FloatArray = np.linalg.norm(pos - slots, axis=1)
        errs[self.leader] = 0.0
        return errs

    async def _fly_to(
        self, targets: FloatArray, within: float, what: str, who: Sequence[int] | None = None
    ) -> None:
        """Every vehicle of ``who`` to its explicit target (the others keep theirs: where
        they are)."""
        active = np.zeros(self.n, dtype=bool)
        active[list(range(self.n) if who is None else who)] = True

        def done(pos: FloatArray, now: float) -> bool:
            d = np.linalg.norm(pos - targets, axis=1)
            return bool(np.all(d[active] <= WAYPOINT_TOLERANCE))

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
        self._plan_ref = np.full((self.n, 3), np.nan)
        start = time.monotonic()
        k = 0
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
        pos, fresh, age = self.positions()
        self._age.extend(age[self.commanded].tolist())
        self._check_vehicles(now)
        flying = self.commanded.copy()
        if flying.sum() >= 2:
            self._check_separation(pos, flying)
        tick_targets = targets
        if targets is not None:
            tick_targets = np.where(self.commanded[:, None], targets, pos)
        # The planner's detectors and distance counters see a sample as fresh once the
        # vehicle has moved a planner step d since the last one: offline every step moves d,
        # while a vehicle accelerating from a hover moves millimetres per tick, and |ΔU| <
        # U_min would call it trapped (DESIGN.md §4.10: detectors on fresh samples only).
        ref = self._plan_ref
        moved = np.linalg.norm(pos - np.nan_to_num(ref), axis=1)
        plan_fresh = fresh & (np.isnan(ref[:, 0]) | (moved >= self.mission.planner.step))
        ref[plan_fresh] = pos[plan_fresh]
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
            self.event(f"planner: {self.ids[ev.drone]} {ev.kind} {ev.detail}")
        self.targets = cmds.targets
        self.target_distance = cmds.goal_distance
        ferr = None
        followers = None
        if targets is None:
            ferr = self._formation_errors(pos)
            followers = self.is_follower & self.commanded
            if followers.any():
                self.max_formation_error = max(
                    self.max_formation_error, float(ferr[followers].max())
                )
        v = velocity_commands(
            cmds,
            pos,
            self.setpoint,
            self.flight,
            self.ground,
            self.period,
            followers=followers,
            leader=self.leader,
            formation_error=ferr,
            obstacles=self.obstacles,
            vehicle_radius=self.mission.planner.vehicle_radius,
            active=self.commanded,
        )
        v[~self.commanded] = 0.0
        if not np.all(np.isfinite(v)):
            raise Abort("setpoint not finite")
        for i in np.flatnonzero(self.commanded):
            self.yaw[i] = yaw_degrees(v[i], float(self.yaw[i]), self.flight)
            self.links[i].send_velocity(enu_to_ned(v[i]), float(self.yaw[i]))
        self._to_sent.append(time.monotonic() - now)
        if flying.any():  # statistics: after the setpoints are out
            clear = geometry.min_clearance(pos[flying], self.obstacles)
            self.min_clearance = min(self.min_clearance, float(clear.min()))
        self.setpoint = v
        self._setpoint_counts += self.commanded
        self.ticks += 1
        self.watchdog.beat()
        if self.tlog is not None:
            self._log_tick(v, cmds)
        self.drain_log()
        if self.on_tick is not None:
            self.on_tick(self)
        return state

    def _log_tick(self, v: FloatArray, cmds: Commands) -> None:
        tlog = self.tlog
        assert tlog is not None
        for i in np.flatnonzero(self.commanded):
            link = self.links[i]
            tlog.setpoint(link.system_id, enu_to_ned(v[i]), math.radians(self.yaw[i]))
            tlog.debug_vect(
                f"apf{link.system_id}",
                float(cmds.goal_distance[i]),
                float(cmds.escape[i]),
                float(np.linalg.norm(v[i])),
            )
        if math.isfinite(self.min_separation):
            tlog.named_value("min_sep", self.min_separation)
        tlog.named_value("form_err", self.max_formation_error)
        if self.ticks % max(1, int(self.rate_hz)) == 0:
            tlog.heartbeat()

    def _check_vehicles(self, now: float) -> None:
        timeout = self.flight.link_timeout_s
        lost: list[int] = []
        left: list[int] = []  # left the commanded mode: someone else flies it now
        why: list[str] = []
        for i in map(int, np.flatnonzero(self.commanded)):
            s = self.links[i].state
            name = self.ids[i]
            age = now - s.last_heard
            pos_age = now - s.sample.received if s.sample is not None else math.inf
            if age > timeout:
                lost.append(i)
                why.append(f"{name}: link lost (no telemetry for {age:.1f} s)")
            elif not s.gps_ok:
                lost.append(i)
                why.append(f"{name}: GPS lost")
            elif pos_age > timeout:
                lost.append(i)
                why.append(f"{name}: no position for {pos_age:.1f} s")
            elif s.mode != self.links[i].autopilot.commanded_mode:
                left.append(i)
                said = f": {s.statustexts[-1]}" if s.statustexts else ""
                why.append(
                    f"{name}: left {self.links[i].autopilot.commanded_mode} (now {s.mode}){said}"
                )
            elif s.battery < self.bat_low[i]:
                why.append(f"{name}: battery low ({s.battery * 100:.0f} %)")
        if lost or left or why:
            if self.leader in lost or self.leader in left:
                why.append("leader lost: followers hold")
            raise Abort("; ".join(why), lost=lost + left, abandoned=left)

    def _check_separation(self, pos: FloatArray, flying: np.ndarray) -> None:
        idx = np.flatnonzero(flying)
        p = pos[idx]
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
        np.fill_diagonal(d, np.inf)
        k = int(np.argmin(d))
        a, b = divmod(k, len(idx))
        gap = float(d[a, b])
        self.min_separation = min(self.min_separation, gap)
        if gap < self.flight.min_separation:
            raise Abort(
                f"separation {gap:.2f} m between {self.ids[idx[a]]} and {self.ids[idx[b]]} "
                f"below flight.min_separation {self.flight.min_separation:g} m: all hold",
                policy="hold",
            )

    # -- endings --------------------------------------------------------------------------
    async def _abort(self, a: Abort) -> tuple[str, str, int]:
        """Everyone still commanded holds (zero velocity), the lost ones are sent zero and
        HOLD (or LAND) on a best-effort basis, then ``on_abort`` (or ``a.policy``)."""
        self.phase = "abort"
        self._ticking = False
        self.event(f"abort: {a.reason}", 2)
        for i in range(self.n):
            self.links[i].emergency_zero()
        self.setpoint[:] = 0.0
        policy = a.policy or self.flight.on_abort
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
            self.event(f"abort during abort: {again.reason}; landing everyone", 2)
            await self._land_airborne()
        except asyncio.CancelledError:
            self.event("second signal: leaving every vehicle holding", 2)
            for i in range(self.n):
                self.links[i].emergency_zero()
        outcome = "interrupted" if a.code in (EXIT_SIGINT, EXIT_SIGTERM) else "aborted"
        return outcome, a.reason, a.code

    async def _best_effort(self, i: int, policy: str) -> None:
        link = self.links[i]
        with contextlib.suppress(Exception):
            async with asyncio.timeout(10.0):
                if policy == "hold":
                    await link.hold()
                else:
                    await link.land()

    async def _finish(self, policy: str, who: Sequence[int]) -> None:
        who = [i for i in who if self.links[i].state.in_air]
        if not who:
            return
        if policy == "hold":
            self.phase = "hold"
            await self._all(self._hold, who)
            self.event("holding: vehicles left hovering in HOLD")
            return
        if policy == "return":
            self.phase = "return"
            await self._return(who)
        else:
            # Landing in place (an abort: preflight refuses on_arrival land for shared
            # columns) must not bring a vehicle down onto another one below it: those hold.
            above = self._above_another(who)
            if above:
                names = ", ".join(self.ids[i] for i in above)
                self.event(f"holding, not landing onto a vehicle below: {names}", 4)
                await self._all(self._hold, above)
                who = [i for i in who if i not in above]
                if not who:
                    return
        self.phase = "landing"
        await self._land(who)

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

    async def _return(self, who: Sequence[int]) -> None:
        """Each vehicle to its own altitude layer, over to above its home, on the planner."""
        pos, _, _ = self.positions()
        fence_top = self.flight.geofence.max[2] - 2.0 if self.flight.geofence else math.inf
        floor = self.ground + self.flight.min_altitude + 2.0
        order = sorted(who, key=lambda i: -pos[i, 2])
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
        await self._fly_to(targets, self.limits.return_leg, "return (home)", who)
        self.event("return: above the homes")

    async def _land(self, who: Sequence[int]) -> None:
        async def down(i: int) -> None:
            self.commanded[i] = False
            await self.links[i].land()

        await self._all(down, who)
        self.event("landing")
        pos, _, _ = self.positions()
        height = float(np.nanmax(pos[list(who), 2]) - self.ground) if who else 0.0
        # PX4 may descend at MPC_LAND_SPEED (0.7 m/s by default) all the way down.
        end = time.monotonic() + max(self.limits.landing, height / LAND_SPEED_MIN + 20.0)
        while any(self.links[i].state.in_air or self.links[i].state.armed for i in who):
            if time.monotonic() > end:
                up = [self.ids[i] for i in who if self.links[i].state.in_air]
                raise FlightError(f"not landed within {self.limits.landing:g} s: {', '.join(up)}")
            await asyncio.sleep(0.1)
        self.event("landed and disarmed")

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
        end = time.monotonic() + self.limits.landing
        while time.monotonic() < end:
            if not any(self.links[i].state.in_air or self.links[i].state.armed for i in up):
                break
            await asyncio.sleep(0.1)

    def _result(self, outcome: str, detail: str, code: int) -> FlightResult:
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
            arrival_errors=self.arrival_errors,
            tlog=self.tlog.path if self.tlog is not None else None,
            final_states=[(ln.state.mode, ln.state.armed, ln.state.in_air) for ln in self.links],
            events=list(self.events),
            ticks=self.ticks,
            tick_jitter=arr(self._jitter),
            tick_to_sent=arr(self._to_sent),
            position_age=arr(self._age),
            setpoints=self._setpoint_counts.copy(),
        )


# --------------------------------------------------------------------------------------------
# Entry points


async def fly(
    mission: Mission,
    urls: Sequence[str],
    *,
    rate_hz: float | None = None,
    log_dir: str | Path | None = None,
    view: Callable[[Flight], None] | None = None,
    limits: FlightLimits | None = None,
    on_tick: Callable[[Flight], None] | None = None,
    connect_timeout: float = 20.0,
    handle_signals: bool = False,
    started: Callable[[Flight], None] | None = None,
) -> FlightResult:
    """Preflight the mission, connect one URL per vehicle (mission order), fly it.

    With ``handle_signals`` SIGINT and SIGTERM hold the fleet and run ``on_abort`` (exit
    codes 130 and 143 in the result).
    """
    check_flyable(mission)
    if len(urls) != len(mission.vehicles):
        raise FlightError(f"{len(urls)} connection(s) for {len(mission.vehicles)} vehicles")
    origin = mission.origin
    assert origin is not None  # check_flyable
    tlog = None
    if log_dir is not None:
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
        path = Path(log_dir) / f"{mission.name}-{stamp}.tlog"
        tlog = TlogWriter(path, mission.flight.controller_system_id)
    holder: list[Flight] = []

    def record(rec: Record) -> None:
        if holder:
            holder[0].record(rec)

    loop = asyncio.get_running_loop()
    sigs = (signal.SIGINT, signal.SIGTERM) if handle_signals else ()
    pending: list[int] = []

    def on_signal(code: int) -> None:
        if holder:
            holder[0].interrupt(code)
        else:
            pending.append(code)
            raise_now.set()

    raise_now = asyncio.Event()
    switch = sys.getswitchinterval()
    sys.setswitchinterval(min(switch, GIL_SWITCH_INTERVAL_S))
    for sig, code in zip(sigs, (EXIT_SIGINT, EXIT_SIGTERM), strict=False):
        loop.add_signal_handler(sig, on_signal, code)
    try:
        vehicles = [(v.id, v.system_id, url) for v, url in zip(mission.vehicles, urls, strict=True)]
        fleet = MavsdkFleet(
            origin,
            mission.flight.controller_system_id,
            vehicles,
            connect_timeout=connect_timeout,
            record=record,
        )
        async with fleet:
            flight = Flight(
                mission, fleet.links, rate_hz=rate_hz, tlog=tlog, view=view, limits=limits,
                on_tick=on_tick,
            )  # fmt: skip
            holder.append(flight)
            if started is not None:
                started(flight)
            if pending:
                flight.interrupt(pending[0])
            if tlog is not None:
                tlog.statustext(f"apf-mav fly {mission.name}: {len(urls)} vehicle(s)")
            return await flight.run()
    finally:
        sys.setswitchinterval(switch)
        for sig in sigs:
            loop.remove_signal_handler(sig)
        if tlog is not None:
            tlog.close()


# --- the --mock launcher ----------------------------------------------------------------------


class MockProcess:
    """``python -m sitl_mock`` with the mission, as a subprocess (its CPU is not ours)."""

    def __init__(self, mission_path: Path, count: int, extra: Sequence[str] = ()) -> None:
        # The --mock launcher is the one place apf_mav uses sitl_mock (DESIGN §1).
        from sitl_mock.ports import MockFleetError, free_base_port

        try:
            self.base_port = free_base_port(count)
        except MockFleetError as exc:
            raise FlightError(f"mock fleet: {exc}") from None
        self._tmp = tempfile.TemporaryDirectory(prefix="apf_mav_mock_")
        self.summary_path = Path(self._tmp.name) / "summary.json"
        cmd = [
            sys.executable, "-m", "sitl_mock", "--mission", str(mission_path),
            "--base-port", str(self.base_port), "--summary", str(self.summary_path), *extra,
        ]  # fmt: skip
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
            start_new_session=True,
        )  # fmt: skip
        self.summary: dict[str, Any] | None = None

    def wait_ready(self, timeout: float = 20.0) -> None:
        assert self.proc.stdout is not None
        box: list[str] = []

        def reader() -> None:
            assert self.proc.stdout is not None
            for line in self.proc.stdout:
                if line.startswith("sitl_mock ready"):
                    box.append(line)
                    break

        t = threading.Thread(target=reader, daemon=True)
        t.start()
        t.join(timeout)
        if not box:
            self.stop()
            raise FlightError(f"the mock fleet did not start within {timeout:g} s")

    def url(self, system_id: int) -> str:
        return f"udpin://127.0.0.1:{self.base_port + system_id - 1}"

    def stop(self) -> dict[str, Any] | None:
        import json

        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate()
        with contextlib.suppress(OSError, ValueError):
            self.summary = json.loads(self.summary_path.read_text())
        self._tmp.cleanup()
        return self.summary


# --- CLI ------------------------------------------------------------------------------------


def add_fly_parser(sub: Any) -> None:
    """``apf-mav fly MISSION [--mock] [--connect ID=URL ...] [--log DIR] [--rate HZ]``."""
    p = sub.add_parser("fly", help="fly a mission: mock vehicles, PX4 SITL or airframes")
    p.add_argument("mission", metavar="MISSION")
    p.add_argument(
        "--mock", action="store_true", help="fly mock vehicles (python -m sitl_mock) whatever "
        "the mission's connections say",
    )  # fmt: skip
    p.add_argument(
        "--mock-fast", action="store_true", help="sped-up mock vehicles (quick climbs, landings)"
    )
    p.add_argument(
        "--connect", action="append", default=[], metavar="ID=URL",
        help="override a vehicle's connection (its id or system id), e.g. leader=udpin://...",
    )  # fmt: skip
    p.add_argument("--log", metavar="DIR", default="logs", help="where the .tlog goes (logs/)")
    p.add_argument("--rate", type=float, metavar="HZ", help="override flight.rate_hz")
    p.add_argument("--no-live", action="store_true", help="no live view, only the summary")
    p.set_defaults(handler=cmd_fly)


def _connections(mission: Mission, args: argparse.Namespace) -> dict[int, str]:
    """system id -> URL or "mock"."""
    out = {v.system_id: ("mock" if args.mock else v.connection) for v in mission.vehicles}
    by_name = {v.id: v.system_id for v in mission.vehicles}
    for spec in args.connect:
        key, sep, url = spec.partition("=")
        sid = by_name.get(key)
        if sid is None and key.isdigit() and int(key) in out:
            sid = int(key)
        if not sep or sid is None or "://" not in url:
            raise FlightError(f"--connect {spec!r}: expected ID=URL with ID a vehicle id")
        out[sid] = url
    return out


def cmd_fly(args: argparse.Namespace, out: Console) -> int:
    from apf_mav.live import LiveView, print_summary

    mission = Mission.from_yaml(args.mission)
    check_flyable(mission)
    if args.rate is not None and not 0 < args.rate <= 100:
        raise FlightError(f"--rate {args.rate:g}: must be in (0, 100] Hz")
    conns = _connections(mission, args)
    mock: MockProcess | None = None
    if any(c == "mock" for c in conns.values()):
        extra = ["--fast"] if args.mock_fast else []
        mock = MockProcess(Path(args.mission), max(conns), extra)
        mock.wait_ready()
        out.print(f"mock fleet: {len(conns)} vehicle(s) on udpin://127.0.0.1:{mock.base_port}..")
        conns = {s: (mock.url(s) if c == "mock" else c) for s, c in conns.items()}
    urls = [conns[v.system_id] for v in mission.vehicles]
    live = None if args.no_live else LiveView(out)
    try:
        with live if live is not None else contextlib.nullcontext():
            result = asyncio.run(
                fly(
                    mission, urls, rate_hz=args.rate, log_dir=args.log,
                    view=live.update if live is not None else None, handle_signals=True,
                )
            )  # fmt: skip
    finally:
        summary = mock.stop() if mock is not None else None
    if summary is not None and result.tlog is not None:
        import json

        result.tlog.with_suffix(".mock.json").write_text(json.dumps(summary, indent=1))
    print_summary(out, result, summary)
    code = result.exit_code
    if result.exit_code != EXIT_OK:
        err = _console_err()
        err.print(f"[red]error:[/] {result.outcome}: {escape(result.detail)}", highlight=False)
    contacts = _referee_contacts(summary)
    if contacts:
        # The mock's referee is independent of the planner: a contact it saw means the flight
        # touched something, whatever the controller believes.
        _console_err().print(f"[red]error:[/] mock referee: {escape(contacts)}", highlight=False)
        code = code if code != EXIT_OK else EXIT_ERROR
    return code


def _referee_contacts(summary: dict[str, Any] | None) -> str:
    """One line naming the referee's contacts and internal errors, or '' for a clean run."""
    if not summary:
        return ""
    parts = [
        f"system {c.get('system_id')} touched {c.get('other')} "
        f"({float(c.get('distance', float('nan'))):.3f} m) at t = {float(c.get('time', 0)):.1f} s"
        for v in summary.get("vehicles", [])
        for c in v.get("contacts", [])
    ]
    parts += [f"mock error: {e}" for e in summary.get("errors", [])]
    if not parts:
        return ""
    shown = "; ".join(parts[:3]) + (f"; … {len(parts) - 3} more" if len(parts) > 3 else "")
    return f"{len(parts)} problem(s): {shown}"


def escape(text: str) -> str:
    from rich.markup import escape as _escape

    return _escape(text)


def _console_err() -> Console:
    from rich.console import Console

    return Console(stderr=True, soft_wrap=True)


__all__ += ["MockProcess", "cmd_fly"]
