"""The paper's shipped scenarios and the simulator's outcome rules (docs/design.md §4.9)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from apf_mav.core import geometry
from apf_mav.mission import Mission
from apf_mav.planner.config import METHODS, Method
from apf_mav.sim.simulate import TRAP_STEPS, SimResult, simulate, simulate_batch
from tests.support.paths import MISSIONS

PAPER = ["paper_target_near_cone", "paper_type1", "paper_type2", "paper_formation"]


def load(name: str) -> Mission:
    return Mission.from_yaml(MISSIONS / f"{name}.yaml")


@pytest.fixture(scope="module")
def results() -> dict[tuple[str, Method], SimResult]:
    return {(name, m): simulate(load(name), m) for name in PAPER for m in METHODS}


@pytest.mark.parametrize("name", PAPER)
def test_robust_reaches_every_paper_scenario_without_collision(
    results: dict[tuple[str, Method], SimResult], name: str
) -> None:
    r = results[(name, "robust")]
    mission = load(name)
    assert r.outcome == "reached", r.detail
    assert r.min_obstacle_clearance >= mission.planner.vehicle_radius
    assert r.min_separation >= 2 * mission.planner.vehicle_radius
    # Reached means every drone within its tolerance at the last step.
    tol = np.where(
        np.arange(len(mission.vehicles)) == mission.leader_index,
        mission.planner.goal_tolerance,
        mission.planner.slot_tolerance,
    )
    assert np.all(r.goal_distance[-1] <= tol)


@pytest.mark.parametrize("name", PAPER)
def test_traditional_apf_fails_where_the_paper_says_it_does(
    results: dict[tuple[str, Method], SimResult], name: str
) -> None:
    r = results[(name, "traditional")]
    assert r.outcome == "trapped", r.detail
    assert r.goal_distance[-1].max() > load(name).planner.goal_tolerance


def test_traditional_never_settles_on_a_target_next_to_a_cone(
    results: dict[tuple[str, Method], SimResult],
) -> None:
    """Target unreachability: repulsion that does not fade keeps it off the target."""
    trad = results[("paper_target_near_cone", "traditional")]
    robust = results[("paper_target_near_cone", "robust")]
    assert trad.goal_distance[-1, 0] > 0.5
    assert robust.goal_distance[-1, 0] <= 0.2
    # The traditional drone came close and was pushed away again.
    assert trad.goal_distance[:, 0].min() < trad.goal_distance[-1, 0] + 1.0


def test_paper_method_as_written_misses_type1_and_type2_traps(
    results: dict[tuple[str, Method], SimResult],
) -> None:
    """docs/design.md §4: the |ΔU| < U_min test almost never fires for a bouncing drone."""
    for name in ("paper_type1", "paper_type2"):
        r = results[(name, "paper")]
        assert r.outcome == "trapped"
        assert not any(e.kind == "escape_start" for e in r.events)


def test_robust_detects_the_trap_and_escapes(results: dict[tuple[str, Method], SimResult]) -> None:
    r = results[("paper_type1", "robust")]
    kinds = [e.kind for e in r.events]
    assert "trapped" in kinds and "escape_start" in kinds and "escape_end" in kinds


def test_followers_start_on_their_slots_in_table3() -> None:
    mission = load("paper_formation")
    from apf_mav.planner import Planner

    planner = Planner.from_mission(mission)
    np.testing.assert_allclose(planner.targets_for(mission.starts), _targets(mission), atol=1e-12)
    np.testing.assert_allclose(mission.starts[1:], mission.slot_offsets[1:], atol=1e-12)


def _targets(mission: Mission) -> np.ndarray:
    t: np.ndarray = mission.starts[mission.leader_index] + mission.slot_offsets
    t[mission.leader_index] = mission.goal_array
    return t


# --- outcome classification ----------------------------------------------------------------
def single(
    goal: list[float],
    obstacles: list[dict[str, Any]],
    start: list[float] | None = None,
    **planner: Any,
) -> Mission:
    return Mission.from_dict(
        {
            "version": 1,
            "name": "t",
            "ground": None,
            "goal": goal,
            "vehicles": [
                {"id": "a", "role": "leader", "start": start or [0, 0, 5], "system_id": 1}
            ],
            "obstacles": obstacles,
            "planner": planner,
        }
    )


def test_free_flight_reaches_in_the_expected_number_of_steps() -> None:
    mission = single([10, 0, 5], [])
    r = simulate(mission, "robust")
    assert r.outcome == "reached"
    # 10 m at d = 0.1 along x, reached within goal_tolerance 0.2: 98 steps, or 99 when
    # 10 − 98·0.1 rounds just above 0.2.
    assert r.steps in (98, 99)
    np.testing.assert_allclose(r.path_lengths[0], 0.1 * r.steps, atol=1e-9)
    np.testing.assert_allclose(r.positions[-1, 0], [0.1 * r.steps, 0, 5], atol=1e-9)
    assert r.goal_distance[-1, 0] <= mission.planner.goal_tolerance


def test_timeout_when_max_steps_runs_out() -> None:
    r = simulate(single([50, 0, 5], []), "robust", max_steps=20)
    assert r.outcome == "timeout"
    assert r.steps == 20


def test_trapped_after_400_steps_of_no_progress() -> None:
    mission = load("paper_type1")
    r = simulate(mission, "traditional")
    assert r.outcome == "trapped"
    assert r.detail.startswith(f"{mission.ids[0]} moved "), r.detail  # its id, not "drone 0"
    moved = np.linalg.norm(r.positions[-1] - r.positions[-1 - TRAP_STEPS], axis=1)
    assert moved.max() < 0.5


def test_collision_is_reported_with_the_true_3d_clearance() -> None:
    # No repulsion (k_obs = 0) into a cone: the drone flies straight into its flank.
    mission = single(
        [20, 0, 5],
        [{"type": "cone", "center": [10, 0], "radius": 4, "height": 20}],
        k_obs=0.0,
        collision_guard=False,
        goal_line_of_sight=False,
    )
    r = simulate(mission, "robust")
    assert r.outcome == "collided", r.detail
    last = r.positions[-1]
    clearance = geometry.min_clearance(last, geometry.Obstacles.from_specs(mission.obstacles))
    assert clearance[0] < mission.planner.vehicle_radius
    # The step before was still clear: the run stops at the first contact.
    before = geometry.min_clearance(
        r.positions[-2], geometry.Obstacles.from_specs(mission.obstacles)
    )
    assert before[0] >= mission.planner.vehicle_radius


def test_collision_guard_prevents_that_collision() -> None:
    mission = single(
        [20, 0, 5],
        [{"type": "cone", "center": [10, 0], "radius": 4, "height": 20}],
        k_obs=0.0,
        goal_line_of_sight=False,
    )
    r = simulate(mission, "robust", max_steps=600)
    assert r.outcome != "collided"
    assert r.min_obstacle_clearance >= mission.planner.vehicle_radius


def head_on(**planner: Any) -> Mission:
    """Leader flies +x; the follower starts ahead of it and its slot is just behind the
    leader, so the two fly head-on along one line and must pass."""
    return Mission.from_dict(
        {
            "version": 1,
            "name": "t",
            "ground": None,
            "goal": [10, 0, 5],
            "vehicles": [
                {"id": "a", "role": "leader", "start": [0, 0, 5], "system_id": 1},
                {
                    "id": "b",
                    "role": "follower",
                    "start": [10, 0, 5],
                    "slot": {"offset": [-1, 0, 0]},
                    "system_id": 2,
                },
            ],
            "obstacles": [],
            "planner": planner,
        }
    )


def test_drone_drone_collision_without_repulsion_or_guard() -> None:
    mission = head_on(k_rep=0.0, collision_guard=False)
    r = simulate(mission, "robust")
    assert r.outcome == "collided", r.detail
    assert r.detail.startswith("a and b collided"), r.detail  # ids, not indices
    assert r.min_separation < 2 * mission.planner.vehicle_radius


def test_inter_drone_repulsion_and_guard_keep_them_apart() -> None:
    mission = head_on()
    r = simulate(mission, "robust")
    assert r.outcome != "collided", r.detail
    assert r.min_separation >= 2 * mission.planner.vehicle_radius


def test_batch_equals_one_by_one() -> None:
    missions = [load(n) for n in PAPER]
    batch = simulate_batch(missions, "robust")
    for m, b in zip(missions, batch, strict=True):
        s = simulate(m, "robust")
        assert (b.outcome, b.steps) == (s.outcome, s.steps)
        np.testing.assert_allclose(b.positions, s.positions, atol=1e-6)
        assert len(b.events) == len(s.events)


def test_cap_repulsion_keeps_a_drone_off_a_cylinder_top() -> None:
    """Just above a top the paper's ρ is ∞: nothing repels and the drone skims the cap."""
    mission = single(
        [30, 0, 10.3],
        [{"type": "cylinder", "center": [15, 0], "radius": 4, "height": 10}],
        start=[0, 0, 10.3],
    )
    paper = simulate(mission, "paper")
    robust = simulate(mission, "robust")
    assert paper.outcome == robust.outcome == "reached"
    assert paper.min_obstacle_clearance < 0.31  # straight over the cap at 0.3 m
    assert robust.min_obstacle_clearance > 0.7  # pushed up and over (the classic strength)
    strong = simulate(mission.with_overrides({"planner.bounded_reach": False}), "robust")
    assert strong.min_obstacle_clearance > 1.0  # with the paper's 15^ℜ = 6.6× it
    off = simulate(mission.with_overrides({"planner.cap_repulsion": False}), "robust")
    assert off.min_obstacle_clearance < 0.31


def test_max_formation_error_skips_the_leader_wherever_it_is_listed() -> None:
    mission = Mission.from_dict(
        {
            "version": 1,
            "name": "t",
            "ground": None,
            "goal": [6, 0, 5],
            "vehicles": [
                {
                    "id": "f",
                    "role": "follower",
                    "start": [-3, 0, 5],
                    "slot": {"offset": [-3, 0, 0]},
                    "system_id": 2,
                },
                {"id": "L", "role": "leader", "start": [0, 0, 5], "system_id": 1},
            ],
            "obstacles": [],
        }
    )
    r = simulate(mission, "robust")
    assert r.outcome == "reached" and r.leader == 1
    assert r.max_formation_error == pytest.approx(r.formation_error[0])


def test_batch_equals_one_by_one_on_evaluation_layouts() -> None:
    """The k-d tree pair index of a batch sees what the dense one of a single run sees."""
    from apf_mav.sim.evaluate import layout

    missions = [layout("formation", 0, t) for t in (27, 77, 157)]
    batch = simulate_batch(missions, "robust")
    for m, b in zip(missions, batch, strict=True):
        s = simulate(m, "robust")
        assert (b.outcome, b.steps) == (s.outcome, s.steps)
        np.testing.assert_allclose(b.positions, s.positions, atol=1e-6)


def test_the_shipped_forest_is_the_evaluation_layout_it_says_and_both_methods_cross_it() -> None:
    from apf_mav.sim.evaluate import layout

    shipped, drawn = load("forest"), layout("forest", 0, 3)  # its header names seed 0, trial 3
    assert len(shipped.obstacles) == len(drawn.obstacles) == 100
    for a, b in zip(shipped.obstacles, drawn.obstacles, strict=True):
        assert a.type == b.type
        np.testing.assert_allclose([*a.center, a.radius, a.height],
                                   [*b.center, b.radius, b.height], atol=5e-4)  # fmt: skip
    np.testing.assert_allclose(shipped.starts, drawn.starts, atol=5e-4)
    # goal + slot: two rounded figures
    np.testing.assert_allclose(shipped.final_positions, drawn.final_positions, atol=1e-3)
    for method in ("traditional", "robust"):
        r = simulate(shipped, method)
        assert r.outcome == "reached", (method, r.detail)
        assert r.min_obstacle_clearance >= shipped.planner.vehicle_radius


def test_the_shipped_formation_holds_its_slots_while_passing_the_obstacles() -> None:
    """The formation error of the mission phase, offline: followers to the slots they fly
    within p95 3 m and max 8.25 m (half the 16.5 m a follower once drifted). Against the
    mission's own slots the narrowing counts too, so that figure is larger; without
    ``narrow_slots`` the two are one and the same."""
    mission = Mission.from_yaml(MISSIONS / "formation.yaml")
    r = simulate(mission, "robust")
    assert r.outcome == "reached", r.detail
    assert r.formation_stats is not None and r.mission_slot_stats is not None
    _, p95, worst = r.formation_stats
    assert p95 <= 3.0 and worst <= 8.25, r.formation_stats
    assert r.mission_slot_stats[1] > p95  # the slots were pulled in past the obstacles
    rigid = simulate(mission.with_overrides({"planner.narrow_slots": False}), "robust")
    assert rigid.formation_stats is not None
    np.testing.assert_allclose(rigid.formation_stats, rigid.mission_slot_stats or (), atol=1e-9)
    # without catching up past an obstacle the followers fall behind there
    slow = simulate(mission.with_overrides({"planner.catch_up_past_obstacles": False}), "robust")
    assert slow.formation_stats is not None and slow.formation_stats[1] > 3.0
