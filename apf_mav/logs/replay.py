"""``apf-mav replay LOG``: what a recorded flight did, measured.

Works on any log :func:`apf_mav.logs.reader.read_log` reads. With a mission, vehicles get
their mission ids and the mission's frame, obstacles and slots; without one they are named
by system id (``sys1``) and only what needs no mission is measured.

How a recorded flight is measured (docs/design.md §4.9, in flight terms):

* *airborne* — EXTENDED_SYS_STATE says in the air (else armed, else always, for a log of
  bare positions); *flight time* and *path length* count airborne time only;
* fleet quantities (separation, formation error, outcome) are taken on one time grid, each
  vehicle linearly interpolated between its own samples, never extrapolated;
* *formation error* of a follower is its distance to ``leader + slot offset``, from the
  moment the formation is first formed up (every follower within ``flight.slot_tolerance``,
  all airborne) until it arrives (or, if it never does, until the last moment all are
  airborne): the climb to the start and the return home are not formation flight;
* *outcome* — a flight that says how it ended is taken at its word, in its words; the
  measured rules judge only the time before that ending (what follows it — holding after an
  abort, the return, the landing — is not the mission):

  1. ``collided`` — a clearance below ``vehicle_radius`` or two vehicles closer than twice
     it, while airborne, at any time in the log (also after the flight's ending);
  2. the controller's first ending event (:func:`~apf_mav.logs.events.flight_ending`):
     ``interrupted`` (a signal), ``aborted`` (with the reason it gave; a flight error too),
     ``reached`` (it arrived);
  3. otherwise, the first of ``reached`` (leader within ``flight.goal_tolerance`` of the
     goal and every follower within ``flight.slot_tolerance`` of its slot at one instant)
     and ``trapped`` (airborne, away from its target, moved less than 0.5 m in the time the
     planner takes for 400 steps at cruise speed); else ``timeout``.

  A trap seen before a flight's abort or signal is added to the detail.

With a mission, the log's vehicles must be the mission's: :func:`match_mission` says
which system ids one has and the other lacks.

:mod:`~apf_mav.logs.replan` re-plans a log, :mod:`~apf_mav.logs.export` writes it out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from apf_mav.core import formation, geometry
from apf_mav.core.geometry import FloatArray, Obstacles
from apf_mav.logs.events import Ending, flight_ending, mission_window, reported_outcome
from apf_mav.logs.series import TelemetryLog, VehicleLog
from apf_mav.logs.tlog import GOAL_DISTANCE_DIAGNOSTIC
from apf_mav.mission import Mission
from apf_mav.sim.simulate import TRAP_DISTANCE, TRAP_STEPS

__all__ = [
    "FleetTrack",
    "MissionMatch",
    "NamedVehicle",
    "ReplaySummary",
    "VehicleSummary",
    "fleet_track",
    "match_mission",
    "named_vehicles",
    "obstacle_labels",
    "summarise",
]

# Trapped is the simulator's rule (docs/design.md §4.9), imported so both mean the same:
# moved less than TRAP_DISTANCE over TRAP_STEPS planner steps.
#: The fleet grid never has more points than this (its step grows for very long logs).
MAX_GRID = 2_000_000
#: The fleet grid's step is never finer than this (seconds).
MIN_GRID_STEP = 0.01


# --- vehicles and the fleet grid ----------------------------------------------------------
@dataclass(frozen=True)
class NamedVehicle:
    system_id: int
    id: str
    index: int | None  # index in the mission's vehicles, None if not in the mission
    log: VehicleLog


def named_vehicles(log: TelemetryLog, mission: Mission | None) -> list[NamedVehicle]:
    """The log's vehicles with their names: the mission's first (in mission order), then any
    system the mission does not name."""
    out: list[NamedVehicle] = []
    taken: set[int] = set()
    if mission is not None:
        for i, v in enumerate(mission.vehicles):
            if v.system_id in log.vehicles:
                out.append(NamedVehicle(v.system_id, v.id, i, log.vehicles[v.system_id]))
                taken.add(v.system_id)
    for sid, vl in log.vehicles.items():
        if sid not in taken:
            out.append(NamedVehicle(sid, f"sys{sid}", None, vl))
    return out


def _ids(ids: Sequence[int]) -> str:
    return ", ".join(map(str, ids))


@dataclass(frozen=True)
class MissionMatch:
    """How a log's vehicles (system ids) agree with a mission's.

    Attributes
    ----------
    log_ids : the log's vehicles' system ids
    mission_ids : (id, system id) of the mission's vehicles, in mission order
    missing : the mission's vehicles the log lacks
    extra : the log's system ids the mission does not name
    one_vehicle_format : the log holds one vehicle by its format (a PX4 ULog)
    """

    log_ids: tuple[int, ...]
    mission_ids: tuple[tuple[str, int], ...]
    missing: tuple[tuple[str, int], ...]
    extra: tuple[int, ...]
    one_vehicle_format: bool

    @property
    def agrees(self) -> bool:
        return not self.missing and not self.extra

    @property
    def fatal(self) -> bool:
        """The mission cannot be the one flown: the log has a vehicle the mission does not
        name (it would measure it against the wrong obstacles, under the wrong name), or
        lacks mission vehicles without being a one-vehicle format."""
        if self.extra or len(self.missing) == len(self.mission_ids):
            return True
        return bool(self.missing) and not self.one_vehicle_format

    def describe(self) -> str:
        """One line: the counts and system ids of both, what each lacks."""
        if self.agrees:
            return f"the log's {len(self.log_ids)} vehicle(s) are the mission's"
        named = ", ".join(f"{i} = {sid}" for i, sid in self.mission_ids)
        parts = [
            f"the log has {len(self.log_ids)} vehicle(s) (system id(s) {_ids(self.log_ids)}), "
            f"the mission names {len(self.mission_ids)} ({named})"
        ]
        if self.extra:
            parts.append(f"in the log, not in the mission: system id(s) {_ids(self.extra)}")
        if self.missing:
            lacks = ", ".join(f"{i} (system id {sid})" for i, sid in self.missing)
            parts.append(f"in the mission, not in the log: {lacks}")
        if not self.fatal:
            parts.append("a ULog holds one vehicle: fleet figures need the flight's .tlog")
        return "; ".join(parts)


def match_mission(log: TelemetryLog, mission: Mission) -> MissionMatch:
    """Compare the log's vehicles with the mission's, by system id."""
    mission_ids = tuple((v.id, v.system_id) for v in mission.vehicles)
    wanted = {sid for _, sid in mission_ids}
    return MissionMatch(
        log_ids=tuple(log.vehicles),
        mission_ids=mission_ids,
        missing=tuple((i, sid) for i, sid in mission_ids if sid not in log.vehicles),
        extra=tuple(sid for sid in log.vehicles if sid not in wanted),
        one_vehicle_format=log.format == "ulog",
    )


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
    # to its mission slot (leader + offset), in the mission window: mean, p95, max (m)
    formation_error: tuple[float, float, float] | None = None
    # to the slot it was flown to (the mission's, narrowed past obstacles), as the planner
    # recorded it every tick; None for a log without the planner's diagnostic
    flown_slot_error: tuple[float, float, float] | None = None
    modes: dict[str, float] = field(default_factory=dict)  # mode -> seconds


@dataclass
class ReplaySummary:
    vehicles: list[VehicleSummary]
    # collided | interrupted | aborted | reached | trapped | timeout; None without a mission
    outcome: str | None
    detail: str
    duration: float
    missing: list[str]  # mission vehicles absent from the log
    reported: str | None  # the flight's own outcome event, if the log has one
    window: tuple[float, float] | None  # the formation-error window (s)
    track: FleetTrack
    named: list[NamedVehicle]
    clearance_t: dict[str, FloatArray] = field(default_factory=dict)  # id -> (g,) min clearance
    separation_t: dict[str, FloatArray] = field(default_factory=dict)  # id -> (g,) nearest
    # id -> (g,) error where it is measured (in the window, all airborne), nan elsewhere
    formation_t: dict[str, FloatArray] = field(default_factory=dict)
    ending: Ending | None = None  # the controller's first ending event, if the log has one
    match: MissionMatch | None = None  # the log's vehicles against the mission's


def obstacle_labels(mission: Mission) -> list[str]:
    return [f"{i}:{o.type}" for i, o in enumerate(mission.obstacles)]


def _first_time(t: FloatArray, mask: np.ndarray) -> float | None:
    hit = np.flatnonzero(mask)
    return float(t[hit[0]]) if len(hit) else None


def summarise(log: TelemetryLog, mission: Mission | None = None) -> ReplaySummary:
    """Measure every vehicle and, with a mission, the fleet (see the module docs)."""
    named = named_vehicles(log, mission)
    controller = mission.flight.controller_system_id if mission is not None else None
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
                cl = geometry.clearances(v.position, obs)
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
        reported=reported_outcome(log, controller),
        window=None,
        track=track,
        named=named,
        ending=flight_ending(log, controller),
    )
    _time_series(summary, obs)
    if mission is not None:
        summary.match = match_mission(log, mission)
        summary.missing = [i for i, _ in summary.match.missing]
        _fleet(summary, mission, obs, mission_window(log, controller))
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
                c[ok] = geometry.clearances(pts[ok], obs).min(axis=1)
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
    ending = summary.ending
    # The measured rules judge the flight up to its own ending (all of it without one).
    t_end = ending.t if ending is not None else math.inf
    before_end = t <= t_end
    followers = [k for k in in_mission if k != leader]
    # The mission's vehicles in mission order (nan for one the log lacks), for the one
    # formation-error formula.
    in_order = np.full((len(t), len(mission.vehicles), 3), np.nan)
    for k in in_mission:
        in_order[:, named[k].index] = P[:, k]
    with np.errstate(invalid="ignore"):
        goal_err = np.linalg.norm(P[:, leader] - mission.goal_array, axis=1)
        slot_err = formation.formation_errors(in_order, mission.slot_offsets, mission.leader_index)
        err = {k: slot_err[:, named[k].index] for k in followers}
        all_air = np.asarray(track.airborne[:, in_mission].all(axis=1), dtype=bool)
        slots_ok = np.ones(len(t), dtype=bool)
        for k in followers:
            slots_ok &= err[k] <= fc.slot_tolerance
        reached_mask = (goal_err <= fc.goal_tolerance) & slots_ok & all_air & before_end
        t_reached = _first_time(t, reached_mask)
        t_formed = _first_time(t, slots_ok & all_air & before_end)

    t_hit, hit_detail = _collision(summary, in_mission, obs, pc.vehicle_radius)

    # Trapped: airborne, away from its target, < TRAP_DISTANCE in the window, after form-up,
    # and all of that window before the flight's own ending.
    window = TRAP_STEPS * pc.step / fc.cruise_speed
    start = t_formed if t_formed is not None else _first_time(t, all_air & before_end)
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
                        & before_end[lag:]
                    )
                when = _first_time(t[lag:], stuck)
                if when is not None and (t_trap is None or when < t_trap):
                    t_trap = when
                    trap_detail = (
                        f"{named[k].id} moved {float(np.nanmin(moved[stuck])):.2f} m in "
                        f"{window:.1f} s, {float(target_err[lag:][stuck][0]):.2f} m from its "
                        f"target at t = {when:.1f} s"
                    )
    reached_detail = f"formation at the goal at t = {t_reached or 0:.1f} s"
    if t_hit is not None:
        # A contact is the worst a flight can do: it wins whenever it happened.
        summary.outcome, summary.detail = "collided", hit_detail
    elif ending is not None:
        summary.outcome, summary.detail = _flight_word(
            ending, t, goal_err, t_reached, reached_detail, trap_detail
        )
    else:
        events = [
            (tt, name, why)
            for tt, name, why in (
                (t_reached, "reached", reached_detail),
                (t_trap, "trapped", trap_detail),
            )
            if tt is not None
        ]
        if events:
            # The earliest event ends the flight, as in the simulator.
            _, summary.outcome, summary.detail = min(events, key=lambda e: e[0])
        else:
            summary.outcome = "timeout"
            summary.detail = "the log ends before the formation reached the goal"

    # Formation error: the flight's mission phase where its events mark it; else from formed
    # up to arrival (or the last moment all are airborne), never past the flight's ending.
    begin: float | None
    end: float | None
    if phase is not None:
        begin, end = phase
    else:
        end = t_reached
        if end is None:
            airborne_t = t[all_air & before_end]
            end = float(airborne_t[-1]) if len(airborne_t) else None
        begin = t_formed if t_formed is not None else start
    if end is not None:
        end = min(end, t_end)
    if begin is not None and end is not None and begin <= end:
        summary.window = (begin, end)
    for k in followers:
        sel = np.isfinite(err[k]) & all_air
        if summary.window is None:
            sel[:] = False
        else:
            sel &= (t >= summary.window[0]) & (t <= summary.window[1])
        summary.formation_t[named[k].id] = np.where(sel, err[k], np.nan)
        summary.vehicles[k].formation_error = formation.error_stats(err[k][sel])
        # the planner's record is a slot's distance only in the mission phase the flight's
        # events mark (before it, in form-up, it is the distance to a start)
        diag = named[k].log.diagnostics.get(GOAL_DISTANCE_DIAGNOSTIC)
        if diag is not None and phase is not None and summary.window is not None:
            lo, hi = summary.window
            inside = (diag.t >= lo) & (diag.t <= hi)
            flown = np.asarray(diag.values, dtype=float).reshape(len(diag.t), -1)[inside, 0]
            summary.vehicles[k].flown_slot_error = formation.error_stats(flown)


def _collision(
    summary: ReplaySummary, in_mission: list[int], obs: Obstacles, radius: float
) -> tuple[float | None, str]:
    """The first contact (time, detail): clearance on every airborne sample of every
    vehicle, separation on the grid while either is airborne."""
    track, named = summary.track, summary.named
    t, P = track.t, track.positions
    t_hit: float | None = None
    hit_detail = ""
    for k in in_mission:
        v = named[k].log
        if len(obs) and len(v.t):
            c = geometry.clearances(v.position, obs)
            bad = np.flatnonzero((c < radius).any(axis=1) & v.airborne_at(v.t))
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
                    f"(separation {np.nanmin(np.where(up, d, np.nan)):.3f} m)"
                )
    return t_hit, hit_detail


def _flight_word(
    ending: Ending,
    t: FloatArray,
    goal_err: FloatArray,
    t_reached: float | None,
    reached_detail: str,
    trap_detail: str,
) -> tuple[str, str]:
    """(outcome, detail) of a flight that said how it ended."""
    at = np.flatnonzero((t <= ending.t) & np.isfinite(goal_err))
    where = f"; leader {float(goal_err[at[-1]]):.2f} m from the goal" if len(at) else ""
    if ending.kind == "arrived":
        if t_reached is not None:
            return "reached", reached_detail
        return "reached", (
            f"the flight reported arrival at t = {ending.t:.1f} s, but the log never shows "
            f"the formation within the mission's tolerances{where}"
        )
    if ending.kind == "interrupted":
        detail = f"{ending.reason} received at t = {ending.t:.1f} s{where}"
        outcome = "interrupted"
    else:
        said = ending.reason if ending.kind == "aborted" else ending.text
        detail = f"{said} (at t = {ending.t:.1f} s){where}"
        outcome = "aborted"
    if trap_detail:
        detail += f"; before it, {trap_detail}"
    return outcome, detail
