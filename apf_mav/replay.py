"""``apf-mav replay LOG``: measure, plot, re-plan, export and re-stream a recorded flight.

Works on any log :func:`apf_mav.telemetry.read_log` reads. With ``--mission`` vehicles get
their mission ids and the mission's frame, obstacles and slots; without one they are named
by system id (``sys1``) and only what needs no mission is measured.

How a recorded flight is measured (DESIGN.md §4.9, in flight terms):

* *airborne* — EXTENDED_SYS_STATE says in the air (else armed, else always, for a log of
  bare positions); *flight time* and *path length* count airborne time only;
* fleet quantities (separation, formation error, outcome) are taken on one time grid, each
  vehicle linearly interpolated between its own samples, never extrapolated;
* *formation error* of a follower is its distance to ``leader + slot offset``, from the
  moment the formation is first formed up (every follower within ``flight.slot_tolerance``,
  all airborne) until it arrives (or, if it never does, until the last moment all are
  airborne): the climb to the start and the return home are not formation flight;
* *outcome* — the first of: ``collided`` (a clearance below ``vehicle_radius`` or two
  vehicles closer than twice it), ``reached`` (leader within ``flight.goal_tolerance`` of the
  goal and every follower within ``flight.slot_tolerance`` of its slot at one instant),
  ``trapped`` (airborne, away from its target, moved less than 0.5 m in the time the planner
  takes for 400 steps at cruise speed); else ``timeout``.

``--replan`` re-runs the mission's planner on the recorded positions at every tick of the
recorded setpoints and compares :func:`commanded_velocity` with what was sent.
"""

from __future__ import annotations

import argparse
import csv
import inspect
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from apf_mav import geometry
from apf_mav.errors import TelemetryError
from apf_mav.geometry import FloatArray, Obstacles
from apf_mav.simulate import TRAP_DISTANCE, TRAP_STEPS
from apf_mav.telemetry import TelemetryLog, VehicleLog, read_log

if TYPE_CHECKING:
    from apf_mav.mission import Mission
    from apf_mav.planner import Commands

__all__ = [
    "FleetTrack",
    "ReplanResult",
    "ReplaySummary",
    "VehicleSummary",
    "add_replay_parser",
    "cmd_replay",
    "commanded_velocity",
    "fleet_track",
    "replan",
    "stream",
    "summarise",
    "write_csv",
]

# DESIGN.md §4.9: trapped = moved less than TRAP_DISTANCE over TRAP_STEPS planner steps
# (the simulator's rule, imported so both mean the same).
#: The fleet grid never has more points than this (its step grows for very long logs).
MAX_GRID = 2_000_000
#: The fleet grid's step is never finer than this (seconds).
MIN_GRID_STEP = 0.01


# --- vehicles and the fleet grid ----------------------------------------------------------
@dataclass(frozen=True)
class Named:
    system_id: int
    id: str
    index: int | None  # index in the mission's vehicles, None if not in the mission
    log: VehicleLog


def _named(log: TelemetryLog, mission: Mission | None) -> list[Named]:
    """The log's vehicles with their names: the mission's first (in mission order), then any
    system the mission does not name."""
    out: list[Named] = []
    taken: set[int] = set()
    if mission is not None:
        for i, v in enumerate(mission.vehicles):
            if v.system_id in log.vehicles:
                out.append(Named(v.system_id, v.id, i, log.vehicles[v.system_id]))
                taken.add(v.system_id)
    for sid, vl in log.vehicles.items():
        if sid not in taken:
            out.append(Named(sid, f"sys{sid}", None, vl))
    return out


@dataclass(frozen=True)
class FleetTrack:
    """Every vehicle on one time grid.

    Attributes
    ----------
    t : (g,) seconds
    positions : (g, n, 3) interpolated ENU positions, nan outside a vehicle's samples
    airborne : (g, n)
    """

    t: FloatArray
    positions: FloatArray
    airborne: np.ndarray


def fleet_track(vehicles: Sequence[VehicleLog]) -> FleetTrack:
    """Interpolate ``vehicles`` onto one grid whose step is their finest median interval."""
    spans = [(float(v.t[0]), float(v.t[-1])) for v in vehicles if len(v.t)]
    if not spans:
        return FleetTrack(np.zeros(0), np.zeros((0, len(vehicles), 3)), np.zeros((0, 0), bool))
    lo = min(s[0] for s in spans)
    hi = max(s[1] for s in spans)
    steps = [float(np.median(np.diff(v.t))) for v in vehicles if len(v.t) > 1]
    dt = max(min(steps) if steps else 1.0, MIN_GRID_STEP, (hi - lo) / MAX_GRID)
    t = np.arange(lo, hi + 0.5 * dt, dt) if hi > lo else np.array([lo])
    P = np.full((len(t), len(vehicles), 3), np.nan)
    air = np.zeros((len(t), len(vehicles)), dtype=bool)
    for k, v in enumerate(vehicles):
        if not len(v.t):
            continue
        inside = (t >= v.t[0]) & (t <= v.t[-1])
        for c in range(3):
            P[inside, k, c] = np.interp(t[inside], v.t, v.position[:, c])
        air[:, k] = v.airborne_at(t) & inside
    return FleetTrack(t, P, air)


# --- the flight's own events ---------------------------------------------------------------
#: The STATUSTEXT with which ``apf-mav fly`` starts its mission phase (DESIGN.md §6 events).
MISSION_START = "mission: to the goal"


def _controller_texts(log: TelemetryLog) -> list[tuple[float, str]]:
    return [(s.t, s.text) for s in log.statustexts if s.system_id not in log.vehicles]


def mission_window(log: TelemetryLog) -> tuple[float, float] | None:
    """(start, end) of ``apf-mav fly``'s mission phase from its events, if the log has them:
    from "mission: to the goal" to the next event of the controller that is not a planner
    event (arrival, abort, ...), or the end of the log."""
    texts = _controller_texts(log)
    for k, (t0, text) in enumerate(texts):
        if text.startswith(MISSION_START):
            for t1, later in texts[k + 1 :]:
                if not later.startswith("planner:"):
                    return t0, t1
            return t0, log.duration
    return None


def reported_outcome(log: TelemetryLog) -> str | None:
    """The flight's own last word on how it went ("arrived: ...", "abort: ..."), if any."""
    for _, text in reversed(_controller_texts(log)):
        if text.startswith(("arrived", "abort")):
            return text
    return None


# --- the summary --------------------------------------------------------------------------
@dataclass
class VehicleSummary:
    system_id: int
    id: str
    samples: int
    flight_time: float
    path_length: float
    max_speed: float
    clearance: dict[str, float] = field(default_factory=dict)  # obstacle label -> min (m)
    separation: dict[str, float] = field(default_factory=dict)  # other id -> min (m)
    formation_error: tuple[float, float, float] | None = None  # mean, p95, max (m)
    modes: dict[str, float] = field(default_factory=dict)  # mode -> seconds


@dataclass
class ReplaySummary:
    vehicles: list[VehicleSummary]
    outcome: str | None  # reached | trapped | collided | timeout; None without a mission
    detail: str
    duration: float
    missing: list[str]  # mission vehicles absent from the log
    reported: str | None  # the flight's own outcome event, if the log has one
    window: tuple[float, float] | None  # the formation-error window (s)
    track: FleetTrack
    named: list[Named]
    clearance_t: dict[str, FloatArray] = field(default_factory=dict)  # id -> (g,) min clearance
    separation_t: dict[str, FloatArray] = field(default_factory=dict)  # id -> (g,) nearest
    formation_t: dict[str, FloatArray] = field(default_factory=dict)  # id -> (g,) error


def obstacle_labels(mission: Mission) -> list[str]:
    return [f"{i}:{o.type}" for i, o in enumerate(mission.obstacles)]


def _clearances(points: FloatArray, obs: Obstacles) -> FloatArray:
    """(k, m) true clearance of each point to each obstacle."""
    k, m = len(points), len(obs)
    out = np.empty((k, m))
    chunk = max(1, 200_000 // max(m, 1))
    for s in range(0, k, chunk):
        pts = points[s : s + chunk]
        pi, pj = geometry.dense_pairs(len(pts), m)
        dist, _ = geometry.clearance(pts, obs, pi, pj)
        out[s : s + chunk] = dist.reshape(len(pts), m)
    return out


def _first_time(t: FloatArray, mask: np.ndarray) -> float | None:
    hit = np.flatnonzero(mask)
    return float(t[hit[0]]) if len(hit) else None


def summarise(log: TelemetryLog, mission: Mission | None = None) -> ReplaySummary:
    """Measure every vehicle and, with a mission, the fleet (see the module docs)."""
    named = _named(log, mission)
    track = fleet_track([nv.log for nv in named])
    obs = Obstacles.from_specs(mission.obstacles) if mission is not None else Obstacles.empty()
    labels = obstacle_labels(mission) if mission is not None else []
    out: list[VehicleSummary] = []
    with np.errstate(invalid="ignore"):
        for k, nv in enumerate(named):
            v = nv.log
            air = v.airborne_at(v.t)
            dt = np.diff(v.t)
            seg = np.linalg.norm(np.diff(v.position, axis=0), axis=1)
            speed = np.linalg.norm(v.velocity, axis=1)
            s = VehicleSummary(
                system_id=nv.system_id,
                id=nv.id,
                samples=len(v.t),
                flight_time=float(dt[air[:-1]].sum()),
                path_length=float(seg[air[:-1]].sum()),
                max_speed=float(speed.max()) if len(speed) else 0.0,
            )
            if len(obs) and len(v.t):
                cl = _clearances(v.position, obs)
                s.clearance = dict(zip(labels, map(float, cl.min(axis=0)), strict=True))
            for j, other in enumerate(named):
                if j == k:
                    continue
                d = np.linalg.norm(track.positions[:, k] - track.positions[:, j], axis=1)
                up = track.airborne[:, k] | track.airborne[:, j]
                finite = d[np.isfinite(d) & up]
                s.separation[other.id] = float(finite.min()) if len(finite) else math.inf
            s.modes = _mode_times(v, log.duration)
            out.append(s)
    summary = ReplaySummary(
        vehicles=out,
        outcome=None,
        detail="no mission: pass --mission for clearances, formation error and the outcome",
        duration=log.duration,
        missing=[],
        reported=reported_outcome(log),
        window=None,
        track=track,
        named=named,
    )
    _time_series(summary, obs)
    if mission is not None:
        summary.missing = [v.id for v in mission.vehicles if v.system_id not in log.vehicles]
        _fleet(summary, mission, obs, mission_window(log))
    return summary


def _mode_times(v: VehicleLog, end: float) -> dict[str, float]:
    if not len(v.mode_t):
        return {}
    stops = np.append(v.mode_t[1:], max(end, float(v.mode_t[-1])))
    spans = stops - v.mode_t
    times: dict[str, float] = {}
    for name, span in zip(v.mode, spans, strict=True):
        times[str(name)] = times.get(str(name), 0.0) + float(span)
    return times


def _time_series(summary: ReplaySummary, obs: Obstacles) -> None:
    P = summary.track.positions
    g, n = P.shape[:2]
    for k, nv in enumerate(summary.named):
        if len(obs):
            pts = P[:, k]
            ok = np.isfinite(pts[:, 0])
            c = np.full(g, np.nan)
            if ok.any():
                c[ok] = _clearances(pts[ok], obs).min(axis=1)
            summary.clearance_t[nv.id] = c
        if n > 1:
            d = np.linalg.norm(P - P[:, k : k + 1], axis=2)
            d[:, k] = np.inf
            d[~(summary.track.airborne | summary.track.airborne[:, k : k + 1])] = np.inf
            with np.errstate(invalid="ignore"):
                near = np.where(np.isfinite(d), d, np.inf).min(axis=1)
            summary.separation_t[nv.id] = np.where(np.isinf(near), np.nan, near)


def _fleet(
    summary: ReplaySummary,
    mission: Mission,
    obs: Obstacles,
    phase: tuple[float, float] | None,
) -> None:
    track, named = summary.track, summary.named
    in_mission = [k for k, nv in enumerate(named) if nv.index is not None]
    leader = next((k for k in in_mission if named[k].index == mission.leader_index), None)
    if leader is None:
        summary.outcome = None
        summary.detail = f"the mission's leader {mission.leader.id!r} is not in the log"
        return
    fc, pc = mission.flight, mission.planner
    t, P = track.t, track.positions
    offsets = mission.slot_offsets
    followers = [k for k in in_mission if k != leader]
    with np.errstate(invalid="ignore"):
        goal_err = np.linalg.norm(P[:, leader] - mission.goal_array, axis=1)
        err = {
            k: np.linalg.norm(P[:, k] - (P[:, leader] + offsets[named[k].index or 0]), axis=1)
            for k in followers
        }
        all_air = np.asarray(track.airborne[:, in_mission].all(axis=1), dtype=bool)
        slots_ok = np.ones(len(t), dtype=bool)
        for k in followers:
            slots_ok &= err[k] <= fc.slot_tolerance
        reached_mask = (goal_err <= fc.goal_tolerance) & slots_ok & all_air
        t_reached = _first_time(t, reached_mask)
        t_formed = _first_time(t, slots_ok & all_air)

    # Collisions: clearance on every sample of every vehicle, separation on the grid.
    radius = pc.vehicle_radius
    t_hit: float | None = None
    hit_detail = ""
    for k in in_mission:
        v = named[k].log
        if len(obs) and len(v.t):
            c = _clearances(v.position, obs)
            bad = np.flatnonzero((c < radius).any(axis=1))
            if len(bad) and (t_hit is None or v.t[bad[0]] < t_hit):
                j = int(np.argmin(c[bad[0]]))
                t_hit = float(v.t[bad[0]])
                hit_detail = (
                    f"{named[k].id} hit obstacle {j} at t = {t_hit:.1f} s "
                    f"(clearance {c[bad[0], j]:.3f} m)"
                )
    for a_i, a in enumerate(in_mission):
        for b in in_mission[a_i + 1 :]:
            with np.errstate(invalid="ignore"):
                d = np.linalg.norm(P[:, a] - P[:, b], axis=1)
                up = track.airborne[:, a] | track.airborne[:, b]
                when = _first_time(t, (d < 2 * radius) & up)
            if when is not None and (t_hit is None or when < t_hit):
                t_hit = when
                hit_detail = (
                    f"{named[a].id} and {named[b].id} collided at t = {when:.1f} s "
                    f"(separation {np.nanmin(d):.3f} m)"
                )

    # Trapped: airborne, away from its target, < TRAP_DISTANCE in the window, after form-up.
    window = TRAP_STEPS * pc.step / fc.cruise_speed
    start = t_formed if t_formed is not None else _first_time(t, all_air)
    t_trap: float | None = None
    trap_detail = ""
    if start is not None and len(t) > 1:
        lag = round(float(window / (t[1] - t[0])))
        if 0 < lag < len(t):
            for k in [leader, *followers]:
                target_err = goal_err if k == leader else err[k]
                tol = fc.goal_tolerance if k == leader else fc.slot_tolerance
                with np.errstate(invalid="ignore"):
                    moved = np.linalg.norm(P[lag:, k] - P[:-lag, k], axis=1)
                    stuck = (
                        (moved < TRAP_DISTANCE)
                        & (target_err[lag:] > tol)
                        & track.airborne[lag:, k]
                        & track.airborne[:-lag, k]
                        & (t[:-lag] >= start)
                    )
                when = _first_time(t[lag:], stuck)
                if when is not None and (t_trap is None or when < t_trap):
                    t_trap = when
                    trap_detail = (
                        f"{named[k].id} moved {float(np.nanmin(moved[stuck])):.2f} m in "
                        f"{window:.1f} s, {float(target_err[lag:][stuck][0]):.2f} m from its "
                        f"target at t = {when:.1f} s"
                    )
    events = [
        (tt, name, why)
        for tt, name, why in (
            (t_hit, "collided", hit_detail),
            (t_reached, "reached", f"formation at the goal at t = {t_reached or 0:.1f} s"),
            (t_trap, "trapped", trap_detail),
        )
        if tt is not None
    ]
    if events:
        # The earliest event ends the flight, as in the simulator; a collision wins a tie.
        _, summary.outcome, summary.detail = min(events, key=lambda e: e[0])
    else:
        summary.outcome = "timeout"
        summary.detail = "the log ends before the formation reached the goal"

    # Formation error: the flight's mission phase where its events mark it; else from formed
    # up to arrival (or the last moment all are airborne).
    begin: float | None
    end: float | None
    if phase is not None:
        begin, end = phase
    else:
        end = t_reached
        if end is None:
            airborne_t = t[all_air]
            end = float(airborne_t[-1]) if len(airborne_t) else None
        begin = t_formed if t_formed is not None else start
    if begin is not None and end is not None:
        summary.window = (begin, end)
    for k in followers:
        summary.formation_t[named[k].id] = err[k]
        if begin is None or end is None:
            continue
        sel = (t >= begin) & (t <= end) & np.isfinite(err[k]) & all_air
        if sel.any():
            e = err[k][sel]
            summary.vehicles[k].formation_error = (
                float(e.mean()),
                float(np.percentile(e, 95)),
                float(e.max()),
            )


# --- re-planning --------------------------------------------------------------------------
def _flight_law() -> Any:
    """``apf_mav.flight.velocity_commands``, the flight's setpoint law, if installed."""
    try:
        from apf_mav.flight import velocity_commands
    except ImportError:
        return None
    return velocity_commands


def commanded_velocity(
    commands: Commands,
    mission: Mission,
    positions: FloatArray,
    previous: FloatArray,
    dt: float,
) -> FloatArray:
    """The velocity setpoints (n, 3) ENU m/s the flight sends for one mission-phase tick.

    ``apf_mav.flight.velocity_commands`` where it exists (speed from the distance to the
    target, followers' catch-up, acceleration limit from ``previous``, its safety barrier
    around obstacles and vehicles, altitude floor and geofence, ``max_speed``), given what
    of those its signature asks for; otherwise ``direction × cruise_speed``, slowed in proportion
    to ``step_length / step`` inside one step of the target and capped at ``max_speed``.
    """
    law = _flight_law()
    fc = mission.flight
    if law is not None:
        follower = np.array([not v.is_leader for v in mission.vehicles])
        leader = mission.leader_index
        slots = positions[leader] + mission.slot_offsets
        ferr = np.linalg.norm(positions - slots, axis=1)
        ferr[leader] = 0.0
        extra: dict[str, Any] = {}
        accepts = inspect.signature(law).parameters
        if "obstacles" in accepts:  # its safety barrier (apf_mav.flight after 05:14 UTC)
            extra["obstacles"] = Obstacles.from_specs(mission.obstacles)
        if "vehicle_radius" in accepts:
            extra["vehicle_radius"] = mission.planner.vehicle_radius
        if "active" in accepts:
            extra["active"] = np.ones(len(positions), dtype=bool)
        out: FloatArray = law(
            commands,
            positions,
            previous,
            fc,
            float(mission.ground or 0.0),
            dt,
            followers=follower,
            leader=leader,
            formation_error=ferr,
            **extra,
        )
        return out
    scale = np.clip(commands.step_length / mission.planner.step, 0.0, 1.0)
    v = commands.direction * (fc.cruise_speed * scale)[:, None]
    speed = np.linalg.norm(v, axis=1)
    over = speed > fc.max_speed
    v[over] *= (fc.max_speed / speed[over])[:, None]
    return v


@dataclass
class ReplanResult:
    """Per mission vehicle: ticks compared, max and RMS |replanned − recorded| (m/s)."""

    ticks: int
    window: tuple[float, float] | None  # the mission phase re-planned (None: every tick)
    compared: dict[str, int]
    max_diff: dict[str, float]
    rms_diff: dict[str, float]
    replanned: dict[str, FloatArray]  # id -> (c, 3) the re-planned velocities
    recorded: dict[str, FloatArray]  # id -> (c, 3) the recorded setpoints
    tick_t: dict[str, FloatArray]  # id -> (c,) their times


#: A sample recorded up to this long (s) before a tick's setpoint may have arrived after the
#: planner read its positions, and one recorded up to this long after it may have been seen
#: (``apf-mav fly`` stamps a record after its link has updated the position); the recorded
#: goal distance decides which one the planner saw.
RACE_WINDOW = 0.1
#: The goal-distance diagnostic ``apf-mav fly`` records per vehicle (DEBUG_VECT x).
GOAL_DISTANCE_DIAGNOSTIC = "apf"


def _ticks(st: FloatArray, sv: np.ndarray, half: float) -> list[tuple[int, int]]:
    """[i, j) ranges of one setpoint per vehicle: a tick ends when a vehicle repeats or
    ``half`` seconds have passed since its first setpoint."""
    out: list[tuple[int, int]] = []
    i = 0
    while i < len(st):
        j = i
        members: set[int] = set()
        while j < len(st) and int(sv[j]) not in members and st[j] - st[i] <= half:
            members.add(int(sv[j]))
            j += 1
        out.append((i, j))
        i = j
    return out


def replan(log: TelemetryLog, mission: Mission) -> ReplanResult:
    """Run ``mission``'s planner on the recorded positions at every recorded setpoint tick
    and compare :func:`commanded_velocity` with the setpoints sent.

    Ticks are the controller's setpoint bursts (one setpoint per vehicle). Where the log
    marks ``apf-mav fly``'s mission phase, only its ticks are re-planned, with the planner
    state fresh at its first tick as in the flight; the form-up and return phases fly to
    explicit targets the log does not record. The planner sees each vehicle's latest sample
    recorded at or before the tick's first setpoint (``fresh`` where it is new), except that
    where the flight recorded its goal distances (DEBUG_VECT ``apf<system id>``) the sample
    within :data:`RACE_WINDOW` s of the tick that matches them is taken: record times and
    what the planner read can disagree by a thread switch. The acceleration limit
    starts from each vehicle's previous recorded setpoint. Ticks before every vehicle has
    been seen are skipped.
    """
    from apf_mav.planner import FleetState, Planner

    missing = [v.id for v in mission.vehicles if v.system_id not in log.vehicles]
    if missing:
        raise TelemetryError(
            f"--replan needs every mission vehicle in the log; missing: {', '.join(missing)}",
            file=log.path,
        )
    vls = [log.vehicles[v.system_id] for v in mission.vehicles]
    n = len(vls)
    parts = [
        (vl.setpoint_t[ok], np.full(int(ok.sum()), i), vl.setpoint_velocity[ok])
        for i, vl in enumerate(vls)
        for ok in [np.isfinite(vl.setpoint_velocity).all(axis=1)]
    ]
    st = np.concatenate([p[0] for p in parts])
    sv = np.concatenate([p[1] for p in parts]).astype(np.intp)
    sval = np.concatenate([p[2] for p in parts]).reshape(-1, 3)
    if len(st) == 0:
        raise TelemetryError("--replan: the log has no velocity setpoints", file=log.path)
    order = np.argsort(st, kind="stable")
    st, sv, sval = st[order], sv[order], sval[order]
    window = mission_window(log)
    half = 0.5 / mission.flight.rate_hz
    ranges = _ticks(st, sv, half)
    starts_t = np.array([st[i] for i, _ in ranges])
    dt = 1.0 / mission.flight.rate_hz
    if len(starts_t) > 2:
        measured = float(np.median(np.diff(starts_t)))
        if abs(measured - dt) > 0.25 * dt:  # flown with another --rate
            dt = measured
    planner = Planner.from_mission(mission)
    state = planner.initial_state()
    leader = mission.leader_index
    offsets = mission.slot_offsets
    goal = mission.goal_array
    rho_rec = [vl.diagnostics.get(GOAL_DISTANCE_DIAGNOSTIC) for vl in vls]
    last = np.full(n, -2, dtype=np.intp)
    previous = np.zeros((n, 3))
    got: list[list[FloatArray]] = [[] for _ in range(n)]
    want: list[list[FloatArray]] = [[] for _ in range(n)]
    when: list[list[float]] = [[] for _ in range(n)]
    ticks = 0
    for i, j in ranges:
        t0 = float(st[i])
        members = [int(d) for d in sv[i:j]]
        if window is not None and not window[0] <= t0 <= window[1]:
            for p in range(i, j):
                previous[sv[p]] = sval[p]
            continue
        idx = np.array([np.searchsorted(vl.t, t0, side="right") - 1 for vl in vls])
        if not (idx >= 0).all():
            continue
        if all(r is not None for r in rho_rec):
            idx = _match_samples(vls, idx, t0, rho_rec, leader, offsets, goal)
        X = np.array([vl.position[k] for vl, k in zip(vls, idx, strict=True)])
        commands, state = planner.step(FleetState(X, fresh=idx != last), state)
        v = commanded_velocity(commands, mission, X, previous, dt)
        ticks += 1
        for p, d in zip(range(i, j), members, strict=True):
            got[d].append(v[d])
            want[d].append(sval[p])
            when[d].append(float(st[p]))
            previous[d] = sval[p]
        last = idx
    res = ReplanResult(ticks, window, {}, {}, {}, {}, {}, {})
    for d, v_ in enumerate(mission.vehicles):
        a = np.array(got[d]).reshape(-1, 3)
        b = np.array(want[d]).reshape(-1, 3)
        diff = np.linalg.norm(a - b, axis=1)
        res.compared[v_.id] = len(diff)
        res.max_diff[v_.id] = float(diff.max()) if len(diff) else math.nan
        res.rms_diff[v_.id] = float(np.sqrt(np.mean(diff**2))) if len(diff) else math.nan
        res.replanned[v_.id], res.recorded[v_.id] = a, b
        res.tick_t[v_.id] = np.array(when[d])
    return res


def _match_samples(
    vls: Sequence[VehicleLog],
    idx: np.ndarray,
    t0: float,
    rho_rec: Sequence[Any],
    leader: int,
    offsets: FloatArray,
    goal: FloatArray,
) -> np.ndarray:
    """The samples (one per vehicle) whose goal distances match the recorded ones at ``t0``:
    the leader's against the goal first, then each follower's against its slot."""
    out = idx.copy()

    def recorded(k: int) -> float | None:
        diag = rho_rec[k]
        r = int(np.searchsorted(diag.t, t0 - 1e-9, side="left"))
        if r >= len(diag.t) or diag.t[r] - t0 > RACE_WINDOW:
            return None
        return float(np.ravel(diag.values[r])[0])

    def best(k: int, target: Any) -> None:
        rho = recorded(k)
        if rho is None:
            return
        vl = vls[k]
        lo = int(np.searchsorted(vl.t, t0 - RACE_WINDOW, side="left"))
        hi = int(np.searchsorted(vl.t, t0 + RACE_WINDOW, side="right")) - 1
        cands = np.arange(max(lo - 1, 0), max(hi, int(idx[k])) + 1)
        pts = vl.position[cands]
        tgt = target(pts) if callable(target) else target
        d = np.abs(np.linalg.norm(pts - tgt, axis=1) - rho)
        out[k] = cands[int(np.argmin(d))]

    best(leader, goal)
    lp = vls[leader].position[out[leader]]
    for k in range(len(vls)):
        if k != leader:
            best(k, lp + offsets[k])
    return out


# --- export and re-stream -----------------------------------------------------------------
def _cell(x: float) -> str:
    return "" if not math.isfinite(x) else f"{x:.6g}"


def write_csv(log: TelemetryLog, mission: Mission | None, directory: str | Path) -> list[Path]:
    """One CSV per vehicle, ``<system_id>-<id>.csv``: t, x, y, z, vx, vy, vz, mode, armed,
    then sp_vx, sp_vy, sp_vz (the setpoint in force) and each diagnostic (its last value;
    vectors as name_x, name_y, name_z) where present."""
    out_dir = Path(directory)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise TelemetryError(f"cannot create: {e.strerror or e}", file=out_dir) from None
    written: list[Path] = []
    from apf_mav.telemetry import _hold

    for nv in _named(log, mission):
        v = nv.log
        header = ["t", "x", "y", "z", "vx", "vy", "vz", "mode", "armed"]
        cols: list[FloatArray] = []
        if len(v.setpoint_t):
            header += ["sp_vx", "sp_vy", "sp_vz"]
            held = _hold(v.setpoint_t, v.setpoint_velocity, v.t, np.nan)
            cols += [held[:, c] for c in range(3)]
        for name, diag in sorted(v.diagnostics.items()):
            held = _hold(diag.t, diag.values, v.t, np.nan)
            if held.ndim == 1:
                header.append(name)
                cols.append(held)
            else:
                header += [f"{name}_{c}" for c in "xyz"]
                cols += [held[:, c] for c in range(3)]
        mode = v.mode_at(v.t)
        armed = v.armed_at(v.t)
        path = out_dir / f"{nv.system_id}-{nv.id}.csv"
        try:
            with path.open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(header)
                base = np.column_stack([v.t[:, None], v.position, v.velocity])
                extra = np.column_stack(cols) if cols else np.zeros((len(v.t), 0))
                for row, m, a, ex in zip(base, mode, armed, extra, strict=True):
                    w.writerow(
                        [
                            f"{row[0]:.6f}",
                            *(f"{x:.4f}" for x in row[1:7]),
                            m,
                            int(a),
                            *map(_cell, ex),
                        ]
                    )
        except OSError as e:
            raise TelemetryError(f"cannot write: {e.strerror or e}", file=path) from None
        written.append(path)
    return written


def stream(log: TelemetryLog, url: str, speed: float = 1.0) -> int:
    """Re-send every valid record as live MAVLink to ``url`` (a pymavlink URL such as
    ``udpout:127.0.0.1:14550``), at the recorded timing divided by ``speed``; returns the
    number of packets sent."""
    from pymavlink import mavutil

    if log.format != "tlog":
        raise TelemetryError("--stream re-sends .tlog records; this log is a ULog", file=log.path)
    if not speed > 0:
        raise TelemetryError(f"--speed must be > 0 (got {speed:g})")
    try:
        conn = mavutil.mavlink_connection(url)
    except Exception as e:  # pymavlink raises whatever the transport raises
        raise TelemetryError(f"cannot open {url!r}: {e}") from None
    sent = 0
    try:
        began = time.monotonic()
        for t, packet in log.packets():
            delay = began + t / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            conn.write(packet)
            sent += 1
    finally:
        conn.close()
    return sent


# --- plot ---------------------------------------------------------------------------------
def plot_replay(summary: ReplaySummary, mission: Mission | None, path: str | Path) -> None:
    """3-D paths with the obstacles; clearance, separation, formation error and speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from apf_mav.plot import draw_scene

    fig = plt.figure(figsize=(15, 9))
    ax3 = fig.add_subplot(2, 3, 1, projection="3d")
    ids = [nv.id for nv in summary.named]
    t = summary.track.t
    if mission is not None:
        draw_scene(ax3, mission, summary.track.positions, ids)
    else:
        for k, name in enumerate(ids):
            p = summary.track.positions[:, k]
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.2, label=name)
        ax3.legend(fontsize=7)
    ax3.set_title(f"{summary.outcome or 'replay'}: {summary.detail}"[:90], fontsize=8)

    def panel(pos: int, title: str, series: dict[str, FloatArray], ylabel: str) -> None:
        ax = fig.add_subplot(2, 3, pos)
        for name, y in series.items():
            ax.plot(t, y, lw=1.0, label=name)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if series:
            ax.legend(fontsize=7)

    panel(2, "clearance to the nearest obstacle", summary.clearance_t, "m")
    panel(3, "distance to the nearest vehicle", summary.separation_t, "m")
    panel(4, "formation error (to leader + slot)", summary.formation_t, "m")
    if summary.window is not None:
        fig.axes[-1].axvspan(*summary.window, color="tab:green", alpha=0.08, label="measured")
    ax = fig.add_subplot(2, 3, 5)
    for nv in summary.named:
        ax.plot(nv.log.t, np.linalg.norm(nv.log.velocity, axis=1), lw=1.0, label=nv.id)
    ax.set_title("speed", fontsize=9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m/s")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax = fig.add_subplot(2, 3, 6)
    for k, nv in enumerate(summary.named):
        ax.plot(t, summary.track.positions[:, k, 2], lw=1.0, label=nv.id)
    ax.set_title("altitude (z up)", fontsize=9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=100)
    except OSError as e:
        raise TelemetryError(f"cannot write the plot: {e.strerror or e}", file=path) from None
    finally:
        plt.close(fig)


# --- CLI ----------------------------------------------------------------------------------
def _m(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{x:.2f}"


def _print_summary(out: Console, log: TelemetryLog, s: ReplaySummary, name: str) -> None:
    out.print(
        f"[bold]{escape(str(log.path))}[/] ({log.format}): {log.records} records, "
        f"{log.duration:.1f} s, {len(log.vehicles)} vehicle(s); frame: "
        f"{escape(log.origin_source)}{'' if not name else f' ({escape(name)})'}"
    )
    if log.skipped:
        out.print(
            f"[yellow]skipped {log.skipped} corrupt or truncated record(s) "
            f"({log.skipped_bytes} bytes); the summary covers the rest[/]"
        )
    table = Table(
        "vehicle",
        "flight time (s)",
        "path (m)",
        "max speed (m/s)",
        "min clearance (m)",
        "min separation (m)",
        "formation error mean / p95 / max (m)",
        "time in mode (s)",
    )
    for v in s.vehicles:
        fe = v.formation_error
        table.add_row(
            f"{escape(v.id)} ({v.system_id})",
            f"{v.flight_time:.1f}",
            f"{v.path_length:.2f}",
            f"{v.max_speed:.2f}",
            "\n".join(f"{k} {_m(x)}" for k, x in v.clearance.items()) or "—",
            "\n".join(f"{escape(k)} {_m(x)}" for k, x in v.separation.items()) or "—",
            "—" if fe is None else f"{fe[0]:.2f} / {fe[1]:.2f} / {fe[2]:.2f}",
            "\n".join(f"{escape(k)} {x:.1f}" for k, x in v.modes.items()) or "—",
        )
    out.print(table)
    if s.missing:
        out.print(f"[yellow]not in the log: {escape(', '.join(s.missing))}[/]")
    colour = {"reached": "green", "collided": "red"}.get(s.outcome or "", "yellow")
    outcome = s.outcome or "unknown"
    out.print(f"outcome: [{colour}]{outcome}[/] — {escape(s.detail)}")
    if s.window is not None:
        out.print(f"formation error measured from t = {s.window[0]:.1f} s to {s.window[1]:.1f} s")
    if s.reported is not None:
        out.print(f"the flight reported: {escape(s.reported)}")


def cmd_replay(args: argparse.Namespace, out: Console) -> int:
    from apf_mav.cli import UsageError
    from apf_mav.mission import Mission, parse_override

    if args.set and not args.replan:
        raise UsageError("--set only changes what --replan computes: add --replan")
    if args.replan and not args.mission:
        raise UsageError("--replan needs --mission (the planner to run)")
    mission = Mission.from_yaml(args.mission) if args.mission else None
    origin = None
    if mission is not None and mission.origin is not None:
        o = mission.origin
        origin = (o.lat, o.lon, o.alt)
    log = read_log(args.log, origin=origin)
    summary = summarise(log, mission)
    _print_summary(out, log, summary, mission.name if mission is not None else "")
    if args.replan:
        assert mission is not None
        runs = [("recorded mission", mission)]
        if args.set:
            overrides = dict(parse_override(s) for s in args.set)
            runs.append((", ".join(args.set), mission.with_overrides(overrides)))
        table = Table("planner", *[f"{v.id} max / RMS (m/s)" for v in mission.vehicles])
        for label, m in runs:
            r = replan(log, m)
            table.add_row(
                escape(label),
                *[
                    f"{_m(r.max_diff[v.id])} / {_m(r.rms_diff[v.id])} ({r.compared[v.id]})"
                    for v in mission.vehicles
                ],
            )
        span = (
            "every tick"
            if r.window is None
            else f"the mission phase, t = {r.window[0]:.1f} to {r.window[1]:.1f} s"
        )
        out.print(f"re-planned vs recorded setpoints over {span}: |Δv| max / RMS (ticks compared)")
        out.print(table)
    if args.csv:
        files = write_csv(log, mission, args.csv)
        out.print(f"{len(files)} CSV file(s) written to {escape(str(args.csv))}")
    if args.plot:
        plot_replay(summary, mission, args.plot)
        out.print(f"plot written to {escape(str(args.plot))}")
    if args.stream:
        out.print(f"streaming to {escape(args.stream)} at ×{args.speed:g} ...")
        sent = stream(log, args.stream, args.speed)
        out.print(f"{sent} packets sent")
    return 0


def add_replay_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``replay`` verb to the ``apf-mav`` parser's subparsers."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "replay", help="summarise, plot, re-plan, export or re-stream a .tlog / .ulg"
    )
    p.add_argument("log", metavar="LOG", help="a MAVLink .tlog or a PX4 .ulg")
    p.add_argument("--mission", metavar="FILE", help="the mission flown (names, frame, slots)")
    p.add_argument("--plot", metavar="FILE.png", help="paths, clearance, separation, ... plot")
    p.add_argument(
        "--replan", action="store_true", help="re-run the planner and compare with the setpoints"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="with --replan: also re-plan with this override (e.g. planner.k_obs=20)",
    )
    p.add_argument("--stream", metavar="URL", help="re-send the log as live MAVLink to URL")
    p.add_argument(
        "--speed", type=float, default=1.0, metavar="K", help="--stream at K × real time"
    )
    p.add_argument("--csv", metavar="DIR", help="write one CSV per vehicle into DIR")
    p.set_defaults(handler=cmd_replay)
    return p
