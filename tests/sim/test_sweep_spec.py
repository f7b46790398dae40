"""Sweep specs and results directories that are damaged or hostile: each refused in one
line naming the file (and the key), fast, before any work; never a traceback."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from apf_mav.errors import MissionError, SweepError
from apf_mav.mission import Mission
from apf_mav.mission.loader import MAX_NODES
from apf_mav.sim import evaluate as ev
from apf_mav.sim import sweep as sw
from tests.support.mission import BASE as MISSION
from tests.support.mission import edit

BASE = "rows: [type1]\ntrials: 2\nmethods: [robust]\n"


def refused(path: Path) -> str:
    """The one line ``load_spec`` refuses ``path`` with."""
    with pytest.raises(SweepError) as err:
        sw.load_spec(path)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"{path}"), text
    return text


def spec_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


# --- the file and its YAML -----------------------------------------------------------------


def test_an_unreadable_file_says_why_in_words(tmp_path: Path) -> None:
    (tmp_path / "adir.yaml").mkdir()
    text = refused(tmp_path / "adir.yaml")
    assert text == f"{tmp_path}/adir.yaml: is a directory, not a sweep spec"
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(b"rows: [\xa3]\n")
    assert refused(latin) == f"{latin}: not UTF-8 text (byte 7)"


@pytest.mark.parametrize(
    "body",
    [
        "grid: {planner.k_obs: " + "[" * 900 + "1" + "]" * 900 + "}\n",
        "grid: {planner.k_obs: " + "[" * 150 + "1" + "]" * 150 + "}\n",
        "seed: " + "[" * 150 + "1" + "]" * 150 + "\ngrid: {planner.k_obs: [1.0]}\n",
    ],
    ids=["900 levels", "150 levels", "150 levels as the seed"],
)
def test_deep_nesting_is_one_line(tmp_path: Path, body: str) -> None:
    refused(spec_file(tmp_path, BASE + body))


@pytest.mark.parametrize("depth", [330, 400, 450])
def test_a_mission_row_nested_deep_is_its_files_one_line(tmp_path: Path, depth: int) -> None:
    """A row's mission file with a goal ~330-490 lists deep crashed the sweep with the
    mission loader's RecursionError traceback."""
    goal = "[" * depth + "1" + "]" * depth
    (tmp_path / "deep.yaml").write_text(edit(MISSION, ("[40, 40, 10]", goal)))
    spec = "rows: [deep.yaml]\ntrials: 1\ngrid: {planner.k_obs: [1.0]}\n"
    with pytest.raises(MissionError) as err:
        sw.load_spec(spec_file(tmp_path, spec))
    problem = "goal: must be a list of 3 numbers (got " + "[" * 37 + "...)"
    assert str(err.value) == f"{tmp_path}/deep.yaml:5: {problem}"


def test_a_recursive_alias_is_one_line(tmp_path: Path) -> None:
    text = refused(spec_file(tmp_path, BASE + "grid: &g {planner.k_obs: [1], planner.k_rep: *g}\n"))
    assert ":4: grid.planner.k_rep: contains itself" in text, text


def test_a_shared_alias_is_not_recursive(tmp_path: Path) -> None:
    spec = sw.load_spec(spec_file(tmp_path, BASE + "grid:\n  planner.k_obs: &v [10.0, 20.0]\n"
                                  "  planner.k_rep: *v\n"))  # fmt: skip
    assert len(spec.configs) == 4


@pytest.mark.parametrize(
    ("body", "where"),
    [
        ("grid:\n  planner.k_obs: [1.0]\n  planner.k_obs: [2.0]\n", ":6: grid: "),
        ("trials: 3\ngrid:\n  planner.k_obs: [1.0]\n", ":4: "),
        ("sample:\n  count: 2\n  params:\n    planner.k_obs: {low: 1, low: 2, high: 3}\n",
         ":7: sample.params.planner.k_obs: "),
    ],
    ids=["grid", "top level", "a sample rule"],
)  # fmt: skip
def test_a_duplicate_key_is_refused_like_the_mission_loader_does(
    tmp_path: Path, body: str, where: str
) -> None:
    text = refused(spec_file(tmp_path, BASE + body))
    assert where in text and "duplicate key" in text and "(first on line" in text, text


def test_a_key_of_the_mapping_overrides_a_merged_one_as_in_a_mission(tmp_path: Path) -> None:
    """``<<:`` as the mission loader reads it: a key of the mapping's own overrides the one
    it merges in (it was refused as a duplicate key), and a problem with it is on its line."""
    body = "grid:\n  <<: {planner.k_obs: [1.0], planner.k_rep: [5.0]}\n  planner.k_obs: [2.0]\n"
    spec = sw.load_spec(spec_file(tmp_path, BASE + body))
    assert spec.configs == ((("planner.k_obs", 2.0), ("planner.k_rep", 5.0)),)
    text = refused(spec_file(tmp_path, BASE + body.replace("[2.0]", "[-2.0]")))
    assert text.endswith(":6: grid.planner.k_obs: must be >= 0 (got -2.0)"), text
    rules = ("sample:\n  count: 20\n  params:\n    planner.k_obs: &r {low: 1, high: 3}\n"
             "    planner.k_rep: {<<: *r, high: 5}\n")  # fmt: skip
    spec = sw.load_spec(spec_file(tmp_path, BASE + rules))
    drawn = {key: [v for config in spec.configs for k, v in config if k == key]
             for key in ("planner.k_obs", "planner.k_rep")}  # fmt: skip
    assert all(1 <= v <= 3 for v in drawn["planner.k_obs"])
    assert all(1 <= v <= 5 for v in drawn["planner.k_rep"]) and max(drawn["planner.k_rep"]) > 3


@pytest.mark.parametrize(
    ("body", "end"),
    [
        ("grid: {<<: {planner.k_obs: [1.0]}, planner.k_rep: [1.0], planner.k_rep: [2.0]}\n",
         ":4: grid: duplicate key 'planner.k_rep' (first on line 4)"),
        ("grid: {<<: {planner.k_obs: [1.0], planner.k_obs: [2.0]}}\n",
         ":4: grid: duplicate key 'planner.k_obs' (first on line 4)"),
        ("grid: {<<: {planner.k_obs: [.inf]}, planner.k_rep: [1.0]}\n",
         ":4: grid.planner.k_obs: must be a finite number (got .inf)"),
        ("grid: {<<: [{5: [1.0]}], planner.k_rep: [1.0]}\n",
         ":4: grid: a key must be a name (got 5)"),
    ],
    ids=["beside a merge", "in what is merged", "a merged number", "a merged key"],
)  # fmt: skip
def test_what_a_merge_brings_in_is_checked_where_it_is_written(
    tmp_path: Path, body: str, end: str
) -> None:
    text = refused(spec_file(tmp_path, BASE + body))
    assert text.endswith(end), text


@pytest.mark.parametrize(
    ("body", "where", "got"),
    [
        ("grid: {5: [1]}\n", "grid", "5"),
        ("grid: {null: [1]}\n", "grid", "null"),
        ("grid: {~: [1]}\n", "grid", "~"),
        ("sample: {count: 2, params: {7: {low: 1, high: 2}}}\n", "sample.params", "7"),
        ("sample: {count: 2, params: {planner.k_obs: {1: 2, low: 1, high: 2}}}\n",
         "sample.params.planner.k_obs", "1"),
        ("3: 4\ngrid: {planner.k_obs: [1]}\n", None, "3"),
    ],
)  # fmt: skip
def test_a_key_that_is_not_a_name_is_refused(
    tmp_path: Path, body: str, where: str | None, got: str
) -> None:
    text = refused(spec_file(tmp_path, BASE + body))
    assert text.endswith(f"a key must be a name (got {got})"), text
    if where is not None:
        assert f": {where}: " in text, text


def _list_bomb() -> str:
    """Nine levels of nine aliases to the level below: 9⁹ values."""
    lines = ["grid:", "  planner.k_obs: [1.0]", "  planner.k_rep: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for previous, name in zip("abcdefgh", "bcdefghi", strict=True):
        lines.append(f"  planner.{name}: &{name} [{', '.join([f'*{previous}'] * 9)}]")
    return "\n".join(lines) + "\n"


def _merge_bomb(wide: bool, n: int = 2000) -> str:
    """``n`` mappings each merging in one of n keys (``wide``) or the one before it, and
    one key more: n² values from some 30 bytes each."""
    if wide:
        keys = ", ".join(f"k{i}: 1" for i in range(n))
        merges = "".join(f"  planner.m{i}: {{<<: *b}}\n" for i in range(n))
        return f"grid:\n  planner.k_obs: [1.0]\n  planner.b: &b {{{keys}}}\n{merges}"
    merges = "".join(f"  planner.m{i}: &m{i} {{<<: *m{i - 1}, k{i}: 1}}\n" for i in range(1, n))
    return f"grid:\n  planner.k_obs: [1.0]\n  planner.m0: &m0 {{k0: 1}}\n{merges}"


@pytest.mark.timeout(60)  # the merge bombs took 9-14 s at n = 2000, minutes at 4000
@pytest.mark.parametrize(
    ("body", "where"),
    [(_list_bomb(), ":12: grid.planner.g: "), (_merge_bomb(wide=True), ":5: grid: "),
     (_merge_bomb(wide=False), ":5: grid: ")],
    ids=["aliases", "wide merges", "chained merges"],
)  # fmt: skip
def test_an_alias_or_merge_bomb_is_refused_before_construction(
    tmp_path: Path, body: str, where: str
) -> None:
    """Capped as a mission file's aliases are (at MAX_NODES values), before PyYAML builds
    the data: the line and key are those of the innermost mapping or list over the cap (a
    mapping's first key's line)."""
    started = time.perf_counter()
    text = refused(spec_file(tmp_path, BASE + body))
    assert time.perf_counter() - started < 5.0
    problem = f"invalid YAML: its aliases expand it to more than {MAX_NODES:,} values"
    assert text.endswith(f"{where}{problem} (an alias bomb?)"), text


# --- the values ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("body", "key", "index"),
    [
        ("grid: {planner.k_obs: [{a: 1}]}\n", "grid.planner.k_obs", 0),
        ("grid: {planner.k_obs: [1.0, [1, [2]]]}\n", "grid.planner.k_obs", 1),
        ("grid: {planner.k_obs: [[[1]]]}\n", "grid.planner.k_obs", 0),
        ("sample: {count: 2, params: {planner.k_obs: {choices: [1.0, 2.0, {a: 1}]}}}\n",
         "sample.params.planner.k_obs", 2),
    ],
)  # fmt: skip
def test_a_value_must_be_a_scalar(tmp_path: Path, body: str, key: str, index: int) -> None:
    text = refused(spec_file(tmp_path, BASE + body))
    assert f": {key}: " in text and f"value [{index}] must be a number" in text, text


def test_a_grid_key_given_a_mapping_says_so(tmp_path: Path) -> None:
    text = refused(spec_file(tmp_path, BASE + "grid: {planner.k_obs: {a: 1}}\n"))
    assert text.endswith("grid.planner.k_obs: must be a list of values (got a mapping)"), text


@pytest.mark.parametrize(
    ("body", "problem"),
    [
        ("grid: {forest.count: [1000000000]}\n", "must be a whole number from 1 to 10,000"),
        ("grid: {forest.draws_per_obstacle: [100000]}\n", "from 1 to 10,000"),
        ("grid: {forest.width: [1.0e+9]}\n", "must be a finite number from 0 to 100000"),
        ("grid: {forest.length: [[1.0, 1.0e+9]]}\n", "0 ≤ low ≤ high ≤ 100000"),
    ],
)
def test_a_forest_too_big_to_draw_is_refused(tmp_path: Path, body: str, problem: str) -> None:
    """Before: a billion trees passed, and a worker drew 200 positions for each."""
    text = refused(spec_file(tmp_path, "rows: [sparse]\ntrials: 1\nmethods: [robust]\n" + body))
    assert problem in text, text


@pytest.mark.parametrize(
    ("rows", "body"),
    [
        ("[sparse]", "grid: {forest.cone_share: [.nan]}\n"),
        ("[sparse]", "grid: {forest.gap: [.inf]}\n"),
        ("[sparse]", "grid: {forest.length: [[1.0, .inf]]}\n"),
        ("[type1]", "grid: {planner.k_obs: [-.inf]}\n"),
        ("[type1]", "sample: {count: 2, params: {planner.k_obs: {low: 1, high: .inf}}}\n"),
        ("[type1]", "sample: {count: 2, params: {planner.k_obs: {choices: [.NaN]}}}\n"),
        ("[type1]", "seed: .nan\ngrid: {planner.k_obs: [1.0]}\n"),
        ("[type1]", "grid: {planner.k_obs: [1.0e+999]}\n"),
    ],
)
def test_a_number_that_is_not_finite_is_refused_anywhere(
    tmp_path: Path, rows: str, body: str
) -> None:
    text = refused(spec_file(tmp_path, f"rows: {rows}\ntrials: 1\nmethods: [robust]\n" + body))
    assert "must be a finite number" in text, text


@pytest.mark.parametrize(
    "body",
    [
        "rows: [sparse]\ntrials: 1\ngrid: {forest.gap: [1" + "0" * 400 + "]}\n",
        BASE + "sample: {count: 2, params: {planner.k_obs: {low: 1, high: 1" + "0" * 400 + "}}}\n",
    ],
    ids=["grid", "sample"],
)
def test_an_integer_too_big_for_a_float_is_not_finite(tmp_path: Path, body: str) -> None:
    text = refused(spec_file(tmp_path, body))
    assert "finite number" in text and "..." in text, text  # and the value is cut short


def test_every_value_is_checked_through_the_mission_model(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What the mission loader refuses the sweep refuses up front: each distinct value of
    each planner key goes through Mission.with_overrides."""
    seen: list[dict[str, object]] = []
    real = Mission.with_overrides

    def spy(self: Mission, overrides: dict[str, object]) -> Mission:
        seen.append(dict(overrides))
        return real(self, overrides)

    monkeypatch.setattr(Mission, "with_overrides", spy)
    sw.load_spec(spec_file(tmp_path, BASE + "grid:\n  planner.k_obs: [1.0, 2.0, 1.0]\n"
                           "  planner.max_steps: [900, 1000]\n"))  # fmt: skip
    assert seen == [{"planner.k_obs": 1.0}, {"planner.k_obs": 2.0},
                    {"planner.max_steps": 900}, {"planner.max_steps": 1000}]  # fmt: skip


def test_planner_bounds_apply_before_any_cluster(tmp_path: Path) -> None:
    text = refused(spec_file(tmp_path, BASE + "grid: {planner.max_steps: [1" + "0" * 23 + "]}\n"))
    assert ": grid.planner.max_steps: " in text, text


def sample(count: int, rule: str) -> str:
    return BASE + f"sample:\n  count: {count}\n  params:\n    {rule}\n"


def test_an_integer_range_checks_the_ends_it_draws(tmp_path: Path) -> None:
    """round() of a draw in [0.6, 3] is at least 1: max_steps > 0 holds for every draw."""
    rule = "planner.max_steps: {low: %s, high: 3, integer: true}"
    spec = sw.load_spec(spec_file(tmp_path, sample(20, rule % 0.6)))
    assert {v for ((_, v),) in spec.configs} <= {1, 2, 3}
    text = refused(spec_file(tmp_path, sample(2, rule % 0.4)))
    assert "sample.params.planner.max_steps: must be > 0" in text, text


def test_a_log_draw_stays_within_its_ends(tmp_path: Path) -> None:
    """exp(log(3.0)) is a little above 3.0: the draw is kept at the end that was checked."""
    spec = sw.load_spec(
        spec_file(tmp_path, sample(1, "planner.k_obs: {low: 3.0, high: 3.0, log: true}"))
    )
    assert spec.configs == ((("planner.k_obs", 3.0),),)


def test_log_and_integer_are_true_or_false(tmp_path: Path) -> None:
    text = refused(spec_file(tmp_path, sample(1, "planner.k_obs: {low: 1, high: 3, log: [1]}")))
    assert text.endswith("log: must be true or false (got [1])"), text


# --- the size ------------------------------------------------------------------------------

GRID_9x10 = "".join(
    f"  planner.{k}: [{', '.join(str(v) for v in range(1, 11))}]\n"
    for k in ("k_obs", "k_rep", "rho_0", "rho_rep0", "k_att", "reach_exponent", "u_min",
              "goal_tolerance", "slot_tolerance")
)  # fmt: skip


@pytest.mark.parametrize(
    ("text", "runs"),
    [
        (BASE + "grid:\n" + GRID_9x10, 2 * 10**9),
        (BASE + "sample: {count: 1000000000000, params: {planner.k_obs: {low: 1, high: 2}}}\n",
         2 * 10**12),
        ("rows: [type1]\ntrials: " + str(10**29) + "\nmethods: [robust]\n"
         "grid: {planner.k_obs: [1.0]}\n", 10**29),
        ("rows: [type1, type2]\ntrials: 1000\nmethods: [traditional, robust]\n"
         "grid: {planner.k_obs: [" + ", ".join(str(v) for v in range(1, 252)) + "]}\n",
         251 * 2 * 2000),
    ],
    ids=["9 keys x 10 values", "a sample of 10^12", "10^29 trials", "just above"],
)  # fmt: skip
def test_a_spec_too_big_is_refused_with_its_count_without_enumerating(
    tmp_path: Path, text: str, runs: int
) -> None:
    start = time.monotonic()
    message = refused(spec_file(tmp_path, text))
    assert time.monotonic() - start < 5
    assert runs > sw.MAX_RUNS
    assert f"{runs:,} runs" in message and f"{sw.MAX_RUNS:,}" in message, message


def test_a_spec_at_the_cap_loads(tmp_path: Path) -> None:
    spec = sw.load_spec(spec_file(tmp_path, "rows: [type1]\ntrials: 500000\nmethods: [robust]\n"
                                  "grid: {planner.k_obs: [1.0, 2.0]}\n"))  # fmt: skip
    assert len(spec.configs) * spec.trials == sw.MAX_RUNS


# --- a damaged results directory -----------------------------------------------------------


def results(tmp_path: Path) -> tuple[sw.Spec, Path, Path]:
    """A spec, and its results directory with one finished job (made-up trials: no
    simulator), and that job's part file."""
    spec = sw.load_spec(spec_file(tmp_path, BASE + "grid:\n  planner.k_obs: [10.0, 20.0]\n"))
    job = spec.jobs()[0]
    store = sw.Store(tmp_path / "out", spec, resume=False)
    store.open()
    trials = [ev.Trial(job.row, t, job.method, "reached", 100, 12.5, 0.8, 10.0)
              for t in job.trials]  # fmt: skip
    store.add(job, trials)
    return spec, tmp_path / "out", tmp_path / "out" / "trials" / f"{job.id}.parquet"


def test_an_intact_results_directory_reads_back(tmp_path: Path) -> None:
    spec, out, _ = results(tmp_path)
    again = sw.Store(out, spec, resume=True)
    assert len(again.done) == 1 and sum(map(len, again.trials.values())) == 2


@pytest.mark.parametrize("manifest", ["[1, 2]", '"x"', "{}", '{"fingerprint": 3}', "{", "\udcff"])
def test_resume_with_a_damaged_manifest(tmp_path: Path, manifest: str) -> None:
    spec, out, _ = results(tmp_path)
    (out / "sweep.json").write_text(manifest, errors="surrogateescape")
    with pytest.raises(SweepError) as err:
        sw.Store(out, spec, resume=True)
    assert str(err.value).startswith(f"{out}/sweep.json: damaged"), err.value


def test_resume_with_a_corrupt_part(tmp_path: Path) -> None:
    spec, out, part = results(tmp_path)
    part.write_bytes(b"PAR1 not really")
    with pytest.raises(SweepError) as err:
        sw.Store(out, spec, resume=True)
    assert str(err.value).startswith(f"{part}: damaged (not a Parquet file)"), err.value


def test_resume_with_a_part_of_other_columns_or_types(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    spec, out, part = results(tmp_path)
    good = pq.read_table(part)
    for table, why in [
        (pa.table({"a": [1]}), "columns a"),
        (good.drop_columns(["straight"]), "columns"),
        (good.set_column(5, "steps", pa.array(["x", "y"])), "steps 'x' is not int"),
        (good.set_column(0, "cell", pa.array(["0" * 16, "0" * 16])), "another cell's"),
        (good.slice(0, 1), "not that job's trials"),
    ]:
        pq.write_table(table, part)
        with pytest.raises(SweepError) as err:
            sw.Store(out, spec, resume=True)
        assert str(err.value).startswith(f"{part}: damaged ({why}"), err.value


def test_resume_with_a_part_of_no_job_of_the_spec(tmp_path: Path) -> None:
    spec, out, part = results(tmp_path)
    (out / "trials" / "stray.parquet").write_bytes(part.read_bytes())
    with pytest.raises(SweepError, match=r"stray\.parquet: not a part of this sweep"):
        sw.Store(out, spec, resume=True)


def test_the_trial_types_cover_the_trial(tmp_path: Path) -> None:
    assert list(sw._TRIAL_TYPES) == sw._TRIAL_FIELDS


def test_a_results_directory_that_cannot_be_made(tmp_path: Path) -> None:
    spec = sw.load_spec(spec_file(tmp_path, BASE + "grid:\n  planner.k_obs: [10.0]\n"))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "trials").write_text("a file")
    with pytest.raises(SweepError, match=r"cannot write the results"):
        sw.Store(tmp_path / "out", spec, resume=False).open()


def test_the_cli_says_it_in_one_line_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from apf_mav.cli import main

    spec, out, _ = results(tmp_path)
    (out / "sweep.json").write_text(json.dumps([1, 2]))
    assert main(["sweep", spec.source, "--out", str(out), "--resume"]) == 1
    err = capsys.readouterr().err.strip()
    expected = f"{out}/sweep.json: damaged, or not the manifest of a sweep's results"
    assert err == f"error: {expected}: choose another --out", err


@pytest.mark.parametrize(
    ("body", "problem"),
    [
        (
            "grid: {planner.k_obs: [!!float abc]}\n",
            ":4: grid.planner.k_obs: invalid YAML: cannot read 'abc' as float",
        ),
        (
            "seed: " + "7" * 5000 + "\n",
            ":4: seed: invalid YAML: an integer of 5,000 digits (Python reads 4,300 at most)",
        ),
    ],
    ids=["tagged", "digits"],
)
def test_a_scalar_construction_cannot_read_is_one_line(
    tmp_path: Path, body: str, problem: str
) -> None:
    """Each was a ValueError traceback from YAML's constructor."""
    path = spec_file(tmp_path, BASE + body)
    assert refused(path).startswith(f"{path}{problem}")
