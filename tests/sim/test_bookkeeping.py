"""The simulator's outcome bookkeeping is pruned but exact (docs/design.md §4.9).

Each pruned computation — :func:`geometry.min_clearance` through the axes' k-d tree,
:func:`geometry.min_separations` through windows of near pairs, the simulator's trajectory
clearance through stride bounds — is checked against the all-pairs computation it replaces,
kept here as the oracle, on seeded random fields with cones, points above the tops, below
z = 0 (where cones widen) and inside obstacles. Each field is also checked to exercise the
step that pruning could get wrong: the nearest axes alone, the first frame's nearest pair
alone, the strided steps alone would each give a different answer on it.
"""

from __future__ import annotations

import importlib
import math
from typing import Any

import numpy as np
import pytest

from apf_mav.core import geometry
from apf_mav.core.geometry import FloatArray, Obstacles
from apf_mav.mission import Mission
from apf_mav.sim import simulate, simulate_batch
from tests.support.paths import MISSIONS

# ``apf_mav.sim.simulate`` the attribute is the function; the module holds the helpers.
sim_module = importlib.import_module("apf_mav.sim.simulate")

SEED = 1234


# ----------------------------------------------------------------------------------------
# Oracles: the all-pairs computations the simulator used before pruning


def dense_min_clearance(points: FloatArray, obs: Obstacles) -> FloatArray:
    """(k,) min over every obstacle of :func:`geometry.clearance`, every pair computed."""
    if not len(obs):
        return np.full(len(points), np.inf)
    pi, pj = geometry.dense_pairs(len(points), len(obs))
    dist, _ = geometry.clearance(points, obs, pi, pj)
    table: FloatArray = dist.reshape(len(points), len(obs)).min(axis=1)
    return table


def dense_trajectory_clearance(positions: FloatArray, obs: Obstacles) -> FloatArray:
    steps, n, _ = positions.shape
    every = dense_min_clearance(positions.reshape(-1, 3), obs)
    per_drone: FloatArray = every.reshape(steps, n).min(axis=0)
    return per_drone


def dense_separations(frames: FloatArray) -> FloatArray:
    """(t,) each frame's least distance over every pair of drones."""
    n = frames.shape[1]
    if n < 2:
        return np.full(len(frames), np.inf)
    i, k = np.triu_indices(n, 1)
    sep: FloatArray = np.linalg.norm(frames[:, i] - frames[:, k], axis=2).min(axis=1)
    return sep


# ----------------------------------------------------------------------------------------
# Fields


def random_field(rng: np.random.Generator, m: int, side: float) -> Obstacles:
    """m cylinders and cones (about a third) on a square, radii 0.5–6 m, heights 3–60 m."""
    return Obstacles.from_arrays(
        rng.uniform(0.0, side, (m, 2)),
        rng.uniform(0.5, 6.0, m),
        rng.uniform(3.0, 60.0, m),
        rng.random(m) < 0.35,
    )


def probe_points(rng: np.random.Generator, obs: Obstacles, side: float, k: int) -> FloatArray:
    """Points everywhere: over the field (z −20 … 80: below ground, among, above the tops),
    well outside it, close around (and inside) obstacles, and exactly on axes."""
    spread = np.column_stack(
        (rng.uniform(-0.2 * side, 1.2 * side, (k, 2)), rng.uniform(-20.0, 80.0, k))
    )
    few = k // 10
    far = np.column_stack((rng.uniform(3 * side, 4 * side, (few, 2)), rng.uniform(0, 50, few)))
    j = rng.integers(0, len(obs), k)
    phi = rng.uniform(0, 2 * math.pi, k)
    rxy = rng.uniform(0.0, 1.5, k) * obs.radius[j]
    z = obs.height[j] + rng.uniform(-15.0, 5.0, k)
    around = np.column_stack(
        (obs.center[j, 0] + rxy * np.cos(phi), obs.center[j, 1] + rxy * np.sin(phi), z)
    )
    on_axis = np.column_stack((obs.center[j[:5]], obs.height[j[:5]] - 1.0))
    return np.vstack((spread, far, around, on_axis))


def nearest_axes_only(points: FloatArray, obs: Obstacles) -> FloatArray:
    """What the pruned search would answer without its second query: the nearest axes."""
    _, near = obs.axis_tree.query(points[:, :2], k=geometry.NEAREST_AXES)
    pi = np.repeat(np.arange(len(points)), geometry.NEAREST_AXES)
    dist, _ = geometry.clearance(points, obs, pi, near.reshape(-1))
    best: FloatArray = dist.reshape(len(points), -1).min(axis=1)
    return best


# ----------------------------------------------------------------------------------------
# Point clearance


@pytest.mark.parametrize("seed", range(4))
def test_pruned_min_clearance_equals_the_dense_table(seed: int) -> None:
    rng = np.random.default_rng(SEED + seed)
    side = 120.0
    obs = random_field(rng, 400, side)
    points = probe_points(rng, obs, side, 1500)
    want = dense_min_clearance(points, obs)
    got = geometry.pruned_min_clearance(points, obs)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # The default picks the k-d tree for this many obstacles, with the same answer.
    assert len(obs) > geometry.DENSE_MAX_OBSTACLES
    np.testing.assert_allclose(geometry.min_clearance(points, obs), want, rtol=1e-12, atol=1e-12)
    # The field exercises what pruning could get wrong.
    assert (want < 0).sum() > 50  # inside obstacles
    assert (points[:, 2] > obs.height.max()).sum() > 20  # above every top
    assert (points[:, 2] < 0).sum() > 50  # below z = 0, where cones are wider than at the base
    missed = nearest_axes_only(points, obs) > want + 1e-9
    assert missed.sum() > 20  # the second query finds a nearer obstacle for these


@pytest.mark.parametrize("m", [1, 2, 3, 4, 5, 6, 30])
def test_few_obstacles_give_the_same_clearance_dense_or_pruned(m: int) -> None:
    rng = np.random.default_rng(SEED + m)
    obs = random_field(rng, m, 40.0)
    points = probe_points(rng, obs, 40.0, 300)
    want = dense_min_clearance(points, obs)
    np.testing.assert_allclose(geometry.min_clearance(points, obs), want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        geometry.min_clearance(points, obs, dense_max=0), want, rtol=1e-12, atol=1e-12
    )


def test_pruned_min_clearance_of_nothing() -> None:
    obs = random_field(np.random.default_rng(SEED), 60, 50.0)
    assert geometry.pruned_min_clearance(np.zeros((0, 3)), obs).shape == (0,)
    np.testing.assert_array_equal(
        geometry.pruned_min_clearance(np.zeros((3, 3)), Obstacles.empty()), np.inf
    )


def test_widest_at_or_below_bounds_every_obstacle() -> None:
    rng = np.random.default_rng(SEED)
    obs = random_field(rng, 200, 100.0)
    z = rng.uniform(-50.0, 80.0, 400)
    widest = obs.widest_at_or_below(z)
    for zk, wk in zip(z, widest, strict=True):
        # The radius at or below zk: at min(zk, h), growing downwards for cones.
        at = obs.rim + obs.slope * np.minimum(zk - obs.height, 0.0)
        assert at.max() <= wk + 1e-12


# ----------------------------------------------------------------------------------------
# Separation


def swarm(rng: np.random.Generator, t: int, n: int, side: float, speed: float) -> FloatArray:
    """(t, n, 3) drones on random walks, a fifth of them starting in a tight cluster."""
    start = np.column_stack((rng.uniform(0, side, (n, 2)), rng.uniform(0, 30, n)))
    cluster = max(n // 5, 1)
    start[1:cluster] = start[0] + rng.normal(0.0, 1.0, (cluster - 1, 3))
    steps = rng.normal(0.0, speed, (t, n, 3))
    steps[0] = 0.0
    frames: FloatArray = start + np.cumsum(steps, axis=0)
    return frames


@pytest.mark.parametrize(("n", "speed"), [(150, 0.3), (150, 3.0), (80, 0.05)])
def test_pruned_separations_equal_every_pair(n: int, speed: float) -> None:
    rng = np.random.default_rng(SEED + n)
    frames = swarm(rng, 45, n, 200.0, speed)
    want = dense_separations(frames)
    assert n > geometry.DENSE_MAX_DRONES
    got = geometry.min_separations(frames)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # The closest pair changes within windows: the first frame's alone would be wrong.
    window = geometry.SEPARATION_WINDOW
    i, k = np.triu_indices(n, 1)
    first_pair = []
    for s in range(0, len(frames), window):
        d = np.linalg.norm(frames[s, i] - frames[s, k], axis=1)
        p = int(np.argmin(d))
        win = frames[s : s + window]
        first_pair.append(np.linalg.norm(win[:, i[p]] - win[:, k[p]], axis=1))
    assert (np.concatenate(first_pair) > want + 1e-9).any()


def test_separations_see_a_far_pair_closing_while_the_near_pair_parts() -> None:
    """The worst case of a window: the closest pair of its first frame flies apart at the
    window's full drift D, another pair just beyond s + 2D closes in at it."""
    window = geometry.SEPARATION_WINDOW
    v = 1.0  # m per frame, each moving drone
    drift = v * (window - 1)
    grid = np.stack(np.meshgrid(np.arange(10), np.arange(10)), axis=-1).reshape(-1, 2) * 50.0
    start = np.column_stack((grid, np.zeros(len(grid)))) + np.array([1000.0, 0.0, 0.0])
    start[:4] = [(0, 0, 0), (1, 0, 0), (500, 0, 0), (500 + 1 + 2 * drift + 0.5, 0, 0)]
    t = np.arange(window)[:, None]
    frames = np.repeat(start[None], window, axis=0)
    frames[:, 0, 0] -= v * t[:, 0]
    frames[:, 1, 0] += v * t[:, 0]
    frames[:, 2, 0] += v * t[:, 0]
    frames[:, 3, 0] -= v * t[:, 0]
    want = dense_separations(frames)
    assert want[-1] == pytest.approx(1.5)  # the closing pair, not the parting one (15 m)
    np.testing.assert_allclose(geometry.min_separations(frames), want, rtol=1e-12)


def test_separations_of_a_few_drones_dense_or_pruned() -> None:
    rng = np.random.default_rng(SEED)
    for n in (2, 3, 10, 64):
        frames = swarm(rng, 30, n, 50.0, 1.0)
        want = dense_separations(frames)
        np.testing.assert_allclose(geometry.min_separations(frames), want, rtol=1e-12)
        np.testing.assert_allclose(geometry.min_separations(frames, dense_max=0), want, rtol=1e-12)


def test_separations_of_one_drone_and_of_no_frames() -> None:
    np.testing.assert_array_equal(geometry.min_separations(np.zeros((4, 1, 3))), np.inf)
    assert geometry.min_separations(np.zeros((0, 100, 3))).shape == (0,)
    frames = swarm(np.random.default_rng(SEED), 5, 100, 100.0, 1.0)
    frames[:, 7] = frames[:, 3]  # two drones in one place
    np.testing.assert_array_equal(geometry.min_separations(frames), 0.0)


# ----------------------------------------------------------------------------------------
# Trajectory clearance (strided bounds, then the steps that could lower a minimum)


def trajectories(
    rng: np.random.Generator, obs: Obstacles, steps: int, n: int, side: float
) -> FloatArray:
    """(steps, n, 3): straight flights at 0.5 m per step across the field, through and over
    obstacles, some from below z = 0."""
    start = np.column_stack((rng.uniform(0, side, (n, 2)), rng.uniform(-10.0, 70.0, n)))
    heading = rng.normal(size=(n, 3)) * np.array([1.0, 1.0, 0.1])
    heading /= np.linalg.norm(heading, axis=1, keepdims=True)
    t = np.arange(steps)[:, None, None]
    path: FloatArray = start + 0.5 * t * heading
    return path


@pytest.mark.parametrize(
    ("m", "steps", "n"), [(300, 400, 40), (300, 12, 40), (6, 300, 6), (0, 50, 3), (50, 17, 5)]
)
def test_trajectory_clearance_equals_every_step(m: int, steps: int, n: int) -> None:
    rng = np.random.default_rng(SEED + m + steps)
    side = max(30.0, math.sqrt(m * 100.0))
    obs = random_field(rng, m, side) if m else Obstacles.empty()
    positions = trajectories(rng, obs, steps, n, side)
    want = dense_trajectory_clearance(positions, obs)
    got = sim_module._trajectory_clearance(positions, obs)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    if m and steps > 2 * sim_module.CLEARANCE_STRIDE:
        assert (want < 0).any()  # some flights go through an obstacle
        # Some drone's least clearance falls between the strided steps.
        strided = positions[:: sim_module.CLEARANCE_STRIDE]
        assert (dense_trajectory_clearance(strided, obs) > want + 1e-9).any()


# ----------------------------------------------------------------------------------------
# End to end: simulate reports what the all-pairs bookkeeping would


def field_mission(seed: int, n: int, m: int, travel: float = 60.0) -> dict[str, Any]:
    """One leader and n − 1 followers starting on their slots among m obstacles."""
    rng = np.random.default_rng(seed)
    side = math.sqrt(m * 100.0)
    obs = random_field(rng, m, side)
    X = np.column_stack((rng.uniform(0, side, (n, 2)), rng.uniform(5.0, 40.0, n)))
    while True:
        goal = X[0] + np.array([travel, 0.0, 0.0])
        bad = geometry.min_clearance(X, obs) < 1.0
        bad[0] |= geometry.min_clearance(goal[None], obs)[0] < 1.0
        if not bad.any():
            break
        X[bad] = np.column_stack(
            (rng.uniform(0, side, (int(bad.sum()), 2)), rng.uniform(5.0, 40.0, int(bad.sum())))
        )
    vehicles: list[dict[str, Any]] = [
        {"id": "leader", "role": "leader", "start": X[0].tolist(), "system_id": 1}
    ]
    vehicles += [
        {
            "id": f"f{i}",
            "role": "follower",
            "start": X[i].tolist(),
            "slot": {"offset": (X[i] - X[0]).tolist()},
            "system_id": i + 1,
        }
        for i in range(1, n)
    ]
    obstacles = [
        {
            "type": "cone" if obs.is_cone[j] else "cylinder",
            "center": obs.center[j].tolist(),
            "radius": float(obs.radius[j]),
            "height": float(obs.height[j]),
        }
        for j in range(m)
    ]
    return {
        "version": 1,
        "name": f"field-{seed}",
        "ground": None,
        "goal": goal.tolist(),
        "vehicles": vehicles,
        "obstacles": obstacles,
    }


def assert_bookkeeping_exact(result: Any, mission: Mission) -> None:
    obs = Obstacles.from_specs(mission.obstacles)
    per_drone = dense_trajectory_clearance(result.positions, obs)
    np.testing.assert_allclose(result.clearance_per_drone, per_drone, rtol=1e-12, atol=1e-12)
    assert result.min_obstacle_clearance == pytest.approx(per_drone.min(), rel=1e-12)
    sep = dense_separations(result.positions).min()
    assert result.min_separation == pytest.approx(sep, rel=1e-12)


def test_simulate_of_a_large_field_reports_the_all_pairs_figures() -> None:
    mission = Mission.from_dict(field_mission(SEED, 80, 200))
    result = simulate(mission, max_steps=60)
    assert result.steps > 2 * sim_module.CLEARANCE_STRIDE
    assert_bookkeeping_exact(result, mission)


def test_simulate_of_the_paper_formation_reports_the_all_pairs_figures() -> None:
    mission = Mission.from_yaml(MISSIONS / "paper_formation.yaml")
    result = simulate(mission)
    assert result.outcome == "reached"
    assert_bookkeeping_exact(result, mission)


def test_batch_bookkeeping_uses_each_missions_own_obstacles() -> None:
    missions = [Mission.from_dict(field_mission(SEED + s, 70, 120)) for s in range(2)]
    for result, mission in zip(simulate_batch(missions, max_steps=30), missions, strict=True):
        assert_bookkeeping_exact(result, mission)


def test_the_history_grows_without_changing_the_run(monkeypatch: pytest.MonkeyPatch) -> None:
    mission = Mission.from_yaml(MISSIONS / "paper_formation.yaml")
    whole = simulate(mission, max_steps=300)
    monkeypatch.setattr(sim_module, "HISTORY_ROWS", 7)
    grown = simulate(mission, max_steps=300)
    assert grown.steps == whole.steps
    np.testing.assert_array_equal(grown.positions, whole.positions)
    np.testing.assert_array_equal(grown.goal_distance, whole.goal_distance)
    assert grown.outcome == whole.outcome
