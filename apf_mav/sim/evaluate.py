"""Table 2, honestly: randomised scenarios for each of the paper's four rows.

Every method flies the *same* layouts (one seeded generator per row and trial). A trial is
a success when the simulator's outcome is ``reached`` (docs/design.md §4.9); collisions are
counted apart. Success rates come with Wilson 95 % confidence intervals.

The generators (distances in metres, angles in degrees, all uniform unless said):

``near``  — single drone, target near an obstacle (paper: 40 % → 100 %)
    start (0, 0, z0), z0 ∈ [0, 10]; target at horizontal range [35, 55], bearing [0, 360),
    altitude [15, 40]. One obstacle, a cone or a cylinder (even odds), placed *behind* the
    target (its axis on the far side, within ±50° of the line of flight), its surface
    ``gap`` ∈ [0.3, 3.3] from the target at the target's altitude; radius there [1.5, 4];
    the cylinder's top and the cone's apex 5–30 above the target.
``type1`` — single drone, one cylinder across the way (paper: 30 % → 95 %)
    start and target 30–50 apart at one altitude [5, 30], bearing [0, 360); a cylinder of
    radius [2, 4] and height 60 at 35–65 % of the way; in 70 % of the trials its axis is
    exactly on the line, which then runs along ±x or ±y so that it stays exact in floating
    point (``ALIGNED_TYPE1``: no other single-cylinder layout traps traditional APF, which
    slides round any offset, even one of rounding size), else ``offset`` ∈ (0, 1.3] off it.
``type2`` — single drone, two cylinders across the way (paper: 20 % → 90 %)
    the same flight; two cylinders of radius [2, 3.5] side by side across the line at
    35–65 % of the way, surfaces ``gap`` ∈ [0.2, 1.25] apart (traditional APF passes gaps
    of ~1 m and more), the gap's centre ``offset`` ∈ [0, 1.2] off the line.
``formation`` — Table 3's formation through six obstacles (paper: 50 % → 98 %)
    leader (0, 0, 0) → (72, 73, 40) + [−5, 5]³, the five followers of Table 3 on their
    slots; five cylinders (radius [2, 3.5], height [45, 60]) at 15–85 % of the way, each
    axis ``offset`` ∈ [−5, 5] off the diagonal, and one cone (radius [6, 10], height
    [50, 65]) beside the goal: its axis r_at + [0.4, 2] to either side of the goal across the
    line of flight (r_at its radius at the goal's altitude) and shifted ±5 % of the way along
    it, so the goal's clearance to it is 0.5–4.5 m (median 2.3 m over 200 layouts).
``sparse``, ``forest`` — Table 3's formation through a random forest of 20 or 100
    cylinders and cones standing on the ground (:mod:`apf_mav.sim.forest` documents the
    generator); no paper figures.

Layouts that fail validation (a start or target inside an obstacle) or put a final slot
within 0.5 m of an obstacle are drawn again from the same generator, so a trial's layout
depends only on (seed, row, trial).
"""

from __future__ import annotations

import ctypes
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from multiprocessing.connection import wait as wait_for
from multiprocessing.process import BaseProcess
from typing import Any

import numpy as np

from apf_mav.core.geometry import Obstacles, min_clearance
from apf_mav.errors import MissionError
from apf_mav.mission import Mission
from apf_mav.planner.config import FIX_NAMES, METHODS, OPT_IN_FIXES, Method
from apf_mav.sim.forest import FOREST_ROWS, CrowdedForestError, forest_layout
from apf_mav.sim.simulate import SimResult, simulate_batch

#: The paper's Table 2: (traditional, improved) success rates.
PAPER_TABLE2: dict[str, tuple[float, float]] = {
    "near": (0.40, 1.00),
    "type1": (0.30, 0.95),
    "type2": (0.20, 0.90),
    "formation": (0.50, 0.98),
}
ROW_TITLES: dict[str, str] = {
    "near": "Single drone, target near obstacle",
    "type1": "Single drone, Type 1 local minimum",
    "type2": "Single drone, Type 2 local minimum",
    "formation": "Drone formation with multiple obstacles",
    "sparse": f"Formation through a sparse forest ({FOREST_ROWS['sparse'].count} obstacles)",
    "forest": f"Formation through a forest ({FOREST_ROWS['forest'].count} obstacles)",
}
#: Every row, in the order of the table (a row's index seeds its layouts: new rows go last).
ROWS: tuple[str, ...] = (*PAPER_TABLE2, *FOREST_ROWS)

#: Table 3's followers: slot offsets from the leader (its initial positions).
TABLE3_OFFSETS: tuple[tuple[float, float, float], ...] = (
    (-3.0, 0.0, 1.5),
    (-3.0, 0.0, -1.5),
    (-6.0, 0.0, 3.0),
    (-6.0, 0.0, 0.0),
    (-6.0, 0.0, -3.0),
)

Generator = Callable[[np.random.Generator], dict[str, Any]]

#: Share of Type 1 trials with the cylinder's axis exactly on the line of flight.
ALIGNED_TYPE1 = 0.7


def _unit(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([math.cos(a), math.sin(a)])


def _single(
    name: str, start: np.ndarray, goal: np.ndarray, obstacles: list[dict[str, Any]]
) -> dict[str, Any]:
    return {
        "version": 1,
        "name": name,
        "ground": None,
        "goal": [float(v) for v in goal],
        "vehicles": [
            {"id": "uav", "role": "leader", "start": [float(v) for v in start], "system_id": 1}
        ],
        "obstacles": obstacles,
    }


def _cyl(center: np.ndarray, radius: float, height: float) -> dict[str, Any]:
    return {
        "type": "cylinder",
        "center": [float(center[0]), float(center[1])],
        "radius": float(radius),
        "height": float(height),
    }


def _cone(center: np.ndarray, radius: float, height: float) -> dict[str, Any]:
    return {
        "type": "cone",
        "center": [float(center[0]), float(center[1])],
        "radius": float(radius),
        "height": float(height),
    }


def gen_near(rng: np.random.Generator) -> dict[str, Any]:
    start = np.array([0.0, 0.0, rng.uniform(0, 10)])
    bearing = rng.uniform(0, 360)
    goal_xy = rng.uniform(35, 55) * _unit(bearing)
    goal = np.array([goal_xy[0], goal_xy[1], rng.uniform(15, 40)])
    gap = rng.uniform(0.3, 3.3)
    r_at = rng.uniform(1.5, 4.0)
    side = _unit(bearing + rng.uniform(-50, 50))
    center = goal_xy + (r_at + gap) * side
    above = rng.uniform(5, 30)
    if rng.random() < 0.5:
        obstacle = _cyl(center, r_at, goal[2] + above)
    else:
        height = goal[2] + above
        # radius at the goal's altitude is r_at: base radius r = r_at · h / (h − z).
        obstacle = _cone(center, r_at * height / above, height)
    return _single("near", start, goal, [obstacle])


def _line_flight(
    rng: np.random.Generator, axis: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Start, goal, unit direction, length; ``axis``: along ±x or ±y exactly."""
    z = rng.uniform(5, 30)
    bearing = rng.uniform(0, 360)
    length = rng.uniform(30, 50)
    u = _unit(bearing)
    if axis:
        u = np.array([(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][int(bearing // 90) % 4])
    start = np.array([0.0, 0.0, z])
    goal = np.array([length * u[0], length * u[1], z])
    return start, goal, u, length


def gen_type1(rng: np.random.Generator) -> dict[str, Any]:
    aligned = rng.random() < ALIGNED_TYPE1
    start, goal, u, length = _line_flight(rng, axis=aligned)
    normal = np.array([-u[1], u[0]])
    at = rng.uniform(0.35, 0.65) * length
    # A single cylinder traps traditional APF only when its axis is on the line of flight
    # (any offset, even 1 mm, lets the drone slide round): align it exactly in
    # ALIGNED_TYPE1 of the trials, as the paper's "aligned" scenario.
    offset = 0.0 if aligned else rng.uniform(0, 1.3) * rng.choice([-1.0, 1.0])
    center = at * u + offset * normal
    return _single("type1", start, goal, [_cyl(center, rng.uniform(2, 4), 60.0)])


def gen_type2(rng: np.random.Generator) -> dict[str, Any]:
    start, goal, u, length = _line_flight(rng)
    normal = np.array([-u[1], u[0]])
    at = rng.uniform(0.35, 0.65) * length
    gap = rng.uniform(0.2, 1.25)
    offset = rng.uniform(0, 1.2) * rng.choice([-1.0, 1.0])
    r1, r2 = rng.uniform(2, 3.5, size=2)
    mid = at * u + offset * normal
    c1 = mid + (0.5 * gap + r1) * normal
    c2 = mid - (0.5 * gap + r2) * normal
    return _single("type2", start, goal, [_cyl(c1, r1, 60.0), _cyl(c2, r2, 60.0)])


def gen_formation(rng: np.random.Generator) -> dict[str, Any]:
    goal = np.array([72.0, 73.0, 40.0]) + rng.uniform(-5, 5, size=3)
    u = goal[:2] / np.linalg.norm(goal[:2])
    normal = np.array([-u[1], u[0]])
    span = float(np.linalg.norm(goal[:2]))
    obstacles = []
    for frac in np.sort(rng.uniform(0.15, 0.85, size=5)):
        center = frac * span * u + rng.uniform(-5, 5) * normal
        obstacles.append(_cyl(center, rng.uniform(2, 3.5), rng.uniform(45, 60)))
    cone_h = rng.uniform(50, 65)
    cone_r = rng.uniform(6, 10)
    r_at_goal = cone_r * (cone_h - goal[2]) / cone_h
    side = normal * rng.choice([-1.0, 1.0])
    along = rng.uniform(-0.05, 0.05) * span
    center = goal[:2] + along * u + (r_at_goal + rng.uniform(0.4, 2.0)) * side
    obstacles.append(_cone(center, cone_r, cone_h))
    vehicles: list[dict[str, Any]] = [
        {"id": "leader", "role": "leader", "start": [0.0, 0.0, 0.0], "system_id": 1}
    ]
    for k, off in enumerate(TABLE3_OFFSETS, start=1):
        vehicles.append(
            {
                "id": f"f{k}",
                "role": "follower",
                "start": list(off),
                "slot": {"offset": list(off)},
                "system_id": k + 1,
            }
        )
    return {
        "version": 1,
        "name": "formation",
        "ground": None,
        "goal": [float(v) for v in goal],
        "vehicles": vehicles,
        "obstacles": obstacles,
    }


def _forest(row: str) -> Generator:
    spec = FOREST_ROWS[row]
    return lambda rng: forest_layout(rng, spec, row, TABLE3_OFFSETS)


GENERATORS: dict[str, Generator] = {
    "near": gen_near,
    "type1": gen_type1,
    "type2": gen_type2,
    "formation": gen_formation,
    **{row: _forest(row) for row in FOREST_ROWS},
}


#: Every drone's final position (goal + slot) keeps at least this clearance: a slot inside
#: or against an obstacle can never be reached by any method.
FINAL_CLEARANCE = 0.5


def layout(row: str, seed: int, trial: int, attempts: int = 100) -> Mission:
    """The mission of one trial: the same (row, seed, trial) always gives the same layout."""
    rng = np.random.default_rng([seed, ROWS.index(row), trial])
    last = ""
    for _ in range(attempts):
        try:
            mission = Mission.from_dict(GENERATORS[row](rng), source=f"<{row} trial {trial}>")
        except (MissionError, CrowdedForestError) as exc:  # a start or target inside an obstacle,
            last = str(exc)  # or a forest too crowded for its gaps: draw again
            continue
        obstacles = Obstacles.from_specs(mission.obstacles)
        if min_clearance(mission.final_positions, obstacles).min() >= FINAL_CLEARANCE:
            return mission
        last = "a final slot inside or against an obstacle"
    raise RuntimeError(f"{row}: no valid layout in {attempts} draws ({last})")


@dataclass(frozen=True)
class Trial:
    row: str
    trial: int
    method: str  # a method, or an ablation "robust-<fix>"
    outcome: str
    steps: int
    path_length: float  # the leader's
    min_clearance: float
    straight: float = math.nan  # the leader's straight line, start to goal


@dataclass
class Cell:
    """One (row, method) cell of the table."""

    trials: int = 0
    reached: int = 0
    collided: int = 0
    outcomes: dict[str, int] = field(default_factory=dict)
    path_lengths: list[float] = field(default_factory=list)
    path_ratios: list[float] = field(default_factory=list)  # leader path / straight line
    steps: dict[int, int] = field(default_factory=dict)  # trial -> steps, of the successes
    min_clearance: float = float("inf")  # over every run of the cell

    def add(self, t: Trial) -> None:
        self.trials += 1
        self.min_clearance = min(self.min_clearance, t.min_clearance)
        self.outcomes[t.outcome] = self.outcomes.get(t.outcome, 0) + 1
        if t.outcome == "reached":
            self.reached += 1
            self.path_lengths.append(t.path_length)
            self.path_ratios.append(t.path_length / t.straight)
            self.steps[t.trial] = t.steps
        if t.outcome == "collided":
            self.collided += 1

    @property
    def path_ratio(self) -> float:
        """Mean leader path over its straight line, over the successes."""
        return float(np.mean(self.path_ratios)) if self.path_ratios else float("nan")

    def steps_against(self, base: Cell) -> float:
        """Steps to formation-at-goal over ``base``'s on the layouts both reached (the sums'
        ratio); nan without a common success."""
        common = self.steps.keys() & base.steps.keys()
        if not common:
            return float("nan")
        return sum(self.steps[t] for t in common) / sum(base.steps[t] for t in common)

    @property
    def rate(self) -> float:
        return self.reached / self.trials if self.trials else float("nan")

    @property
    def interval(self) -> tuple[float, float]:
        return wilson(self.reached, self.trials)

    @property
    def mean_path(self) -> float:
        return float(np.mean(self.path_lengths)) if self.path_lengths else float("nan")


def wilson(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score 95 % interval for a binomial proportion."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


#: An ablation variant is written ``robust-<fix>``: robust with that one fix switched off.
#: ``robust+<fix>``: robust with an opt-in fix (:data:`OPT_IN_FIXES`) switched on.
ABLATIONS: tuple[str, ...] = (
    *(f"robust-{fix}" for fix in FIX_NAMES),
    *(f"robust+{fix}" for fix in OPT_IN_FIXES),
)


def ablation_name(label: str) -> str:
    """How a table names an ablation: the fix switched off, or ``+fix`` for one on."""
    return label.removeprefix("robust-").replace("robust+", "+")


def variant(label: str) -> tuple[Method, dict[str, Any]]:
    """The method and planner overrides of a column label (a method or an ablation)."""
    if label in METHODS:
        return label, {}
    if label.startswith("robust+") and label.removeprefix("robust+") in OPT_IN_FIXES:
        return "robust", {f"planner.{label.removeprefix('robust+')}": True}
    base, _, fix = label.partition("-")
    if base != "robust" or fix not in FIX_NAMES:
        raise ValueError(f"unknown method or ablation {label!r}")
    return "robust", {f"planner.{fix}": False}


def run_chunk(row: str, seed: int, trials: list[int], method: str) -> list[Trial]:
    """Simulate some trials of one row with one method or ablation (in lockstep); picklable
    for workers."""
    base, overrides = variant(method)
    missions = [layout(row, seed, t) for t in trials]
    if overrides:
        missions = [m.with_overrides(overrides) for m in missions]
    results: list[SimResult] = simulate_batch(missions, base)
    return [
        Trial(
            row=row,
            trial=t,
            method=method,
            outcome=r.outcome,
            steps=r.steps,
            path_length=float(r.path_lengths[r.leader]),
            min_clearance=r.min_obstacle_clearance,
            straight=float(np.linalg.norm(m.goal_array - m.starts[m.leader_index])),
        )
        for t, r, m in zip(trials, results, missions, strict=True)
    ]


def chunks(n: int, size: int) -> Iterable[list[int]]:
    for start in range(0, n, size):
        yield list(range(start, min(n, start + size)))


#: A job: one chunk of one row with one method, the arguments of :func:`run_chunk`.
Job = tuple[str, int, list[int], str]

#: The rows whose chunks take longest (six drones): about five times a single-drone chunk
#: for ``formation``'s six obstacles, ten to twenty in a forest.
LONG_ROWS = frozenset({"formation", *FOREST_ROWS})


def schedule(jobs: Iterable[Job]) -> list[Job]:
    """The order the jobs are queued in: a short one, a long one, a short one, … then the
    rest, so that the long ones start early (the workers finish together) and a short one
    finishes within the first second (the progress bar moves from the start)."""
    jobs = list(jobs)  # walked twice
    long = [j for j in jobs if j[0] in LONG_ROWS]
    short = [j for j in jobs if j[0] not in LONG_ROWS]
    paired = [j for pair in zip(short, long, strict=False) for j in pair]
    k = min(len(short), len(long))
    return paired + short[k:] + long[k:]


class EvaluationInterrupted(KeyboardInterrupt):
    """An evaluation stopped by Ctrl-C (or whatever the caller turned into a
    ``KeyboardInterrupt``): the runs that finished, as :func:`evaluate` would return them.

    A ``KeyboardInterrupt``, so a caller that does not look at the partial results stops as
    before.

    Attributes
    ----------
    cells : the table cells of the runs that finished
    trials : those runs
    done, total : how many runs finished, of how many asked for
    """

    def __init__(
        self, cells: dict[tuple[str, str], Cell], trials: list[Trial], done: int, total: int
    ) -> None:
        super().__init__(f"interrupted: {done} of {total} runs done")
        self.cells = cells
        self.trials = trials
        self.done = done
        self.total = total


#: The signals that stop an evaluation; a worker leaves them to its parent.
_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}

#: prctl(2) option: the signal a process gets when its parent dies (Linux).
_PR_SET_PDEATHSIG = 1


def _worker_signals(parent: int) -> None:
    """A worker's initializer. Ctrl-C at a terminal reaches the whole process group: a
    worker ignores it (its parent stops the evaluation and terminates the workers, without a
    traceback from each); SIGTERM kills it at once, whatever handler it inherited; and on
    Linux it gets SIGTERM when its parent dies, however that happens (even SIGKILL)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    # Only a worker the evaluation forked itself (not one of a fork server's children).
    if sys.platform == "linux" and os.getppid() == parent:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent:  # the parent died in between: go with it
            os._exit(0)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)


@contextmanager
def _stop_signals_blocked() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back from this thread while it starts workers: a child
    inherits the mask, so neither arrives in a worker before its initializer has set them
    (each is delivered here once unblocked)."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


#: How long stopped workers get to exit on SIGTERM before they are killed.
STOP_GRACE = 1.0


def _running(workers: list[BaseProcess], timeout: float) -> list[BaseProcess]:
    """The ``workers`` still running after waiting up to ``timeout`` seconds for them to
    exit. A worker's sentinel is ready once it has exited, whoever reaps it (the pool's
    own thread does too, so ``join`` and ``is_alive`` here would race with it)."""
    deadline = time.monotonic() + timeout
    left = list(workers)
    while left:
        ready = wait_for([p.sentinel for p in left], timeout=max(0.0, deadline - time.monotonic()))
        left = [p for p in left if p.sentinel not in ready]
        if time.monotonic() >= deadline:
            break
    return left


def _stop(pool: ProcessPoolExecutor) -> None:
    """Stop ``pool`` now: terminate the workers (not wait for their jobs), drop the queued
    jobs; a worker not gone within :data:`STOP_GRACE` is killed."""
    # The pool's workers and its manager thread are private (there since Python 3.2 and
    # 3.9); shutdown() forgets both, so take them first.
    workers: list[BaseProcess] = list((pool._processes or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    left = workers
    try:
        for p in workers:
            p.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        left = _running(workers, STOP_GRACE)
    finally:  # also when a second Ctrl-C cuts the wait short
        for p in _running(left, 0.0):
            p.kill()
    # The manager thread reaps the workers and fails the dropped jobs' futures: once it is
    # done, nothing of the pool is left (bounded: the workers are gone).
    if isinstance(manager, threading.Thread):
        manager.join(STOP_GRACE)


def _in_workers(jobs: list[Job], workers: int, collect: Callable[[list[Trial]], None]) -> None:
    """Run ``jobs`` in ``workers`` processes, collecting each chunk as it finishes; on any
    exception (Ctrl-C included) the pool is stopped at once and the exception goes on."""
    pool = ProcessPoolExecutor(
        max_workers=workers, initializer=_worker_signals, initargs=(os.getpid(),)
    )
    try:
        with _stop_signals_blocked():  # the workers start with the first submit
            futures = [pool.submit(run_chunk, *job) for job in jobs]
        for fut in as_completed(futures):
            collect(fut.result())
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown()


def _tabulate(trials: list[Trial]) -> dict[tuple[str, str], Cell]:
    cells: dict[tuple[str, str], Cell] = {}
    for t in trials:
        cells.setdefault((t.row, t.method), Cell()).add(t)
    return cells


def evaluate(
    trials: int = 200,
    seed: int = 0,
    workers: int = 1,
    rows: Iterable[str] = ROWS,
    methods: Iterable[str] = METHODS,
    chunk: int = 50,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[dict[tuple[str, str], Cell], list[Trial]]:
    """Run every (row, method) on the same layouts; returns the table cells and all trials.

    ``methods`` may also hold ablations (:data:`ABLATIONS`; ``robust+<fix>`` turns an opt-in
    fix on): ``robust-<fix>`` is robust with
    that fix off, which shows what each fix buys. ``progress(done, total)`` is called as
    each chunk of runs finishes.

    Raises
    ------
    EvaluationInterrupted
        on a ``KeyboardInterrupt`` (Ctrl-C) while running: queued chunks are dropped,
        workers terminated, and the runs that finished come with the exception.
    """
    rows, methods = list(dict.fromkeys(rows)), list(dict.fromkeys(methods))
    for row in rows:
        if row not in GENERATORS:
            raise ValueError(f"unknown row {row!r}")
    for m in methods:
        variant(m)  # fail early on a bad label
    jobs = schedule(
        (row, seed, part, method)
        for row in rows
        for method in methods
        for part in chunks(trials, chunk)
    )
    done: list[Trial] = []
    total = sum(len(j[2]) for j in jobs)
    workers = min(workers, len(jobs))  # a worker without a job would only start and stop

    def collect(result: list[Trial]) -> None:
        done.extend(result)
        if progress is not None:
            progress(len(done), total)

    def ordered() -> list[Trial]:
        return sorted(done, key=lambda t: (ROWS.index(t.row), t.trial, methods.index(t.method)))

    try:
        if workers <= 1:
            for job in jobs:
                collect(run_chunk(*job))
        else:
            _in_workers(jobs, workers, collect)
    except KeyboardInterrupt as exc:
        runs = ordered()
        raise EvaluationInterrupted(_tabulate(runs), runs, len(runs), total) from exc
    # Cells from the runs in a fixed order, not in the order chunks finished: a mean path
    # length is then the same to the last bit from one evaluation to the next.
    runs = ordered()
    return _tabulate(runs), runs
