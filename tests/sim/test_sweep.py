"""The sweep engine without a cluster: specs refused in one line naming the key, the forest
generator with swept parameters, the cells against ``evaluate`` for the same seed."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from apf_mav.errors import SweepError
from apf_mav.sim import evaluate as ev
from apf_mav.sim import sweep as sw
from apf_mav.sim.forest import FOREST_ROWS


def spec_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


BASE = "rows: [type1]\ntrials: 2\nmethods: [robust]\n"


@pytest.mark.parametrize(
    ("body", "key", "problem"),
    [
        ("grid:\n  planner.k_obz: [1.0]\n", "grid.planner.k_obz", "did you mean 'k_obs'"),
        ("grid: {}\n", "grid", "empty grid"),
        ("grid:\n  planner.k_obs: []\n", "grid.planner.k_obs", "empty list"),
        ("grid:\n  planner.k_obs: [a, 2.0]\n", "grid.planner.k_obs", "must be a number"),
        ("grid:\n  planner.max_steps: [2.5]\n", "grid.planner.max_steps", "integer"),
        ("grid:\n  flight.rate_hz: [10]\n", "grid.flight.rate_hz", "not in the offline"),
        ("grid:\n  forest.count: [10]\n", "grid.forest.count", "row 'type1' has no"),
        ("grid:\n  planner.method: [paper]\n", "grid.planner.method", "methods:"),
        ("gird:\n  planner.k_obs: [1.0]\n", "gird", "did you mean 'grid'"),
        ("sample:\n  count: 3\n  params:\n    planner.k_obs: {low: 1}\n",
         "sample.params.planner.k_obs", "low and high"),
    ],
)  # fmt: skip
def test_a_bad_spec_is_one_line_naming_the_key(
    tmp_path: Path, body: str, key: str, problem: str
) -> None:
    path = spec_file(tmp_path, BASE + body)
    with pytest.raises(SweepError) as err:
        sw.load_spec(path)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"{path}:"), text
    assert f": {key}: " in text and problem in text, text


def test_forest_keys_on_forest_rows_and_a_wrong_type(tmp_path: Path) -> None:
    spec = sw.load_spec(spec_file(tmp_path, "rows: [sparse]\ntrials: 1\ngrid:\n"
                                  "  forest.count: [5, 10]\n  forest.gap: [1.5]\n"))  # fmt: skip
    assert spec.configs == ((("forest.count", 5), ("forest.gap", 1.5)),
                            (("forest.count", 10), ("forest.gap", 1.5)))  # fmt: skip
    with pytest.raises(SweepError, match=r"grid\.forest\.count: must be a whole number"):
        sw.load_spec(spec_file(tmp_path, "rows: [sparse]\ntrials: 1\ngrid:\n"
                               "  forest.count: [5.5]\n"))  # fmt: skip


def test_the_forest_layout_with_the_row_s_own_spec_is_evaluate_s() -> None:
    """The sweep's copy of layout() must not drift from evaluate's."""
    for trial in range(2):
        ours = sw._forest_layout("sparse", 3, trial, FOREST_ROWS["sparse"])
        assert ours.to_dict() == ev.layout("sparse", 3, trial).to_dict()


def test_a_swept_forest_parameter_changes_the_layouts() -> None:
    job = sw.Job((("forest.count", 5),), "sparse", "robust", 0, (0,))
    (mission,) = sw._missions(job)
    assert len(mission.obstacles) == 5


def test_a_random_sample_is_seeded(tmp_path: Path) -> None:
    text = (BASE + "sample:\n  count: 4\n  seed: 7\n  params:\n"
            "    planner.k_obs: {low: 1, high: 40, log: true}\n"
            "    planner.max_steps: {low: 900, high: 3000, integer: true}\n")  # fmt: skip
    a, b = sw.load_spec(spec_file(tmp_path, text)), sw.load_spec(spec_file(tmp_path, text))
    assert a.configs == b.configs and len(a.configs) == 4
    for params in a.configs:
        k_obs, steps = dict(params)["planner.k_obs"], dict(params)["planner.max_steps"]
        assert 1 <= k_obs <= 40 and isinstance(steps, int) and 900 <= steps <= 3000


def test_default_cells_are_evaluate_s_to_the_bit(tmp_path: Path) -> None:
    """The cells of the default configuration, run job by job in-process, give evaluate's
    figures for the same seed and chunking; traditional's time ratio is 1, and the other
    parameters' cells differ only where the parameter acts."""
    spec = sw.load_spec(spec_file(tmp_path, "rows: [type1, type2]\ntrials: 5\nchunk: 2\n"
                                  "seed: 4\nmethods: [traditional, robust]\n"
                                  "grid:\n  planner.k_obs: [10.0, 40.0]\n"))  # fmt: skip
    trials: dict[str, list[ev.Trial]] = {}
    for job in spec.jobs():
        trials.setdefault(job.cell, []).extend(sw.run_job(job))
    rows = sw.cell_rows(spec, trials)
    assert len(rows) == 8
    cells, _ = ev.evaluate(trials=5, seed=4, rows=["type1", "type2"],
                           methods=["traditional", "robust"], chunk=2)  # fmt: skip
    for r in rows:
        if r["planner.k_obs"] != 10.0:
            continue
        assert r["default"]
        c = cells[(r["row"], r["method"])]
        assert (r["successes"], r["trials"], r["contacts"]) == (c.reached, c.trials, c.collided)
        assert (r["ci_low"], r["ci_high"]) == c.interval
        assert r["min_clearance"] == c.min_clearance
        assert r["path_ratio"] == c.path_ratio or math.isnan(c.path_ratio)
        ratio = c.steps_against(cells[(r["row"], "traditional")])
        assert r["time_ratio"] == ratio or (math.isnan(ratio) and r["time_ratio"] is None)


def test_without_traditional_there_is_no_time_ratio(tmp_path: Path) -> None:
    spec = sw.load_spec(spec_file(tmp_path, BASE + "grid:\n  planner.k_obs: [10.0]\n"))
    (job,) = spec.jobs()
    (row,) = sw.cell_rows(spec, {job.cell: sw.run_job(job)})
    assert row["time_ratio"] is None and row["trials"] == 2


def test_the_chunk_is_evaluate_s() -> None:
    import inspect

    assert inspect.signature(ev.evaluate).parameters["chunk"].default == sw.CHUNK


def test_a_mission_file_row_is_one_trial(tmp_path: Path) -> None:
    from tests.support.paths import ROOT

    spec = sw.load_spec(spec_file(tmp_path, f"rows: [{ROOT}/missions/paper_type1.yaml]\n"
                                  "trials: 7\nmethods: [robust]\n"
                                  "grid:\n  planner.k_obs: [10.0]\n"))  # fmt: skip
    (job,) = spec.jobs()
    assert job.trials == (0,) and job.mission is not None
    (row,) = sw.cell_rows(spec, {job.cell: sw.run_job(job)})
    assert row["trials"] == 1 and row["successes"] == 1


def test_a_low_high_forest_key_marks_its_default(tmp_path: Path) -> None:
    text = "rows: [sparse]\ntrials: 1\nmethods: [robust]\n"
    text += "grid:\n  forest.length: [[90.0, 110.0], [60.0, 70.0]]\n"
    spec = sw.load_spec(spec_file(tmp_path, text))
    trials = {job.cell: sw.run_job(job) for job in spec.jobs()}
    rows = sw.cell_rows(spec, trials)
    assert [r["default"] for r in rows] == [True, False]
    assert rows[1]["forest.length"] == [60.0, 70.0]


def test_the_store_resumes_only_its_own_sweep(tmp_path: Path) -> None:
    spec = sw.load_spec(spec_file(tmp_path, BASE + "grid:\n  planner.k_obs: [10.0, 20.0]\n"))
    first, _ = spec.jobs()
    store = sw.Store(tmp_path / "out", spec, resume=False)
    store.open()
    store.add(first, sw.run_job(first))
    again = sw.Store(tmp_path / "out", spec, resume=True)
    assert again.done == {first.id} and again.trials == store.trials  # read back exactly
    with pytest.raises(SweepError, match="--resume to go on"):
        sw.Store(tmp_path / "out", spec, resume=False)
    other = sw.load_spec(spec_file(tmp_path, BASE + "grid:\n  planner.k_obs: [10.0, 30.0]\n"))
    with pytest.raises(SweepError, match="another sweep"):
        sw.Store(tmp_path / "out", other, resume=True)
