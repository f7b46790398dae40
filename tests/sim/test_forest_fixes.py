"""What robust's two forest fixes buy, on forest layouts of ``evaluate`` (seed 0) where
each one decides the outcome: ``bounded_reach`` (the classic repulsion's strength far from
the target) and ``follower_short_escape`` (a follower's escape that does not overstay)."""

from __future__ import annotations

from apf_mav.mission import Mission
from apf_mav.planner.config import PlannerConfig
from apf_mav.sim.evaluate import layout
from apf_mav.sim.simulate import SimResult, simulate


def _fly(trial: int, **fixes: bool) -> tuple[Mission, SimResult]:
    mission = layout("forest", 0, trial)
    if fixes:
        mission = mission.with_overrides({f"planner.{k}": v for k, v in fixes.items()})
    return mission, simulate(mission, "robust")


def _follower_escapes(result: SimResult) -> list[int]:
    """How many steps each follower's escape lasted."""
    started: dict[int, int] = {}
    lasted: list[int] = []
    for e in result.events:
        if e.drone == result.leader:
            continue
        if e.kind == "escape_start":
            started[e.drone] = e.step
        elif e.kind == "escape_end" and e.drone in started:
            lasted.append(e.step - started.pop(e.drone))
    return lasted


def test_bounded_reach_lets_the_formation_through_gaps_the_paper_factor_closes() -> None:
    """With ρ_g^ℜ the repulsion far from the target is many times the classic one and the
    formation is trapped in front of gaps; at the classic strength it passes."""
    _, paper_factor = _fly(181, bounded_reach=False)
    assert paper_factor.outcome == "trapped", paper_factor.detail
    _, bounded = _fly(181)
    assert bounded.outcome == "reached", bounded.detail
    assert bounded.min_obstacle_clearance > PlannerConfig().vehicle_radius


def test_a_followers_escape_does_not_overstay() -> None:
    """Its slot flies on with the leader, so it never gets closer than where it was
    trapped: without the fix an escape may end on a clear way only after four escape
    distances (12 m, 120 steps of d), and two of them ran twice that round the trees
    while the formation flew on. (Layout 122: on 181, where this was first measured, the
    followers that now catch up past single trees and narrow as one formation are no longer
    trapped long enough for the fix to show.)"""
    mission, long = _fly(122, follower_short_escape=False)
    _, short = _fly(122)
    assert long.outcome == short.outcome == "reached"
    span = 4 * mission.planner.escape_distance / mission.planner.step
    assert sorted(_follower_escapes(long))[-2] > 2 * span
    assert max(_follower_escapes(short)) < span
    assert short.steps < 0.95 * long.steps  # the formation at its goal sooner
    assert long.formation_stats is not None and short.formation_stats is not None
    assert short.formation_stats[1] < 0.6 * long.formation_stats[1]  # p95 to the slots flown
