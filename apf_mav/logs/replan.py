"""``replay --replan``: the mission's planner and the flight's own setpoint law re-run on
a log's recorded positions, tick by tick, compared with the setpoints that were sent."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from apf_mav.control import SetpointLaw
from apf_mav.control.barrier import DEFAULT_LAG, LATE_TICK_S, Lag
from apf_mav.control.response import planned_tau
from apf_mav.core.geometry import FloatArray
from apf_mav.errors import TelemetryError
from apf_mav.logs.events import mission_window
from apf_mav.logs.series import Diagnostic, TelemetryLog, VehicleLog
from apf_mav.logs.tlog import GOAL_DISTANCE_DIAGNOSTIC, LAG_DIAGNOSTIC, LATE_TICK_DIAGNOSTIC
from apf_mav.mavlink import autopilot_for
from apf_mav.mission import Mission
from apf_mav.planner import FleetState, FreshSamples, Planner, PlannerState

__all__ = ["GOAL_DISTANCE_DIAGNOSTIC", "RACE_WINDOW", "ReplanResult", "replan"]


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


def lag_of(vehicle: VehicleLog) -> Lag:
    """The response the flight's barrier assumed for ``vehicle``: its autopilot's, from the
    HEARTBEATs of the log (the default for a log without them)."""
    if vehicle.autopilot == 0:
        return DEFAULT_LAG
    return autopilot_for(vehicle.autopilot).lag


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
    and compare the flight's setpoint law (:class:`~apf_mav.control.SetpointLaw`) with the
    setpoints sent.

    Ticks are the controller's setpoint bursts (one setpoint per vehicle). Where the log
    marks ``apf-mav fly``'s mission phase, only its ticks are re-planned, with the planner
    state fresh at its first tick as in the flight; the form-up and return phases fly to
    explicit targets the log does not record. The planner sees each vehicle's latest sample
    recorded at or before the tick's first setpoint, except that
    where the flight recorded its goal distances (DEBUG_VECT ``apf<system id>``) the sample
    within :data:`RACE_WINDOW` s of the tick that matches them is taken: record times and
    what the planner read can disagree by a thread switch. A sample is fresh for the
    planner as in the flight (:class:`~apf_mav.planner.FreshSamples`: new since the last
    tick and a planner step from the last fresh one). The acceleration limit
    starts from each vehicle's previous recorded setpoint. A late tick runs the barrier's
    model on by the lateness the flight recorded (NAMED_VALUE_FLOAT ``late``, every tick;
    in an older log without it, by the lateness the record times show). Ticks before every
    vehicle has been seen are skipped.
    """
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
    # The barrier planned with each vehicle's autopilot's response, as the flight did.
    law = SetpointLaw.for_mission(mission, [lag_of(vl) for vl in vls])
    commanded = np.ones(n, dtype=bool)
    motion = law.start_motion(dt)
    state = planner.initial_state()
    samples = FreshSamples(n, mission.planner.step)  # as the flight's mission phase
    leader = mission.leader_index
    goal = mission.goal_array
    rho_rec = [vl.diagnostics.get(GOAL_DISTANCE_DIAGNOSTIC) for vl in vls]
    last = np.full(n, -2, dtype=np.intp)
    previous = np.zeros((n, 3))
    got: list[list[FloatArray]] = [[] for _ in range(n)]
    want: list[list[FloatArray]] = [[] for _ in range(n)]
    when: list[list[float]] = [[] for _ in range(n)]
    ticks = 0
    sent_at: float | None = None
    late = log.diagnostics.get(LATE_TICK_DIAGNOSTIC)
    lag_rec = [vl.diagnostics.get(LAG_DIAGNOSTIC) for vl in vls]
    model_tau = motion.tau
    for i, j in ranges:
        t0 = float(st[i])
        members = [int(d) for d in sv[i:j]]
        if late is not None:  # the flight recorded each tick's lateness before its setpoints
            k = np.searchsorted(late.t, t0, side="right") - 1
            if k >= 0 and late.values[k] > 0 and (sent_at is None or late.t[k] > sent_at):
                motion = motion.later(float(late.values[k]))
        elif sent_at is not None and t0 - sent_at - dt > LATE_TICK_S:
            motion = motion.later(t0 - sent_at - dt)  # an older log: guessed from the times
        sent_at = float(st[j - 1])
        # the lag the flight fitted each vehicle, recorded before its tick's setpoints
        tau = planned_tau(model_tau, _logged_factor(lag_rec, t0))
        if not np.array_equal(tau, motion.tau):
            motion = motion.with_tau(tau)
        idx = np.array([np.searchsorted(vl.t, t0, side="right") - 1 for vl in vls])
        if window is not None and not window[0] <= t0 <= window[1]:
            for p in range(i, j):
                previous[sv[p]] = sval[p]
            motion = motion.sent(previous)  # the barrier's model follows every tick
            last = idx  # and the flight's freshness of samples
            continue
        if not (idx >= 0).all():
            continue
        if all(r is not None for r in rho_rec):

            def slots_from(lp: FloatArray, state: PlannerState = state) -> FloatArray:
                at = np.zeros((n, 3))
                at[leader] = lp  # the slots the step will narrow to: from the leader alone
                return planner.slot_offsets(at, state)

            idx = _match_samples(vls, idx, t0, rho_rec, leader, slots_from, goal)
        X = np.array([vl.position[k] for vl, k in zip(vls, idx, strict=True)])
        commands, state = planner.step(FleetState(X, fresh=samples(X, idx != last)), state)
        v = law.mission(commands, X, previous, dt, commanded, motion)
        ticks += 1
        for p, d in zip(range(i, j), members, strict=True):
            got[d].append(v[d])
            want[d].append(sval[p])
            when[d].append(float(st[p]))
            previous[d] = sval[p]
        motion = motion.sent(previous)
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


def _logged_factor(records: Sequence[Diagnostic | None], t: float) -> FloatArray:
    """(n,) each vehicle's fitted lag factor in force at ``t``: the last recorded by then
    (1, its model, before any or without a record)."""
    out = np.ones(len(records))
    for i, rec in enumerate(records):
        if rec is not None:
            k = int(np.searchsorted(rec.t, t, side="right")) - 1
            if k >= 0:
                out[i] = float(rec.values[k])
    return out


def _match_samples(
    vls: Sequence[VehicleLog],
    idx: np.ndarray,
    t0: float,
    rho_rec: Sequence[Any],
    leader: int,
    slots_from: Callable[[FloatArray], FloatArray],
    goal: FloatArray,
) -> np.ndarray:
    """The samples (one per vehicle) whose goal distances match the recorded ones at ``t0``:
    the leader's against the goal first, then each follower's against its slot (the offsets
    ``slots_from(leader position)`` gives: the planner's, narrowed as the step narrows them)."""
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
    offsets = slots_from(lp)
    for k in range(len(vls)):
        if k != leader:
            best(k, lp + offsets[k])
    return out
