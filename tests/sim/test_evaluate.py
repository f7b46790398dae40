"""Table 2's generators and statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from apf_mav.core.geometry import Obstacles, min_clearance
from apf_mav.sim import evaluate as ev


@pytest.mark.parametrize("row", ev.ROWS)
def test_layouts_are_deterministic_and_valid(row: str) -> None:
    a, b = ev.layout(row, 3, 7), ev.layout(row, 3, 7)
    assert a == b
    assert ev.layout(row, 3, 8) != a
    obs = Obstacles.from_specs(a.obstacles)
    # Starts, goal and every final slot keep their clearance.
    assert min_clearance(a.starts, obs).min() >= a.planner.vehicle_radius
    assert min_clearance(a.final_positions, obs).min() >= ev.FINAL_CLEARANCE


def test_near_row_puts_the_target_next_to_its_obstacle() -> None:
    gaps = []
    for t in range(40):
        m = ev.layout("near", 0, t)
        gaps.append(min_clearance(m.goal_array[None], Obstacles.from_specs(m.obstacles))[0])
    gaps_arr = np.array(gaps)
    assert gaps_arr.min() >= 0.2 and gaps_arr.max() <= 3.4


def test_type1_row_aligns_the_cylinder_exactly_in_most_trials() -> None:
    aligned = 0
    for t in range(100):
        m = ev.layout("type1", 0, t)
        start, goal = m.starts[0][:2], m.goal_array[:2]
        c = np.array(m.obstacles[0].center)
        d = goal - start
        off = abs(d[0] * (c[1] - start[1]) - d[1] * (c[0] - start[0])) / np.linalg.norm(d)
        aligned += off == 0.0
    assert 55 <= aligned <= 85  # ALIGNED_TYPE1 = 0.7


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [
        (0, 10, 0.0, 0.2775),
        (10, 10, 0.7225, 1.0),
        (5, 10, 0.2366, 0.7634),
        (98, 100, 0.9300, 0.9945),
    ],
)
def test_wilson_interval_matches_reference_values(k: int, n: int, lo: float, hi: float) -> None:
    got = ev.wilson(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-4)


def test_wilson_of_no_trials_is_nan() -> None:
    assert all(math.isnan(x) for x in ev.wilson(0, 0))


def test_every_method_flies_the_same_layouts() -> None:
    cells, trials = ev.evaluate(trials=3, seed=1, rows=["type2"], workers=1)
    assert {(t.trial, t.method) for t in trials} == {
        (i, m) for i in range(3) for m in ("traditional", "paper", "robust")
    }
    assert cells[("type2", "robust")].rate == 1.0
    assert cells[("type2", "robust")].collided == 0
