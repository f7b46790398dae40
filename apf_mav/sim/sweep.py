"""Parameter sweeps: a grid (or a random sample) of planner gains and generator parameters
× scenario rows × methods × trials, run on Dask's distributed scheduler.

A sweep spec (YAML) names what to run::

    rows: [forest, type1, type2]    # evaluate rows, or mission files (one trial each)
    trials: 50                      # per cell
    seed: 0                         # the layouts' seed: layout(row, seed, trial)
    methods: [traditional, robust]  # methods or ablations (robust-<fix>, robust+<fix>)
    chunk: 50                       # trials per task (default: evaluate's 50)
    grid:                           # every combination of the values ...
      planner.k_obs: [5, 10, 20]
      planner.rho_0: [2, 3, 5]
    sample:                         # ... or (instead of grid) a seeded random sample
      count: 20
      seed: 0
      params:
        planner.k_obs: {low: 1, high: 40, log: true}
        forest.count: {choices: [50, 100]}
        planner.max_steps: {low: 800, high: 4000, integer: true}

The keys are the dotted paths of ``replay --set`` (``planner.*``, validated like a mission
file) and the forest rows' generator parameters (``forest.*``: the fields of
:class:`~apf_mav.sim.forest.ForestSpec`); ``flight.*`` does not act offline and is refused,
like a ``forest.*`` key with a row that has no forest. Every value is checked before any
work (a ``planner.*`` one through the mission model, as the mission loader would), and a spec
of more than :data:`MAX_RUNS` runs is refused with its count.

A *cell* is one (parameters, row, method); a *job* is a fixed run of trials of one cell
(``chunk`` of them, whatever the workers), simulated in lockstep by one
:func:`~apf_mav.sim.simulate.simulate_batch`: the per-task overhead stays small, and the
chunks are those of ``evaluate``, so a default cell gives ``evaluate``'s numbers to the bit.
A cell's figures are computed from its trials sorted by trial index.

The results (:class:`Store`): one Parquet part per finished job under ``OUT/trials/``
(written as jobs finish, atomically: a part is whole or absent), and the cell table
``OUT/cells.parquet`` + ``OUT/cells.csv`` rebuilt from them as cells finish. Dask and pyarrow
are the ``[cluster]`` extra, imported only when a sweep runs or its results are read.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import hashlib
import itertools
import json
import logging
import math
import os
import reprlib
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from apf_mav.core.geometry import Obstacles, min_clearance
from apf_mav.errors import ApfMavError, MissionError, SweepError
from apf_mav.mission import Mission
from apf_mav.mission._validation import Loc
from apf_mav.mission.loader import (
    ALIAS_BOMB,
    alias_bomb,
    read_text,
    scalar_problem,
    walk_nodes,
)
from apf_mav.mission.shipped import resolve
from apf_mav.planner.config import MAX_DISTANCE, METHODS, PlannerConfig
from apf_mav.sim import evaluate as ev
from apf_mav.sim.forest import FOREST_ROWS, CrowdedForestError, ForestSpec, forest_layout
from apf_mav.sim.simulate import simulate_batch

__all__ = [
    "CHUNK",
    "INSTALL_HINT",
    "Job",
    "Spec",
    "Store",
    "SweepInterrupted",
    "cell_rows",
    "load_spec",
    "run_job",
    "run_sweep",
]

#: Trials per job unless the spec says: evaluate's chunk, so that a sweep's default cells
#: are evaluate's batches exactly.
CHUNK = 50

#: What to run when the extra is missing.
INSTALL_HINT = "apf-mav sweep needs the cluster extra: pip install 'apf_mav[cluster]'"

#: The spec's top-level keys.
SPEC_KEYS = ("rows", "trials", "seed", "methods", "chunk", "grid", "sample")

#: The baseline of the time ratio.
BASELINE = "traditional"

Params = tuple[tuple[str, Any], ...]


# --- the spec ------------------------------------------------------------------------------

#: The most a forest's whole-number parameters (``count``, ``draws_per_obstacle``) may be:
#: every trial draws up to count × draws_per_obstacle positions.
FOREST_MAX_COUNT = 10_000

#: The most runs (configurations × trials × methods, a mission-file row one trial) one spec
#: may ask for: above it the spec is refused before anything is enumerated, with the count.
MAX_RUNS = 1_000_000

_FLOAT = "tag:yaml.org,2002:float"


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict = 3, 4, 4
_REPR.maxstring = _REPR.maxlong = _REPR.maxother = 40


def _show(value: Any) -> str:
    """``repr`` of a value the user gave, cut short (a deep or huge one stays short)."""
    return _REPR.repr(value)


def _finite(value: Any) -> bool:
    """A number (not a bool) that a float can hold: not nan, not ±inf, not a huge int."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _read(path: Path) -> str:
    return read_text(path, "a sweep spec", lambda problem: SweepError(problem, file=path))


def _parse(text: str, path: Path) -> tuple[Any, dict[tuple[str, ...], int]]:
    """The spec's data and the line of its mapping keys (:func:`_key_lines`); its node tree
    is checked first (:func:`_check_nodes`), before construction follows its aliases and
    merges its ``<<:`` keys in."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, {}
        _check_nodes(node, path, loader)
        return loader.construct_document(node), _key_lines(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = exc.problem or exc.context or "invalid YAML"
        raise SweepError(f"invalid YAML: {problem}", file=path, line=line) from None
    except yaml.YAMLError as exc:
        raise SweepError(f"invalid YAML: {exc}", file=path) from None
    except RecursionError:
        raise SweepError("invalid YAML: nested too deeply", file=path) from None
    finally:
        loader.dispose()


def _check_nodes(root: yaml.Node, path: Path, loader: yaml.SafeLoader) -> None:
    """Refuse, on the node tree as the file gives it (``<<:`` not yet merged in: a key of
    the mapping's own overrides one it merges in, as the mission loader has it), what the
    data no longer shows: an alias bomb (aliases or merges that expand the spec beyond
    :data:`~apf_mav.mission.loader.MAX_NODES` values, which construction would take
    forever to build), what :func:`~apf_mav.mission.loader.walk_nodes` refuses (a node
    inside itself, a duplicate key), a key that is not a name, a number that is not
    finite. What a ``<<:`` key merges in is checked where it is written."""
    bomb = alias_bomb(root)

    def fail(problem: str, line: int, loc: Loc) -> SweepError:
        keys = ".".join(part for part in loc if isinstance(part, str))
        return SweepError(problem, file=path, line=line, path=keys or None)

    for node, loc in walk_nodes(root, fail, names=True, keys_first=True, merges=True):
        line = node.start_mark.line + 1
        if node is bomb:
            raise fail(f"invalid YAML: {ALIAS_BOMB}", line, loc)
        problem = scalar_problem(node)
        if problem is not None:  # construction would raise ValueError
            raise fail(problem, line, loc)
        number = isinstance(node, yaml.ScalarNode) and node.tag == _FLOAT
        if number and not _finite(loader.construct_object(node)):
            raise fail(f"must be a finite number (got {node.value})", line, loc)
    if bomb is not None:  # not met on the walk (walk_nodes passes over no such node)
        raise SweepError(f"invalid YAML: {ALIAS_BOMB}", file=path)


def _key_lines(root: yaml.Node) -> dict[tuple[str, ...], int]:
    """The 1-based line of every mapping key by its path of keys (lists are not entered),
    on the node tree construction left (``<<:`` merged in, a key of the mapping's own last:
    the line of the value the data holds); a mapping given in several places, at the first
    only."""
    lines: dict[tuple[str, ...], int] = {}
    done: set[int] = set()
    stack: list[tuple[yaml.Node, tuple[str, ...]]] = [(root, ())]
    while stack:
        node, keys = stack.pop()
        if not isinstance(node, yaml.MappingNode) or id(node) in done:
            continue
        done.add(id(node))
        below = []
        for key, value in node.value:
            lines[(*keys, key.value)] = key.start_mark.line + 1
            below.append((value, (*keys, key.value)))
        stack.extend(reversed(below))
    return lines


@dataclass(frozen=True)
class Spec:
    """A loaded sweep spec (see the module docs)."""

    rows: tuple[str, ...]
    trials: int
    seed: int
    methods: tuple[str, ...]
    chunk: int
    keys: tuple[str, ...]  # the swept keys, in the spec's order
    configs: tuple[Params, ...]  # every parameter combination
    missions: Mapping[str, dict[str, Any]] = field(default_factory=dict)  # file rows' data
    source: str = "<spec>"

    def trials_of(self, row: str) -> int:
        """A mission file is one layout: one trial; a generated row has ``trials``."""
        return 1 if row in self.missions else self.trials

    def cells(self) -> Iterator[tuple[Params, str, str]]:
        for params in self.configs:
            for row in self.rows:
                for method in self.methods:
                    yield params, row, method

    def jobs(self) -> list[Job]:
        """Every job, in the order they are queued: the long rows' first among the short
        ones (as evaluate does), each cell's chunks together."""
        jobs = [
            Job(params, row, method, self.seed, tuple(part), self.missions.get(row))
            for params, row, method in self.cells()
            for part in ev.chunks(self.trials_of(row), self.chunk)
        ]
        long = [j for j in jobs if j.row in ev.LONG_ROWS]
        short = [j for j in jobs if j.row not in ev.LONG_ROWS]
        paired = [j for pair in zip(short, long, strict=False) for j in pair]
        k = min(len(short), len(long))
        return paired + short[k:] + long[k:]

    def fingerprint(self) -> str:
        """What makes two sweeps the same (for --resume): everything but the file name."""
        data = [self.rows, self.trials, self.seed, self.methods, self.chunk, self.configs,
                sorted(self.missions.items())]  # fmt: skip
        return hashlib.sha256(json.dumps(data, default=str).encode()).hexdigest()[:16]

    def defaults(self, row: str) -> dict[str, Any]:
        """The default value of each swept key for ``row`` (the configuration evaluate
        runs)."""
        out: dict[str, Any] = {}
        planner = PlannerConfig()
        if row in self.missions:
            planner = PlannerConfig.model_validate(self.missions[row].get("planner") or {})
        for key in self.keys:
            group, _, name = key.partition(".")
            if group == "planner":
                out[key] = getattr(planner, name)
            elif group == "forest" and row in FOREST_ROWS:
                out[key] = getattr(FOREST_ROWS[row], name)
        return out


def cell_id(params: Params, row: str, method: str, seed: int) -> str:
    """A stable name for a cell (file names, Dask keys)."""
    text = json.dumps([list(map(list, params)), row, method, seed], default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Job:
    """Some trials of one cell: the unit of work sent to a worker (picklable)."""

    params: Params
    row: str
    method: str
    seed: int
    trials: tuple[int, ...]
    mission: dict[str, Any] | None = None  # a mission-file row's data; None: generated

    @property
    def cell(self) -> str:
        return cell_id(self.params, self.row, self.method, self.seed)

    @property
    def id(self) -> str:
        return f"{self.cell}-{self.trials[0]:05d}"


def load_spec(path: str | Path) -> Spec:
    """Read and check a sweep spec; every problem is one :class:`SweepError` line naming
    the file, the line and the key."""
    path = Path(path)
    data, lines = _parse(_read(path), path)
    return _build(data, path, lines)


def _build(data: Any, path: Path, lines: Mapping[tuple[str, ...], int]) -> Spec:
    def fail(problem: str, *at: str) -> SweepError:
        line = None
        for n in range(len(at), 0, -1):
            if at[:n] in lines:
                line = lines[at[:n]]
                break
        return SweepError(problem, file=path, line=line, path=".".join(at) or None)

    def failing(*at: str) -> Callable[[str], SweepError]:
        return lambda problem: fail(problem, *at)

    if not isinstance(data, dict):
        raise fail("a sweep spec is a mapping (rows:, trials:, methods:, grid: or sample:)")
    for key in data:
        if key not in SPEC_KEYS:
            close = difflib.get_close_matches(str(key), SPEC_KEYS, n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(SPEC_KEYS)}"
            raise fail(f"unknown key ({hint})", str(key))

    def whole(key: str, default: int | None, least: int) -> int:
        value = data.get(key, default)
        if value is None:
            raise fail("missing (a whole number)", key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail(f"must be a whole number (got {_show(value)})", key)
        if value < least:
            raise fail(f"must be at least {least} (got {value})", key)
        return value

    def names(key: str) -> list[str]:
        value = data.get(key)
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value:
            raise fail("must be a non-empty list", key)
        if not all(isinstance(v, str) for v in value):
            raise fail(f"must be a list of names (got {_show(value)})", key)
        return list(dict.fromkeys(value))

    trials = whole("trials", None, 1)
    seed = whole("seed", 0, 0)
    chunk = whole("chunk", CHUNK, 1)
    methods = names("methods") if "methods" in data else list(METHODS)
    for m in methods:
        try:
            ev.variant(m)
        except ValueError:
            known = [*METHODS, *ev.ABLATIONS]
            close = difflib.get_close_matches(m, known, n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(METHODS)}"
            raise fail(f"unknown method {m!r} ({hint})", "methods") from None
    rows = names("rows")
    missions: dict[str, dict[str, Any]] = {}
    for row in rows:
        if row in ev.ROWS:
            continue
        if not (row.endswith((".yaml", ".yml")) or "/" in row):
            close = difflib.get_close_matches(row, ev.ROWS, n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"rows: {', '.join(ev.ROWS)}"
            raise fail(f"unknown row {row!r} ({hint}; or a mission file)", "rows")
        try:
            file = path.parent / row if (path.parent / row).exists() else resolve(row)
        except (OSError, ValueError):  # a NUL in the name, a name too long, ...
            raise fail(f"row {_show(row)} is not a file name", "rows") from None
        missions[row] = Mission.from_yaml(file).to_dict()  # a bad file: its own error line

    row_trials = sum(1 if r in missions else trials for r in rows)  # of one configuration
    if ("grid" in data) == ("sample" in data):
        raise fail("give either grid: or sample: (the parameters to sweep)")
    if "grid" in data:
        grid = data["grid"]
        if not isinstance(grid, dict) or not grid:
            raise fail("empty grid: give at least one key with a list of values", "grid")
        keys = [str(k) for k in grid]
        values: dict[str, list[Any]] = {}
        for key, vals in zip(keys, grid.values(), strict=True):
            if isinstance(vals, dict):
                raise fail("must be a list of values (got a mapping)", "grid", key)
            if not isinstance(vals, list):
                vals = [vals]
            if not vals:
                raise fail("empty list of values", "grid", key)
            values[key] = _distinct(vals, failing("grid", key))
        size = math.prod(len(v) for v in values.values())
        _check_size(size, len(methods), row_trials, fail, "grid")
        for key in keys:
            _check_key(key, values[key], rows, missions, failing("grid", key))
        configs = [
            tuple(zip(keys, combo, strict=True))
            for combo in itertools.product(*(values[k] for k in keys))
        ]
    else:
        keys, configs = _sample(data["sample"], rows, missions, fail, (len(methods), row_trials))
    return Spec(
        rows=tuple(rows),
        trials=trials,
        seed=seed,
        methods=tuple(methods),
        chunk=chunk,
        keys=tuple(keys),
        configs=tuple(configs),
        missions=missions,
        source=str(path),
    )


def _hashable(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


def _distinct(values: list[Any], fail: Callable[[str], SweepError]) -> list[Any]:
    """The distinct values of a key, in order, a ``[low, high]`` pair as a tuple; a value is
    a scalar or a list of scalars (nothing deeper: no mapping, no list in a list)."""
    for i, value in enumerate(values):
        items = value if isinstance(value, list) else [value]
        if isinstance(value, dict) or any(isinstance(v, list | dict) for v in items):
            raise fail(f"value [{i}] must be a number, a name or a [low, high] pair "
                       f"(got {_show(value)})")  # fmt: skip
    return list(dict.fromkeys(map(_hashable, values)))


def _check_size(
    configs: int, methods: int, trials: int, fail: Callable[..., SweepError], key: str
) -> None:
    """Refuse a spec of more than :data:`MAX_RUNS` runs (``configs`` × ``methods`` ×
    ``trials`` over the rows), counted without enumerating them."""
    runs = configs * methods * trials
    if runs > MAX_RUNS:
        counts = f"{_count(configs, 'configuration')} × {_count(methods, 'method')} × "
        counts += _count(trials, "trial") + " over the rows"
        raise fail(f"{runs:,} runs ({counts}): more than the {MAX_RUNS:,} a sweep may hold",
                   key)  # fmt: skip


def _count(n: int, what: str) -> str:
    return f"{n:,} {what}{'' if n == 1 else 's'}"


def _sample(
    sample: Any,
    rows: list[str],
    missions: Mapping[str, dict[str, Any]],
    fail: Callable[..., SweepError],
    per_config: tuple[int, int],
) -> tuple[list[str], list[Params]]:
    """The keys and the configurations of ``sample:``. Every value a key can be drawn is
    checked: each of its choices, or both ends of its range (a draw is kept within them,
    an integer one within the ends rounded)."""
    if not isinstance(sample, dict):
        raise fail("must be a mapping (count:, seed:, params:)", "sample")
    for key in sample:
        if key not in ("count", "seed", "params"):
            raise fail("unknown key (known: count, seed, params)", "sample", str(key))
    count, seed = sample.get("count"), sample.get("seed", 0)
    for name, value in (("count", count), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int) or value < (name == "count"):
            raise fail(f"must be a whole number ≥ {int(name == 'count')} (got {_show(value)})",
                       "sample", name)  # fmt: skip
    _check_size(count, *per_config, fail, "sample")  # type: ignore[arg-type]
    params = sample.get("params")
    if not isinstance(params, dict) or not params:
        raise fail("empty: give at least one key with {low:, high:} or {choices:}",
                   "sample", "params")  # fmt: skip
    keys = [str(k) for k in params]
    draws: dict[str, Callable[[np.random.Generator], Any]] = {}
    for key, rule in zip(keys, params.values(), strict=True):

        def bad(problem: str, k: str = key) -> SweepError:
            return fail(problem, "sample", "params", k)

        if not isinstance(rule, dict):
            raise bad("must be {low:, high:[, log:, integer:]} or {choices: [...]}")
        extra = sorted(map(str, set(rule) - {"low", "high", "log", "integer", "choices"}))
        if extra:
            raise bad(f"unknown field {extra[0]!r} (low, high, log, integer, choices)")
        if "choices" in rule:
            choices = rule["choices"]
            if not isinstance(choices, list) or not choices:
                raise bad("choices: must be a non-empty list")

            def bad_choice(problem: str, k: str = key) -> SweepError:
                return bad(f"choices: {problem}", k)

            choices = _distinct(choices, bad_choice)
            _check_key(key, choices, rows, missions, bad)

            def pick(rng: np.random.Generator, c: list[Any] = choices) -> Any:
                return c[int(rng.integers(len(c)))]

            draws[key] = pick
            continue
        low: Any = rule.get("low")
        high: Any = rule.get("high")
        if not (_finite(low) and _finite(high)):
            raise bad(f"low and high must be finite numbers (got {_show(low)}, {_show(high)})")
        if not low <= high:
            raise bad(f"low must not exceed high (got {low}, {high})")
        log, integer = rule.get("log", False), rule.get("integer", False)
        for name, flag in (("log", log), ("integer", integer)):
            if not isinstance(flag, bool):
                raise bad(f"{name}: must be true or false (got {_show(flag)})")
        if log and low <= 0:
            raise bad(f"log: needs low > 0 (got {low})")
        ends: list[Any] = [round(low), round(high)] if integer else [float(low), float(high)]
        _check_key(key, ends, rows, missions, bad)

        def draw(
            rng: np.random.Generator, lo: float = float(low), hi: float = float(high),
            lg: bool = log, it: bool = integer,
        ) -> Any:  # fmt: skip
            x = math.exp(rng.uniform(math.log(lo), math.log(hi))) if lg else rng.uniform(lo, hi)
            x = min(max(float(x), lo), hi)  # exp(log(hi)) can be a little above hi
            return round(x) if it else x

        draws[key] = draw
    rng = np.random.default_rng(seed)
    configs: list[Params] = []
    for _ in range(count):  # type: ignore[arg-type]
        configs.append(tuple((k, draws[k](rng)) for k in keys))
    return keys, list(dict.fromkeys(configs))


#: ForestSpec's fields by kind.
_FOREST_FIELDS = {f.name: f for f in dataclasses.fields(ForestSpec)}


def _check_key(
    key: str,
    values: Sequence[Any],
    rows: Sequence[str],
    missions: Mapping[str, dict[str, Any]],
    fail: Callable[[str], SweepError],
) -> None:
    """Refuse a key that cannot be swept or a value it cannot take."""
    group, dot, name = key.partition(".")
    if group == "flight":
        raise fail("flight.* keys act only in flight, not in the offline simulator: refused")
    if not dot or group not in ("planner", "forest") or not name:
        raise fail("only planner.* (as replay --set) and forest.* keys can be swept")
    if group == "planner":
        if name == "method":
            raise fail("the methods are chosen with methods:, not swept as a key")
        probe = {**ev.GENERATORS["type1"](np.random.default_rng(0)), "name": "probe"}
        for row in rows:
            if row in missions:
                probe = missions[row]
                break
        mission = Mission.from_dict(probe, source="<sweep>")
        for value in values:
            try:
                mission.with_overrides({key: list(value) if isinstance(value, tuple) else value})
            except MissionError as exc:
                raise fail(exc.problem) from None
        return
    if name not in _FOREST_FIELDS:
        close = difflib.get_close_matches(name, list(_FOREST_FIELDS), n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(_FOREST_FIELDS)}"
        raise fail(f"unknown key ({hint})")
    bare = [r for r in rows if r not in FOREST_ROWS]
    if bare:
        raise fail(
            f"row {bare[0]!r} has no generator parameter {name!r} "
            f"(forest.* keys act on the forest rows: {', '.join(FOREST_ROWS)})"
        )
    kind = type(getattr(FOREST_ROWS["forest"], name))
    for value in values:
        if kind is tuple:
            ok = (isinstance(value, tuple) and len(value) == 2 and all(map(_finite, value))
                  and 0 <= value[0] <= value[1] <= MAX_DISTANCE)  # fmt: skip
            if not ok:
                raise fail(
                    f"must be [low, high] with 0 ≤ low ≤ high ≤ {MAX_DISTANCE:g} "
                    f"(got {_show(value)})"
                )
        elif kind is int:
            most = FOREST_MAX_COUNT
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= most:
                raise fail(f"must be a whole number from 1 to {most:,} (got {_show(value)})")
        elif not _finite(value) or not 0 <= value <= MAX_DISTANCE:
            raise fail(f"must be a finite number from 0 to {MAX_DISTANCE:g} (got {_show(value)})")
        elif name == "cone_share" and value > 1:
            raise fail(f"must be in [0, 1] (got {_show(value)})")


# --- one job -------------------------------------------------------------------------------


def _forest_layout(row: str, seed: int, trial: int, spec: ForestSpec, attempts: int = 100
                   ) -> Mission:  # fmt: skip
    """:func:`~apf_mav.sim.evaluate.layout` with another :class:`ForestSpec`: the same rng,
    the same redraws (tests/sim/test_sweep.py checks the two agree on the default spec)."""
    rng = np.random.default_rng([seed, ev.ROWS.index(row), trial])
    last = ""
    for _ in range(attempts):
        try:
            data = forest_layout(rng, spec, row, ev.TABLE3_OFFSETS)
            mission = Mission.from_dict(data, source=f"<{row} trial {trial}>")
        except (MissionError, CrowdedForestError) as exc:
            last = str(exc)
            continue
        obstacles = Obstacles.from_specs(mission.obstacles)
        if min_clearance(mission.final_positions, obstacles).min() >= ev.FINAL_CLEARANCE:
            return mission
        last = "a final slot inside or against an obstacle"
    raise SweepError(f"no valid layout in {attempts} draws ({last})",
                     path=f"{row} trial {trial} with {spec}")  # fmt: skip


def _missions(job: Job) -> list[Mission]:
    if job.mission is not None:
        return [Mission.from_dict(job.mission, source=f"<{job.row}>") for _ in job.trials]
    forest = {k.removeprefix("forest."): v for k, v in job.params if k.startswith("forest.")}
    if not forest:
        return [ev.layout(job.row, job.seed, t) for t in job.trials]
    spec = dataclasses.replace(FOREST_ROWS[job.row], **forest)
    return [_forest_layout(job.row, job.seed, t, spec) for t in job.trials]


def run_job(job: Job) -> list[ev.Trial]:
    """Simulate one job's trials in lockstep (what a worker runs). The method's own
    overrides (an ablation's switch) come after the swept ones."""
    base, own = ev.variant(job.method)
    planner = {k: list(v) if isinstance(v, tuple) else v
               for k, v in job.params if k.startswith("planner.")}  # fmt: skip
    overrides = {**planner, **own}
    missions = _missions(job)
    try:
        if overrides:
            missions = [m.with_overrides(overrides) for m in missions]
    except MissionError as exc:
        raise SweepError(exc.problem, path=exc.path) from None
    results = simulate_batch(missions, base)
    return [
        ev.Trial(
            row=job.row,
            trial=t,
            method=job.method,
            outcome=r.outcome,
            steps=r.steps,
            path_length=float(r.path_lengths[r.leader]),
            min_clearance=r.min_obstacle_clearance,
            straight=float(np.linalg.norm(m.goal_array - m.starts[m.leader_index])),
        )
        for t, r, m in zip(job.trials, results, missions, strict=True)
    ]


# --- the cells -----------------------------------------------------------------------------


def _tabulate(trials: Sequence[ev.Trial]) -> ev.Cell:
    cell = ev.Cell()
    for t in sorted(trials, key=lambda t: t.trial):
        cell.add(t)
    return cell


def _num(x: float) -> float | None:
    return None if math.isnan(x) else x


def cell_rows(spec: Spec, trials: Mapping[str, Sequence[ev.Trial]]) -> list[dict[str, Any]]:
    """One row per finished cell (in the spec's order), from ``trials`` by cell id: the
    parameters, row, method, successes, trials, Wilson interval, contacts, path ratio, time
    ratio (against traditional's cell of the same parameters and row, on the layouts both
    reached; None when traditional is not swept or its cell has not finished) and the least
    clearance."""
    out: list[dict[str, Any]] = []
    for params, row, method in spec.cells():
        cid = cell_id(params, row, method, spec.seed)
        runs = trials.get(cid, ())
        if len(runs) < spec.trials_of(row):
            continue
        cell = _tabulate(runs)
        ratio: float | None = None
        if BASELINE in spec.methods:
            base_runs = trials.get(cell_id(params, row, BASELINE, spec.seed), ())
            if len(base_runs) == spec.trials_of(row):
                ratio = _num(cell.steps_against(_tabulate(base_runs)))
        lo, hi = cell.interval
        defaults = spec.defaults(row)
        out.append(
            {
                **{k: _plain(v) for k, v in params},
                "params": json.dumps({k: _plain(v) for k, v in params}),
                "default": all(_plain(defaults.get(k)) == _plain(v) for k, v in params),
                "row": row,
                "method": method,
                "successes": cell.reached,
                "trials": cell.trials,
                "rate": cell.rate,
                "ci_low": lo,
                "ci_high": hi,
                "contacts": cell.collided,
                "path_ratio": _num(cell.path_ratio),
                "time_ratio": ratio,
                "min_clearance": cell.min_clearance,
                "cell": cid,
            }
        )
    return out


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


# --- the results on disk -------------------------------------------------------------------


def _arrow() -> Any:
    try:
        import pyarrow
        import pyarrow.csv
        import pyarrow.parquet
    except ImportError:
        raise SweepError(INSTALL_HINT) from None
    return pyarrow


_TRIAL_FIELDS = [f.name for f in dataclasses.fields(ev.Trial)]

#: The type of each field of a trial read back.
_TRIAL_TYPES: dict[str, type] = {
    "row": str, "trial": int, "method": str, "outcome": str, "steps": int,
    "path_length": float, "min_clearance": float, "straight": float,
}  # fmt: skip


class Store:
    """A sweep's results directory (see the module docs); ``trials`` holds every finished
    job's trials by cell id, ``done`` the finished jobs' ids."""

    MANIFEST = "sweep.json"

    def __init__(self, out: str | Path, spec: Spec, resume: bool) -> None:
        self.pa = _arrow()
        self.out = Path(out)
        self.spec = spec
        self.parts = self.out / "trials"
        self.trials: dict[str, list[ev.Trial]] = {}
        self.done: set[str] = set()
        self.manifest = self.out / self.MANIFEST
        # A directory where nothing finished (the cluster was never reached, say) is
        # taken as empty.
        if self.manifest.exists() and any(self.parts.glob("*.parquet")):
            if not resume:
                raise SweepError(
                    "already holds a sweep's results: --resume to go on with it, or another --out",
                    file=self.out,
                )
            old = self._fingerprint()
            if old != spec.fingerprint():
                raise SweepError(
                    f"holds the results of another sweep (not {spec.source} as it is now): "
                    "choose another --out",
                    file=self.out,
                )
            self._load()

    def open(self) -> None:
        """Make the directory and write the manifest: when the first job is about to be
        submitted, not before (a sweep that never started leaves nothing behind)."""
        text = json.dumps({"fingerprint": self.spec.fingerprint(), "spec": self.spec.source})

        def write_manifest(p: Path) -> None:
            p.write_text(text)

        try:
            self.parts.mkdir(parents=True, exist_ok=True)
            self._write_atomic(self.manifest, write_manifest)
        except OSError as exc:
            raise SweepError(f"cannot write the results: {exc.strerror or exc}",
                             file=exc.filename or self.out) from None  # fmt: skip

    def _fingerprint(self) -> str:
        """The manifest's fingerprint; a manifest that is not one is a damaged directory."""
        damaged = SweepError(
            "damaged, or not the manifest of a sweep's results: choose another --out",
            file=self.manifest,
        )
        try:
            data = json.loads(self.manifest.read_text(encoding="utf-8"))
        except (OSError, ValueError):  # UnicodeDecodeError and JSONDecodeError included
            raise damaged from None
        if not isinstance(data, dict) or not isinstance(data.get("fingerprint"), str):
            raise damaged
        fingerprint: str = data["fingerprint"]
        return fingerprint

    def _load(self) -> None:
        """Read back the finished jobs' parts; each must be a job of this spec, whole."""
        jobs = {job.id: job for job in self.spec.jobs()}
        for part in sorted(self.parts.glob("*.parquet")):
            job = jobs.get(part.stem)
            if job is None:
                raise SweepError(f"not a part of this sweep ({self.spec.source}): "
                                 "choose another --out", file=part)  # fmt: skip
            trials = self._read_part(part, job)
            self.done.add(job.id)
            self.trials.setdefault(job.cell, []).extend(trials)

    def _read_part(self, part: Path, job: Job) -> list[ev.Trial]:
        def damaged(why: str) -> SweepError:
            return SweepError(f"damaged ({why}): not the trials of a job of this sweep; "
                              "delete it to run that job again", file=part)  # fmt: skip

        try:
            table = self.pa.parquet.read_table(part)
        except (OSError, self.pa.ArrowException):
            raise damaged("not a Parquet file") from None
        if table.column_names != ["cell", *_TRIAL_FIELDS]:
            raise damaged(f"columns {', '.join(table.column_names)}")
        trials = []
        for r in table.to_pylist():
            if r.pop("cell") != job.cell:
                raise damaged("another cell's trials")
            for name, kind in _TRIAL_TYPES.items():
                if not isinstance(r[name], kind) or isinstance(r[name], bool):
                    raise damaged(f"{name} {_show(r[name])} is not {kind.__name__}")
            trials.append(ev.Trial(**r))
        if sorted(t.trial for t in trials) != sorted(job.trials) or any(
            (t.row, t.method) != (job.row, job.method) for t in trials
        ):
            raise damaged("not that job's trials")
        return trials

    @staticmethod
    def _write_atomic(path: Path, write: Callable[[Path], None]) -> None:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            write(tmp)
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()

    def add(self, job: Job, trials: list[ev.Trial]) -> None:
        """Keep a finished job: its part file first, then in memory."""
        cols = {name: [getattr(t, name) for t in trials] for name in _TRIAL_FIELDS}
        table = self.pa.table({"cell": [job.cell] * len(trials), **cols})
        self._write_atomic(
            self.parts / f"{job.id}.parquet", lambda p: self.pa.parquet.write_table(table, p)
        )
        self.done.add(job.id)
        self.trials.setdefault(job.cell, []).extend(trials)

    def cells(self) -> list[dict[str, Any]]:
        return cell_rows(self.spec, self.trials)

    def write_cells(self) -> list[dict[str, Any]]:
        """Rebuild ``cells.parquet`` and ``cells.csv`` from the finished jobs."""
        rows = self.cells()
        if not rows:
            return rows
        flat = [{k: json.dumps(v) if isinstance(v, list) else v for k, v in r.items()}
                for r in rows]  # fmt: skip
        table = self.pa.Table.from_pylist(flat)
        self._write_atomic(
            self.out / "cells.parquet", lambda p: self.pa.parquet.write_table(table, p)
        )
        self._write_atomic(self.out / "cells.csv", lambda p: self.pa.csv.write_csv(table, p))
        return rows


def read_cells(out: str | Path) -> list[dict[str, Any]]:
    """The cell table of a results directory."""
    pa = _arrow()
    path = Path(out) / "cells.parquet"
    if not path.exists():
        raise SweepError("no cells.parquet: no cell has finished", file=out)
    rows: list[dict[str, Any]] = pa.parquet.read_table(path).to_pylist()
    return rows


# --- running on Dask -----------------------------------------------------------------------


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C: what finished is in the store; ``done`` of ``total``
    cells."""

    def __init__(self, done: int, total: int) -> None:
        super().__init__(f"interrupted: {done} of {total} cells done")
        self.done = done
        self.total = total


#: How often, at most, the cell table is rewritten while a sweep runs (seconds).
CELLS_EVERY = 2.0


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise SweepError(INSTALL_HINT) from None
    return distributed


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the local cluster's processes start: a child inherits the
    disposition (and Python leaves an ignored SIGINT ignored), so Ctrl-C at a terminal,
    which reaches the whole process group, stops the sweep here instead of killing workers
    each with its own traceback. The sweep stops them as it ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _import_simulator() -> str:
    """What a worker runs first: the simulator's imports (numpy, scipy, pydantic, the
    planner), so that the first job does not pay them, and a worker without apf_mav says
    so at once."""
    import apf_mav.sim.sweep

    return apf_mav.sim.sweep.__name__


def _warm(dask_client: Any, where: str) -> None:
    try:
        dask_client.run(_import_simulator)
    except ImportError as exc:
        raise SweepError(f"a worker cannot import apf_mav ({exc}): install it on every worker",
                         path=where) from None  # fmt: skip


@contextlib.contextmanager
def client(scheduler: str | None, workers: int, dashboard: str | None = None) -> Iterator[Any]:
    """A Dask client: of the cluster at ``scheduler``, or of a local cluster of ``workers``
    single-threaded processes bound to 127.0.0.1 (dashboard at ``dashboard`` if given)."""
    dd = _distributed()
    if scheduler is not None:
        try:
            c = dd.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler: {exc}", path=scheduler) from None
        try:
            _warm(c, scheduler)
            yield c
        finally:
            c.close()
        return
    with _sigint_ignored():  # the workers inherit it: Ctrl-C is for this process to handle
        cluster = dd.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=dashboard,
            # Without a dashboard the scheduler still serves its small HTTP routes (health,
            # metrics), by default on 8787: on a free loopback port instead, so that two
            # sweeps (or another cluster) do not meet there.
            scheduler_kwargs=None if dashboard else {"dashboard_address": "127.0.0.1:0"},
            # Its workers log at ERROR, with a traceback, a heartbeat that meets the
            # scheduler closing at the end of a sweep; a sweep's real failures reach the
            # client as the tasks' exceptions (one line each), not through these logs.
            silence_logs=logging.CRITICAL,
        )
    try:
        c = dd.Client(cluster)
        try:
            _warm(c, "the local cluster")
            yield c
        finally:
            c.close()
    finally:
        cluster.close()


def run_sweep(
    spec: Spec,
    store: Store,
    dask_client: Any,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the jobs ``store`` has not finished on ``dask_client``'s cluster, keeping each
    as it finishes; returns the cell rows. A worker lost mid-job loses nothing: the
    scheduler runs its jobs again elsewhere.

    Raises
    ------
    SweepInterrupted
        on Ctrl-C: the queued jobs are cancelled; everything finished is kept (and the cell
        table written).
    """
    dd = _distributed()
    jobs = [j for j in spec.jobs() if j.id not in store.done]
    by_cell: dict[str, int] = {}
    for j in spec.jobs():
        by_cell[j.cell] = by_cell.get(j.cell, 0) + 1
    left = {cid: 0 for cid in by_cell}
    for j in jobs:
        left[j.cell] += 1
    total = len(by_cell)
    done = sum(1 for n in left.values() if n == 0)
    if progress is not None:
        progress(done, total)
    store.open()
    store.write_cells()
    futures = []
    last = time.monotonic()
    try:
        for job in jobs:
            futures.append(dask_client.submit(run_job, job, key=f"apf-sweep-{job.id}"))
        owner = {f.key: job for f, job in zip(futures, jobs, strict=True)}
        for fut in dd.as_completed(futures):
            job = owner[fut.key]
            store.add(job, fut.result())
            fut.release()
            left[job.cell] -= 1
            if left[job.cell] == 0:
                done += 1
                if progress is not None:
                    progress(done, total)
                if time.monotonic() - last >= CELLS_EVERY:
                    store.write_cells()
                    last = time.monotonic()
    except KeyboardInterrupt:
        with contextlib.suppress(Exception):
            dask_client.cancel(futures)
        store.write_cells()
        raise SweepInterrupted(done, total) from None
    except ApfMavError:
        with contextlib.suppress(Exception):
            dask_client.cancel(futures)
        store.write_cells()
        raise
    return store.write_cells()
