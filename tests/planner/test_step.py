"""The planner step: pure, equal to a per-drone scalar computation, methods differing as said.

``Planner.step`` is checked against the independent scalar reference (``scalar_reference``):
at a first step no detector can fire (there is no previous potential), so the planner's
force is exactly F_att + Σ_j F_obs + Σ_k F_rep for every drone.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from apf_mav.core import minima
from apf_mav.core.geometry import DENSE_MAX_OBSTACLES, FloatArray, Obstacles
from apf_mav.mission import Mission
from apf_mav.planner import Commands, FleetState, Planner, PlannerState
from apf_mav.planner.config import Method, PlannerConfig
from tests.support import scalar_reference as ref
from tests.support.paths import ROOT

SEED = 1234
REPO = ROOT


def config(**fields: Any) -> PlannerConfig:
    """A planner configuration: Table 1 defaults plus ``fields``."""
    return PlannerConfig.model_validate(fields)


def to_obstacles(obs: list[ref.Obstacle]) -> Obstacles:
    return Obstacles.from_arrays(*ref.obstacle_arrays(obs))


def reference_force(
    cfg: PlannerConfig,
    X: FloatArray,
    T: FloatArray,
    obs: list[ref.Obstacle],
    *,
    improved: bool,
    cap: bool = False,
    floor: FloatArray | None = None,
    reach_cap: float | None = None,
) -> FloatArray:
    """F_all = F_att + Σ_j F_obs + Σ_k F_rep, drone by drone, from the scalar reference."""
    pts = X.tolist()
    out = np.zeros((len(X), 3))
    for i, (x, g) in enumerate(zip(pts, T.tolist(), strict=True)):
        f = np.array(ref.f_att(x, g, cfg.k_att))
        for ob in obs:
            if improved:
                reach = ref.Reach(None if floor is None else float(floor[i]), reach_cap)
                re = cfg.reach_exponent
                f += ref.f_obs_improved(x, g, ob, cfg.k_obs, cfg.rho_0, re, cap, reach)
            else:
                rho, grad = ref.paper_rho(x, ob, cap)
                f += ref.f_obs_traditional(rho, grad, cfg.k_obs, cfg.rho_0)
        f += ref.f_rep(pts, i, cfg.k_rep, cfg.rho_rep0)
        out[i] = f
    return out


def reference_potential(
    cfg: PlannerConfig,
    X: FloatArray,
    T: FloatArray,
    obs: list[ref.Obstacle],
    *,
    improved: bool,
    cap: bool = False,
    floor: FloatArray | None = None,
    reach_cap: float | None = None,
) -> FloatArray:
    """U_all = U_att + Σ_j U_obs + Σ_k U_rep, drone by drone, from the scalar reference."""
    pts = X.tolist()
    out = np.zeros(len(X))
    for i, (x, g) in enumerate(zip(pts, T.tolist(), strict=True)):
        u = ref.u_att(x, g, cfg.k_att)
        rho_g, _ = ref.goal_distance(x, g)
        for ob in obs:
            rho, _ = ref.paper_rho(x, ob, cap)
            if improved:
                reach = ref.Reach(None if floor is None else float(floor[i]), reach_cap)
                u += ref.u_obs_improved(rho, rho_g, cfg.k_obs, cfg.rho_0, cfg.reach_exponent, reach)
            else:
                u += ref.u_obs_traditional(rho, cfg.k_obs, cfg.rho_0)
        out[i] = u + ref.u_rep(pts, i, cfg.k_rep, cfg.rho_rep0)
    return out


def scattered_fleet(
    rng: np.random.Generator, obs: list[ref.Obstacle], n: int
) -> tuple[FloatArray, FloatArray]:
    """A leader and n − 1 followers' offsets; positions near obstacles, all outside them."""
    rows: list[tuple[float, float, float]] = []
    while len(rows) < n:
        o = obs[int(rng.integers(len(obs)))]
        phi = rng.uniform(0, 2 * math.pi)
        z = o.h - rng.uniform(0.5, 10.0) if rng.uniform() < 0.8 else o.h + rng.uniform(0.3, 2.0)
        gap = rng.uniform(0.1, 4.0)
        rxy = gap + (o.radius_at(z) if z <= o.h else o.r)
        p = (o.cx + rxy * math.cos(phi), o.cy + rxy * math.sin(phi), float(z))
        if all(ref.clearance(p, q)[0] > 0.3 for q in obs):  # > vehicle_radius
            rows.append(p)
    X = np.array(rows)
    offsets = rng.uniform(-4.0, 4.0, (n, 3))
    offsets[0] = 0.0
    return X, offsets


# ----------------------------------------------------------------------------------------
# Vectorised planner == scalar per-drone computation


@pytest.mark.parametrize("n", [12, 70], ids=["12-drones", "70-drones"])
@pytest.mark.parametrize("m", [9, DENSE_MAX_OBSTACLES + 12], ids=["dense", "kd-tree"])
@pytest.mark.parametrize("method", ["traditional", "paper", "robust"])
def test_first_step_force_is_the_scalar_sum(method: Method, m: int, n: int) -> None:
    """> 48 obstacles take the k-d tree path, > 64 drones the pairwise inter-drone path."""
    rng = np.random.default_rng(SEED)
    obs = [ref.random_obstacle(rng, cone=bool(k % 3 == 0), spread=25.0) for k in range(m)]
    X, offsets = scattered_fleet(rng, obs, n)
    goal = np.array([80.0, 75.0, 20.0])
    # robust's line-of-sight fix replaces the repulsion near targets, narrowed slots move
    # the targets and a follower catching up steps further: off, to compare fields.
    extra: dict[str, Any] = (
        {"goal_line_of_sight": False, "narrow_slots": False, "follower_catch_up": False}
        if method == "robust"
        else {}
    )
    cfg = config(method=method, **extra)
    planner = Planner(cfg, to_obstacles(obs), goal, offsets, leader=0)
    assert planner.index.dense == (m <= DENSE_MAX_OBSTACLES)
    pairs = np.linalg.norm(X[:, None] - X[None], axis=2)[np.triu_indices(n, 1)]
    assert np.any(pairs < cfg.rho_rep0)  # inter-drone repulsion is exercised
    commands, _ = planner.step(FleetState(X), planner.initial_state())
    T = X[0] + offsets
    T[0] = goal
    np.testing.assert_allclose(commands.targets, T, rtol=1e-15)
    assert np.all(commands.escape == minima.NONE)
    sw = cfg.switches()
    floor = np.where(np.arange(n) > 0, cfg.rho_0, 0.0) if sw.follower_reach_floor else None
    fields: dict[str, Any] = {
        "improved": sw.improved_repulsion,
        "cap": sw.cap_repulsion,
        "floor": floor,
        "reach_cap": cfg.reach_cap if sw.bounded_reach else None,
    }
    want = reference_force(cfg, X, T, obs, **fields)
    np.testing.assert_allclose(commands.force, want, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(
        commands.potential,
        reference_potential(cfg, X, T, obs, **fields),
        rtol=1e-9,
        atol=1e-12,
    )
    rho_g = np.linalg.norm(X - T, axis=1)
    np.testing.assert_allclose(commands.goal_distance, rho_g, rtol=1e-14)
    np.testing.assert_allclose(commands.step_length, np.minimum(cfg.step, rho_g), rtol=1e-14)
    if not sw.collision_guard:
        unit = want / np.linalg.norm(want, axis=1, keepdims=True)
        np.testing.assert_allclose(commands.direction, unit, rtol=1e-9, atol=1e-9)


def _single_drone_near_one_obstacle(
    cone: bool = False,
) -> tuple[list[ref.Obstacle], FloatArray, FloatArray]:
    obs = [
        ref.Obstacle(10.0, 0.5, 2.0, 30.0, cone=cone),  # in range: ρ ≈ 1.06 m (cone: 1.6)
        ref.Obstacle(-20.0, 15.0, 3.0, 20.0, cone=True),  # far away
        ref.Obstacle(6.0, 12.0, 1.0, 5.0, cone=False),  # far away
    ]
    X = np.array([[7.0, -0.5, 8.0]])
    goal = np.array([40.0, 3.0, 12.0])
    return obs, X, goal


@pytest.mark.parametrize("cone", [False, True], ids=["cylinder", "cone"])
def test_traditional_and_paper_differ_by_the_reach_factor_and_f_obs2(cone: bool) -> None:
    obs, X, goal = _single_drone_near_one_obstacle(cone)
    x, g = X[0].tolist(), goal.tolist()
    in_range = [ob for ob in obs if ref.paper_rho(x, ob)[0] <= 3.0]
    assert len(in_range) == 1
    ob = in_range[0]
    out: dict[str, Commands] = {}
    for method in ("traditional", "paper"):
        planner = Planner(config(method=method), to_obstacles(obs), goal, np.zeros((1, 3)))
        out[method], _ = planner.step(FleetState(X), planner.initial_state())
        assert out[method].escape[0] == minima.NONE and not out[method].events
    cfg = config()
    rho, grad = ref.paper_rho(x, ob)
    rho_g, grad_g = ref.goal_distance(x, g)
    f_trad = np.array(ref.f_obs_traditional(rho, grad, cfg.k_obs, cfg.rho_0))
    f1 = np.array(ref.f_obs1(rho, grad, rho_g, cfg.k_obs, cfg.rho_0, cfg.reach_exponent))
    f2 = np.array(ref.f_obs2(rho, rho_g, grad_g, cfg.k_obs, cfg.rho_0, cfg.reach_exponent))
    np.testing.assert_allclose(f1, f_trad * rho_g**cfg.reach_exponent, rtol=1e-14)
    diff = out["paper"].force[0] - out["traditional"].force[0]
    np.testing.assert_allclose(
        diff, f_trad * (rho_g**cfg.reach_exponent - 1.0) + f2, rtol=1e-10, atol=1e-12
    )
    # And each on its own: F_att plus that method's repulsion.
    f_att = np.array(ref.f_att(x, g, cfg.k_att))
    np.testing.assert_allclose(out["traditional"].force[0], f_att + f_trad, rtol=1e-12)
    np.testing.assert_allclose(out["paper"].force[0], f_att + f1 + f2, rtol=1e-12)
    # F_obs2 points towards the goal (docs/design.md §4.4), F_obs1 away from the obstacle.
    assert float(f2 @ (goal - X[0])) > 0
    assert float(f1 @ np.array(grad)) > 0
    # The potentials differ by the same factor.
    u_trad = ref.u_obs_traditional(rho, cfg.k_obs, cfg.rho_0)
    du = out["paper"].potential[0] - out["traditional"].potential[0]
    assert du == pytest.approx(u_trad * (rho_g**cfg.reach_exponent - 1.0), rel=1e-10)


@pytest.mark.parametrize("count", [6, 0])
def test_batch_of_missions_equals_each_planned_alone(count: int) -> None:
    """Also with no obstacle in any mission: the batch's pair index is then its k-d tree's
    (per mission groups) over nothing."""
    rng = np.random.default_rng(SEED)
    missions = []
    for g in range(3):
        obs = [ref.random_obstacle(rng, cone=bool(k % 2), spread=20.0) for k in range(count)]
        X = scattered_fleet(rng, obs, 3)[0] if obs else rng.uniform(-10.0, 10.0, (3, 3))
        vehicles: list[dict[str, Any]] = []
        for i in range(3):
            v: dict[str, Any] = {
                "id": f"d{i}", "role": "leader" if i == 0 else "follower",
                "start": X[i].tolist(), "system_id": i + 1,
            }  # fmt: skip
            if i:
                v["slot"] = {"offset": (X[i] - X[0]).tolist()}  # start on the slot
            vehicles.append(v)
        specs = [
            {"type": "cone" if o.cone else "cylinder", "center": [o.cx, o.cy], "radius": o.r,
             "height": o.h}
            for o in obs
        ]  # fmt: skip
        missions.append(
            Mission.from_dict(
                {"version": 1, "name": f"g{g}", "ground": None, "goal": [60.0, 60.0, 15.0],
                 "vehicles": vehicles, "obstacles": specs}
            )
        )  # fmt: skip
    for method in ("paper", "robust"):
        batch = Planner.batch(missions, method)
        X = np.concatenate([m.starts for m in missions])
        together, _ = batch.step(FleetState(X), batch.initial_state())
        for g, mission in enumerate(missions):
            alone_planner = Planner.from_mission(mission, method)
            alone, _ = alone_planner.step(FleetState(mission.starts), alone_planner.initial_state())
            rows = slice(3 * g, 3 * g + 3)
            np.testing.assert_allclose(together.force[rows], alone.force, rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(
                together.direction[rows], alone.direction, rtol=1e-10, atol=1e-10
            )
            np.testing.assert_allclose(together.targets[rows], alone.targets, rtol=1e-15)


# ----------------------------------------------------------------------------------------
# Purity


def _snapshot(state: PlannerState) -> dict[str, Any]:
    snap: dict[str, Any] = {}
    for f in dataclasses.fields(state):
        value = getattr(state, f.name)
        if isinstance(value, minima.Breadcrumbs):
            for slot in minima.Breadcrumbs.__slots__:
                snap[f"crumbs.{slot}"] = np.array(getattr(value, slot), copy=True)
        elif isinstance(value, np.ndarray):
            snap[f.name] = value.copy()
        else:
            snap[f.name] = value
    return snap


def _assert_same(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], np.ndarray):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)  # nan == nan here
        else:
            assert a[key] == b[key], key


def _commands_dict(c: Commands) -> dict[str, Any]:
    return {f.name: getattr(c, f.name) for f in dataclasses.fields(c)}


def _fly(planner: Planner, X: FloatArray, steps: int) -> tuple[FloatArray, PlannerState, int]:
    """Fly ``steps`` offline steps; the positions, the state, the number of events seen."""
    state = planner.initial_state()
    seen = 0
    for _ in range(steps):
        c, state = planner.step(FleetState(X), state)
        X = X + c.displacement
        seen += len(c.events)
    return X, state, seen


@pytest.mark.parametrize("method", ["traditional", "paper", "robust"])
def test_step_is_pure(method: Method) -> None:
    """Twice the same input gives identical outputs, and the input state is untouched."""
    mission = Mission.from_yaml(REPO / "missions" / "paper_type1.yaml")
    planner = Planner.from_mission(mission, method)
    # Fly into the trap in front of the cylinder so detectors and escapes have memory.
    X, state, events = _fly(planner, mission.starts, 260)
    if method == "robust":
        assert events > 0  # the memory holds a detection or an escape by now
    rng = np.random.default_rng(SEED)
    fresh_cases: list[Any] = [None, np.array([True]), np.array([False])]
    for fresh in fresh_cases:
        before = _snapshot(state)
        X_in = X + rng.normal(scale=1e-3, size=X.shape)
        X_copy = X_in.copy()
        c1, s1 = planner.step(FleetState(X_in, fresh=fresh), state)
        c2, s2 = planner.step(FleetState(X_in, fresh=fresh), state)
        _assert_same(_snapshot(state), before)  # the input state is unchanged
        np.testing.assert_array_equal(X_in, X_copy)  # so are the positions
        _assert_same(_commands_dict(c1), _commands_dict(c2))
        _assert_same(_snapshot(s1), _snapshot(s2))
        assert s1 is not state
        # The new state may share unchanged arrays with the old one (copy-on-write), but
        # stepping on from it must leave both untouched.
        after_s1 = _snapshot(s1)
        planner.step(FleetState(X_in + 0.05, fresh=fresh), s1)
        _assert_same(_snapshot(s1), after_s1)
        _assert_same(_snapshot(state), before)


def test_step_is_pure_for_a_formation_with_escapes() -> None:
    mission = Mission.from_yaml(REPO / "missions" / "paper_formation.yaml")
    planner = Planner.from_mission(mission, "robust")
    X, state, _ = _fly(planner, mission.starts, 150)
    before = _snapshot(state)
    c1, s1 = planner.step(FleetState(X), state)
    c2, s2 = planner.step(FleetState(X), state)
    _assert_same(_snapshot(state), before)
    _assert_same(_commands_dict(c1), _commands_dict(c2))
    _assert_same(_snapshot(s1), _snapshot(s2))


def test_a_successor_shares_every_field_and_owns_none() -> None:
    """``PlannerState.successor`` is written out field by field: a field added to the
    state and not to it would be lost at the next step."""
    state = PlannerState.initial(3)
    state.own("escape")  # the bookkeeping is the one thing not carried over
    new = state.successor()
    for f in dataclasses.fields(PlannerState):
        if f.name == "_owned":
            assert new._owned == set()
        else:
            assert getattr(new, f.name) is getattr(state, f.name), f.name


def test_commands_do_not_share_memory_with_the_returned_state() -> None:
    obs, X, goal = _single_drone_near_one_obstacle()
    planner = Planner(config(method="paper"), to_obstacles(obs), goal, np.zeros((1, 3)))
    c, state = planner.step(FleetState(X), planner.initial_state())
    snapshot = _snapshot(state)
    for name in ("direction", "step_length", "force", "potential", "targets", "goal_distance",
                 "escape"):  # fmt: skip
        value = getattr(c, name)
        value[...] = 0  # a consumer editing its copy of the commands …
    _assert_same(_snapshot(state), snapshot)  # … must not change the planner's memory


# ----------------------------------------------------------------------------------------
# Stale samples (docs/design.md §4.10)


def test_a_drone_first_seen_late_has_finite_distance_flown() -> None:
    """Regression: its travelled distance was nan forever (|X − nan| at its first sample),
    which silently disabled its progress detector and its escapes' distance limit."""
    obs = to_obstacles([ref.Obstacle(10.0, 0.0, 2.0, 20.0, cone=False)])
    planner = Planner(
        config(method="robust"), obs, [30.0, 0.0, 5.0], np.array([[0, 0, 0], [-3, 0, 0.0]])
    )
    X = np.array([[0.0, 0.0, 5.0], [-3.0, 0.0, 5.0]])
    state = planner.initial_state()
    _, state = planner.step(FleetState(X, fresh=np.array([True, False])), state)
    _, state = planner.step(FleetState(X + 0.1, fresh=np.array([True, True])), state)
    # Drone 1's first fresh sample: nothing flown yet, by definition.
    assert np.all(np.isfinite(state.travelled))
    assert state.travelled[1] == 0.0
    _, state = planner.step(FleetState(X + 0.2, fresh=np.array([True, True])), state)
    assert state.travelled[1] == pytest.approx(0.1 * math.sqrt(3), rel=1e-12)


def test_stale_samples_do_not_count_as_flight() -> None:
    obs = to_obstacles([ref.Obstacle(10.0, 0.0, 2.0, 20.0, cone=False)])
    planner = Planner(config(method="robust"), obs, [30.0, 0.0, 5.0], np.zeros((1, 3)))
    X = np.array([[0.0, 0.0, 5.0]])
    _, state = planner.step(FleetState(X), planner.initial_state())
    moved = X + np.array([[0.1, 0.0, 0.0]])
    _, stale = planner.step(FleetState(moved, fresh=np.array([False])), state)
    np.testing.assert_array_equal(stale.travelled, state.travelled)
    np.testing.assert_array_equal(stale.positions, state.positions)
    np.testing.assert_array_equal(stale.potential, state.potential)
    _, fresh = planner.step(FleetState(moved, fresh=np.array([True])), state)
    np.testing.assert_allclose(fresh.travelled, state.travelled + 0.1, rtol=1e-12)


# ----------------------------------------------------------------------------------------
# The paper's detector and escapes, through the planner


def _trap_twice(
    obs: list[ref.Obstacle], X: FloatArray, goal: FloatArray
) -> tuple[Commands, PlannerState]:
    """Two steps at the same position: ΔU = 0 < U_min, so the paper's detector fires."""
    planner = Planner(config(method="paper"), to_obstacles(obs), goal, np.zeros((1, 3)))
    c, state = planner.step(FleetState(X), planner.initial_state())
    assert c.escape[0] == minima.NONE and not c.events
    return planner.step(FleetState(X), state)


@pytest.mark.parametrize("cone", [False, True], ids=["cylinder", "cone"])
def test_type1_escape_rotates_the_one_obstacles_force_by_theta(cone: bool) -> None:
    obs, X, goal = _single_drone_near_one_obstacle(cone)
    c, state = _trap_twice(obs, X, goal)
    assert c.escape[0] == minima.TYPE1
    assert [e.kind for e in c.events] == ["trapped", "escape_start"]
    assert state.escape_obstacle[0] == 0
    x, g, ob = X[0].tolist(), goal.tolist(), obs[0]
    cfg = config()
    f_obs = ref.f_obs_improved(x, g, ob, cfg.k_obs, cfg.rho_0, cfg.reach_exponent)
    rho_axis = math.hypot(x[0] - ob.cx, x[1] - ob.cy)
    theta = ref.type1_angle(rho_axis, ob.radius_at(x[2]))
    cross = (g[0] - x[0]) * (ob.cy - x[1]) - (g[1] - x[1]) * (ob.cx - x[0])
    sign = -1.0 if cross < 0 else 1.0
    assert state.escape_sign[0] == sign
    want = np.array(ref.f_att(x, g, cfg.k_att)) + ref.rotate_z(f_obs, sign * theta)
    np.testing.assert_allclose(c.force[0], want, rtol=1e-10)
    # Magnitude kept, direction turned by exactly θ about the vertical.
    rotated = c.force[0] - np.array(ref.f_att(x, g, cfg.k_att))
    assert float(np.linalg.norm(rotated)) == pytest.approx(ref.norm(f_obs), rel=1e-12)
    cos = (rotated[:2] @ np.array(f_obs[:2])) / (
        np.linalg.norm(rotated[:2]) * math.hypot(f_obs[0], f_obs[1])
    )
    assert math.acos(min(1.0, cos)) == pytest.approx(theta, rel=1e-9)


def test_type2_escape_weights_each_obstacle_by_its_distance_share() -> None:
    obs = [
        ref.Obstacle(10.0, 3.0, 2.0, 30.0, cone=False),
        ref.Obstacle(10.0, -3.5, 2.0, 30.0, cone=True),
        ref.Obstacle(-30.0, 0.0, 2.0, 30.0, cone=False),  # out of range
    ]
    X = np.array([[9.0, -0.2, 6.0]])
    goal = np.array([40.0, 0.0, 6.0])
    c, _ = _trap_twice(obs, X, goal)
    assert c.escape[0] == minima.TYPE2
    x, g = X[0].tolist(), goal.tolist()
    cfg = config()
    rhos = [ref.paper_rho(x, ob)[0] for ob in obs]
    assert sum(r <= cfg.rho_0 for r in rhos) == 2
    weights = ref.type2_weights(rhos, cfg.rho_0)
    want = np.array(ref.f_att(x, g, cfg.k_att))
    for w, ob in zip(weights, obs, strict=True):
        want += w * np.array(ref.f_obs_improved(x, g, ob, cfg.k_obs, cfg.rho_0, cfg.reach_exponent))
    np.testing.assert_allclose(c.force[0], want, rtol=1e-10)
    assert sum(weights) == pytest.approx(1.0)


def test_no_detection_while_the_potential_changes() -> None:
    obs, X, goal = _single_drone_near_one_obstacle()
    planner = Planner(config(method="paper"), to_obstacles(obs), goal, np.zeros((1, 3)))
    c, state = planner.step(FleetState(X), planner.initial_state())
    c, state = planner.step(FleetState(X + c.displacement), state)
    assert c.escape[0] == minima.NONE and not c.events


def test_type1_escape_lasts_escape_distance_metres_flown() -> None:
    obs, X, goal = _single_drone_near_one_obstacle()
    planner = Planner(config(method="paper"), to_obstacles(obs), goal, np.zeros((1, 3)))
    c, state = planner.step(FleetState(X), planner.initial_state())
    c, state = planner.step(FleetState(X), state)
    assert c.escape[0] == minima.TYPE1
    start = float(state.travelled[0])
    for _ in range(200):
        X = X + c.displacement
        c, state = planner.step(FleetState(X), state)
        flown = float(state.travelled[0]) - start
        if c.escape[0] == minima.NONE:
            assert [e.kind for e in c.events] == ["escape_end"]
            break
        assert flown < planner.config.escape_distance
    else:
        pytest.fail("the Type 1 escape never ended")
    assert flown >= planner.config.escape_distance - 1e-9


# ----------------------------------------------------------------------------------------
# Zero and coincident cases through the planner


@pytest.mark.parametrize("method", ["traditional", "paper", "robust"])
def test_planner_without_obstacles_is_attraction_plus_drone_repulsion(method: Method) -> None:
    rng = np.random.default_rng(SEED)
    X = rng.uniform(0.0, 4.0, (5, 3))
    offsets = rng.uniform(-3.0, 3.0, (5, 3))
    goal = np.array([30.0, 0.0, 5.0])
    cfg = config(method=method)
    planner = Planner(cfg, Obstacles.empty(), goal, offsets)
    state = planner.initial_state()
    for _ in range(3):  # a few steps: nothing to detect or escape without obstacles
        c, state = planner.step(FleetState(X), state)
        T = X[0] + offsets
        T[0] = goal
        want = reference_force(cfg, X, T, [], improved=False)
        np.testing.assert_allclose(c.force, want, rtol=1e-10, atol=1e-12)
        assert np.all(c.escape == minima.NONE) and not c.events
        X = X + c.displacement


@pytest.mark.parametrize("method", ["traditional", "paper", "robust"])
def test_planner_at_the_target_and_with_coincident_drones_stays_finite(method: Method) -> None:
    obs = to_obstacles([ref.Obstacle(0.0, 0.0, 2.0, 20.0, cone=False)])
    goal = np.array([3.0, 0.0, 5.0])  # 1 m from the cylinder: repulsion in range
    offsets = np.array([[0.0, 0.0, 0.0], [0.0, -2.0, 0.0], [0.0, -2.0, 0.0]])
    planner = Planner(config(method=method), obs, goal, offsets)
    # The leader exactly at its goal, two followers on top of each other on their slot.
    X = goal + offsets
    c, state = planner.step(FleetState(X), planner.initial_state())
    for value in (c.force, c.direction, c.potential, c.step_length, state.travelled):
        assert np.all(np.isfinite(value))
    assert c.goal_distance[0] == 0.0 and c.step_length[0] == 0.0
    np.testing.assert_array_equal(c.displacement[0], 0.0)  # the leader stays on its goal
    assert np.all(np.linalg.norm(c.direction, axis=1) <= 1.0 + 1e-12)
    c, _ = planner.step(FleetState(X), state)
    assert np.all(np.isfinite(c.force)) and np.all(np.isfinite(c.direction))


def test_robust_steps_never_end_inside_the_keep_out_zones() -> None:
    """From safe positions among cluttered obstacles, robust's guarded steps stay safe:
    clearance ≥ vehicle_radius and separations ≥ 2 vehicle_radius after every step.

    A coarse step d = 0.5 m makes the collision guard matter: with ``collision_guard: false``
    4 of these 40 seeded flights collide (measured), with it none may.
    """
    rng = np.random.default_rng(SEED)
    cfg = config(method="robust", step=0.5)
    radius = cfg.vehicle_radius
    for _ in range(40):
        obs = [
            ref.Obstacle(
                cx=float(rng.uniform(-5, 5)),
                cy=float(rng.uniform(-5, 5)),
                r=float(rng.uniform(0.5, 2.5)),
                h=float(rng.uniform(3, 12)),
                cone=bool(rng.uniform() < 0.5),
            )
            for _ in range(6)
        ]
        X_list: list[FloatArray] = []
        while len(X_list) < 4:
            p = rng.uniform([-8, -8, -2], [8, 8, 14])
            if all(ref.clearance(p.tolist(), o)[0] > radius + 0.03 for o in obs) and all(
                float(np.linalg.norm(p - q)) > 2 * radius + 0.03 for q in X_list
            ):
                X_list.append(p)
        X = np.array(X_list)
        offsets = rng.uniform(-2, 2, (4, 3))
        offsets[0] = 0.0
        goal = rng.uniform([-20, -20, 0], [20, 20, 16])
        planner = Planner(cfg, to_obstacles(obs), goal, offsets)
        state = planner.initial_state()
        for _ in range(20):
            c, state = planner.step(FleetState(X), state)
            X = X + c.displacement
            clear = min(ref.clearance(x, o)[0] for x in X.tolist() for o in obs)
            sep = np.linalg.norm(X[:, None] - X[None], axis=2)[np.triu_indices(4, 1)].min()
            assert clear >= radius and sep >= 2 * radius


def test_the_collision_guard_sees_obstacles_beyond_rho_0_with_a_pruned_index() -> None:
    """With rho_0 shorter than a step the pruned (k-d tree) pairs within rho_0 miss the
    obstacle a step may reach: the guard's pairs reach as far as the tick's longest step."""
    cfg = config(method="robust", step=0.5, rho_0=0.3)
    radius = cfg.vehicle_radius
    far = [ref.Obstacle(cx=100.0 + 5.0 * k, cy=50.0, r=1.0, h=10.0, cone=False)
           for k in range(DENSE_MAX_OBSTACLES + 2)]  # fmt: skip
    wall = ref.Obstacle(cx=3.07, cy=0.0, r=1.0, h=10.0, cone=False)
    planner = Planner(cfg, to_obstacles([wall, *far]), [20.0, 0.0, 5.0], np.zeros((1, 3)))
    assert not planner.index.dense
    X = np.array([[0.0, 0.0, 5.0]])
    state = planner.initial_state()
    for _ in range(30):
        c, state = planner.step(FleetState(X), state)
        X = X + c.displacement
        assert ref.clearance(X[0].tolist(), wall)[0] >= radius


@pytest.mark.parametrize("still_slot", [True, False])
def test_a_follower_keeping_pace_with_its_slot_is_not_trapped(still_slot: bool) -> None:
    """A follower flying with its moving slot holds its distance to it: ΔU ≈ 0 although it
    is progressing. ``follower_still_slot`` keeps its ΔU test for a slot standing still."""
    # A cylinder 2.9 m from the follower's line (just within rho_0): |ΔU| stays < U_min.
    obs = to_obstacles([ref.Obstacle(6.0, 3.4, 0.5, 30.0, cone=False)])
    cfg = config(method="robust", follower_still_slot=still_slot, progress_detector=False)
    planner = Planner(cfg, obs, [60.0, 0.0, 5.0], np.array([[0.0, 0, 0], [-3.0, 0, 0]]))
    state = planner.initial_state()
    trapped = []
    for k in range(60):  # both fly d per step along x; the follower 0.5 m behind its slot
        x = k * cfg.step
        X = np.array([[x + 3.0, 0.0, 5.0], [x - 0.5, 0.0, 5.0]])
        c, state = planner.step(FleetState(X), state)
        trapped += [e for e in c.events if e.kind == "trapped" and e.drone == 1]
    assert bool(trapped) is not still_slot, trapped
    # The slot standing still (the leader arrived), the follower stuck: trapped either way.
    X = np.array([[60.0, 0.0, 5.0], [6.0 - 0.5, 0.0, 5.0]])
    planner = Planner(cfg, obs, [60.0, 0.0, 5.0], np.array([[0.0, 0, 0], [-3.0, 0, 0]]))
    _, state = planner.step(FleetState(X), planner.initial_state())
    c, _ = planner.step(FleetState(X), state)
    assert [e.kind for e in c.events if e.drone == 1][:1] == ["trapped"]
