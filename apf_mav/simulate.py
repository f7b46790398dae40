"""Offline simulator: ideal kinematics at the paper's fixed step d.

Every drone moves ``min(d, ρ_g)`` along its planner direction each step (DESIGN.md §4.8).
The run ends with the first of (DESIGN.md §4.9):

* ``collided`` — a true 3-D obstacle clearance below ``vehicle_radius``, or two drones
  closer than twice it;
* ``reached`` — the leader within ``goal_tolerance`` of the goal and every follower within
  ``slot_tolerance`` of its slot, at the same step;
* ``trapped`` — a drone away from its target has moved less than 0.5 m over the last 400
  steps;
* ``timeout`` — ``max_steps`` steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from apf_mav import geometry
from apf_mav.config import Method
from apf_mav.geometry import FloatArray
from apf_mav.planner import Event, FleetState, Planner

if TYPE_CHECKING:
    from apf_mav.mission import Mission

Outcome = Literal["reached", "trapped", "collided", "timeout"]
OUTCOMES: tuple[Outcome, ...] = ("reached", "trapped", "collided", "timeout")

#: DESIGN.md §4.9: "moved less than 0.5 m over the last 400 steps".
TRAP_STEPS = 400
TRAP_DISTANCE = 0.5


@dataclass(frozen=True)
class SimResult:
    """What one offline run produced.

    Attributes
    ----------
    outcome : reached | trapped | collided | timeout
    steps : number of steps taken
    positions : (steps + 1, n, 3) every drone's position at every step
    goal_distance : (steps + 1, n) ρ_g of every drone (to the goal or its slot)
    min_obstacle_clearance : smallest true 3-D clearance of any drone to any obstacle
    clearance_per_drone : (n,) the same per drone
    min_separation : smallest distance between two drones (inf for one drone)
    events : local-minimum detections and escapes
    path_lengths : (n,) metres flown
    formation_error : (n,) final distance of each drone to its target
    method : the planner method used
    detail : one line on why the run ended
    """

    outcome: Outcome
    steps: int
    positions: FloatArray
    goal_distance: FloatArray
    min_obstacle_clearance: float
    clearance_per_drone: FloatArray
    min_separation: float
    events: tuple[Event, ...]
    path_lengths: FloatArray
    formation_error: FloatArray
    method: Method
    detail: str

    @property
    def max_formation_error(self) -> float:
        """Largest final distance of a follower to its slot (0 without followers)."""
        followers = self.formation_error[1:] if len(self.formation_error) > 1 else np.zeros(1)
        return float(np.max(followers))


def default_max_steps(mission: Mission) -> int:
    """3·|goal − start|/d + 1500 (DESIGN.md §3)."""
    span = float(np.linalg.norm(mission.goal_array - mission.starts[mission.leader_index]))
    return int(3.0 * span / mission.planner.step) + 1500


def simulate(
    mission: Mission, method: Method | None = None, max_steps: int | None = None
) -> SimResult:
    """Fly ``mission`` offline with the planner; see the module docs for the outcomes."""
    planner = Planner.from_mission(mission, method)
    cfg = planner.config
    limit = max_steps or cfg.max_steps or default_max_steps(mission)
    X = mission.starts.astype(float).copy()
    n = len(X)
    obs = planner.obstacles
    index = planner.index
    radius = cfg.vehicle_radius
    positions = np.empty((limit + 1, n, 3))
    goal_distance = np.empty((limit + 1, n))
    positions[0] = X
    state = planner.initial_state()
    events: list[Event] = []
    outcome: Outcome = "timeout"
    detail = f"max_steps {limit} reached"
    step = 0
    tri = np.triu_indices(n, 1)
    while True:
        commands, state = planner.step(FleetState(X), state)
        goal_distance[step] = commands.goal_distance
        events.extend(commands.events)
        hit = _collision(X, obs, index, radius, tri)
        if hit:
            outcome, detail = "collided", hit
            break
        if np.all(commands.goal_distance <= planner.tolerance):
            outcome, detail = "reached", f"formation at goal after {step} steps"
            break
        if step >= TRAP_STEPS:
            moved = np.linalg.norm(X - positions[step - TRAP_STEPS], axis=1)
            stuck = (moved < TRAP_DISTANCE) & (commands.goal_distance > planner.tolerance)
            if stuck.any():
                i = int(np.flatnonzero(stuck)[0])
                outcome = "trapped"
                detail = (
                    f"drone {i} moved {moved[i]:.2f} m in {TRAP_STEPS} steps, "
                    f"{commands.goal_distance[i]:.2f} m from its target"
                )
                break
        if step >= limit:
            break
        X = X + commands.displacement
        step += 1
        positions[step] = X

    positions = positions[: step + 1]
    goal_distance = goal_distance[: step + 1]
    per_drone = _trajectory_clearance(positions, obs)
    seg = np.linalg.norm(np.diff(positions, axis=0), axis=2)
    return SimResult(
        outcome=outcome,
        steps=step,
        positions=positions,
        goal_distance=goal_distance,
        min_obstacle_clearance=float(per_drone.min()) if n else float("inf"),
        clearance_per_drone=per_drone,
        min_separation=_min_separation(positions),
        events=tuple(events),
        path_lengths=seg.sum(axis=0),
        formation_error=goal_distance[-1].copy(),
        method=cfg.method,
        detail=detail,
    )


def _collision(
    X: FloatArray,
    obs: geometry.Obstacles,
    index: geometry.PairIndex,
    radius: float,
    tri: tuple[np.ndarray, np.ndarray],
) -> str:
    """One line naming the first collision at positions X, or '' if none."""
    if len(obs):
        pi, pj = index.pairs(X, radius)
        if len(pi):
            dist, _ = geometry.clearance(X, obs, pi, pj)
            bad = dist < radius
            if bad.any():
                p = int(np.flatnonzero(bad)[0])
                return f"drone {pi[p]} hit obstacle {pj[p]} (clearance {dist[p]:.3f} m)"
    if len(tri[0]):
        sep = np.linalg.norm(X[tri[0]] - X[tri[1]], axis=1)
        bad = sep < 2.0 * radius
        if bad.any():
            p = int(np.flatnonzero(bad)[0])
            return f"drones {tri[0][p]} and {tri[1][p]} collided (separation {sep[p]:.3f} m)"
    return ""


def _trajectory_clearance(positions: FloatArray, obs: geometry.Obstacles) -> FloatArray:
    """Per-drone minimum true clearance over a whole trajectory (steps, n, 3)."""
    steps, n, _ = positions.shape
    if len(obs) == 0:
        return np.full(n, np.inf)
    flat = positions.reshape(-1, 3)
    best = np.full(len(flat), np.inf)
    chunk = max(1, 200_000 // max(len(obs), 1))
    for start in range(0, len(flat), chunk):
        best[start : start + chunk] = geometry.min_clearance(flat[start : start + chunk], obs)
    return best.reshape(steps, n).min(axis=0)


def _min_separation(positions: FloatArray) -> float:
    n = positions.shape[1]
    if n < 2:
        return float("inf")
    i, k = np.triu_indices(n, 1)
    return float(np.linalg.norm(positions[:, i] - positions[:, k], axis=2).min())
