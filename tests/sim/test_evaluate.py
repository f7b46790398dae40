"""Table 2's generators and statistics."""

from __future__ import annotations

import math
import multiprocessing
import time

import numpy as np
import pytest

from apf_mav.core.geometry import Obstacles, min_clearance
from apf_mav.sim import evaluate as ev
from apf_mav.sim.forest import FOREST_ROWS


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


@pytest.mark.parametrize("row", list(FOREST_ROWS))
def test_a_forest_keeps_its_gaps_count_and_formation(row: str) -> None:
    spec = FOREST_ROWS[row]
    for t in range(10):
        m = ev.layout(row, 0, t)
        assert len(m.obstacles) == spec.count and m.ground == 0.0
        obs = Obstacles.from_specs(m.obstacles)
        # surfaces at the ground (their widest) at least `gap` apart
        i, k = np.triu_indices(len(obs), 1)
        axes = np.linalg.norm(obs.center[i] - obs.center[k], axis=1)
        assert (axes - obs.radius[i] - obs.radius[k]).min() >= spec.gap
        # every start and final slot `clear` from every surface, horizontally
        for p in (*m.starts, *m.final_positions):
            assert (np.linalg.norm(obs.center - p[:2], axis=1) - obs.radius).min() >= spec.clear
        # inside the field: along the line of flight, `width` across it
        start, goal = m.starts[m.leader_index], m.goal_array
        u = (goal - start)[:2] / np.linalg.norm((goal - start)[:2])
        rel = obs.center - start[:2]
        along, across = rel @ u, rel @ np.array([-u[1], u[0]])
        assert along.min() >= 0 and along.max() <= np.linalg.norm((goal - start)[:2])
        assert np.abs(across).max() <= spec.width / 2
        # Table 3's slots, turned to the heading: behind the leader along the line of flight
        slots = np.delete(m.slot_offsets, m.leader_index, 0)
        for off, table3 in zip(slots, ev.TABLE3_OFFSETS, strict=True):
            np.testing.assert_allclose(off[:2], table3[0] * u, atol=1e-9)
            assert off[2] == table3[2]
        assert set(obs.is_cone) == {False, True}


def test_steps_are_compared_on_the_layouts_both_methods_reached() -> None:
    def cell(steps: dict[int, int | None]) -> ev.Cell:
        c = ev.Cell()
        for k, n in steps.items():
            outcome = "trapped" if n is None else "reached"
            c.add(ev.Trial("forest", k, "m", outcome, n or 9999, 110.0, 1.0, straight=100.0))
        return c

    base = cell({0: 100, 1: 200, 2: None, 3: 400})
    other = cell({0: 150, 1: None, 2: 300, 3: 500})
    assert other.steps_against(base) == pytest.approx((150 + 500) / (100 + 400))
    assert other.path_ratio == pytest.approx(1.1)
    assert math.isnan(cell({0: None}).steps_against(base))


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


def test_short_and_long_chunks_are_queued_in_turn() -> None:
    jobs: list[ev.Job] = [
        (row, 0, part, m)
        for row in ev.ROWS
        for m in ("paper", "robust")
        for part in ev.chunks(100, 50)
    ]
    order = ev.schedule(jobs)
    assert sorted(order) == sorted(jobs)
    rows = [j[0] for j in order]
    # A short chunk first (the bar moves within a second), then long and short in turn,
    # every long one queued before the second half (the workers finish together).
    assert rows[:4] == ["near", "formation", "near", "formation"]
    assert "formation" not in rows[2 * rows.count("formation") :]


def test_an_interrupt_keeps_the_runs_that_finished() -> None:
    def interrupt(done: int, total: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(ev.EvaluationInterrupted) as stopped:
        ev.evaluate(trials=4, rows=["type2", "near"], workers=1, chunk=2, progress=interrupt)
    assert (stopped.value.done, stopped.value.total) == (2, 24)
    assert str(stopped.value) == "interrupted: 2 of 24 runs done"
    assert [(t.row, t.trial, t.method) for t in stopped.value.trials] == [
        ("type2", 0, "traditional"),
        ("type2", 1, "traditional"),
    ]
    assert list(stopped.value.cells) == [("type2", "traditional")]
    assert isinstance(stopped.value, KeyboardInterrupt)  # callers that do not look stop as ever


def test_an_interrupt_stops_the_workers_at_once() -> None:
    """Ctrl-C while workers run: no waiting for the queued chunks (seconds of them), the
    workers terminated, what finished kept."""
    at: list[float] = []

    def interrupt(done: int, total: int) -> None:
        at.append(time.monotonic())
        raise KeyboardInterrupt

    with pytest.raises(ev.EvaluationInterrupted) as stopped:
        ev.evaluate(trials=50, rows=["near", "formation"], workers=2, progress=interrupt)
    assert time.monotonic() - at[0] < 2.0
    assert stopped.value.done == 50 and stopped.value.total == 300
    assert multiprocessing.active_children() == []


def test_progress_moves_before_the_first_long_chunk_is_done() -> None:
    ticks: list[tuple[float, int]] = []
    started = time.monotonic()
    ev.evaluate(
        trials=20,
        rows=["near", "formation"],
        workers=2,
        progress=lambda done, total: ticks.append((time.monotonic() - started, done)),
    )
    took = time.monotonic() - started
    # A near chunk takes a tenth of a formation one: the first tick comes long before the
    # first formation chunk is done (once both workers began with one, at half the run).
    assert ticks[0][0] < 0.3 * took, (ticks, took)
    assert [done for _, done in ticks] == list(range(20, 121, 20))


def test_cells_do_not_depend_on_the_order_chunks_finish_in() -> None:
    one = ev.evaluate(trials=4, rows=["type1"], workers=1, chunk=1)
    two = ev.evaluate(trials=4, rows=["type1"], workers=2, chunk=1)
    assert one == two  # trials in order, and every cell's path lengths in trial order


def test_repeated_rows_and_methods_run_once() -> None:
    cells, trials = ev.evaluate(trials=2, rows=["type2", "type2"], methods=["robust"] * 2)
    assert len(trials) == 2 and cells[("type2", "robust")].trials == 2
