"""Planner speed: one ``Planner.step`` for 6×6, 100×1000, 1000×1000 and 1000×10000
(drones × obstacles) and the full paper-formation simulation, each against a straightforward
per-drone Python-loop implementation of the same forces, run in the same process; and the
simulator's time per step at scale against the planner step alone on the same positions;
first, the compiled kernels' cold compile and cached load (apf_mav.core.jit).

    python benchmarks/bench_planner.py [--quick]

Targets: 6 × 6 ≤ 100 µs and at most half the loop's (a speed-up ≥ 2×), 100 × 1000 ≤ 3 ms
per step, the paper formation ≤ 0.2 s and at most half the loop's, and ``simulate`` per step
at 100 × 1000 ≤ 1.5 × the planner step inside it.
The loop baseline computes only the paper's forces (attraction, improved repulsion,
inter-drone repulsion) with no detector, escape or fix, so the ratio understates the work
the vectorised step does. The 6 × 6 floor is what a step costs before any maths: taking
the FleetState and returning the Commands and the next PlannerState (:func:`step_floor`).

A mission has at most 254 vehicles (MAVLink system ids), so the simulator at 1000 drones
is ``simulate_batch`` of ten 100-drone missions, each on its own field of 1000 obstacles:
10 000 obstacles in all, each drone seeing its mission's 1000.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from apf_mav.core.geometry import FloatArray, Obstacles, min_clearance
from apf_mav.core.jit import KERNEL_MODULES
from apf_mav.mission import Mission
from apf_mav.planner import Commands, FleetState, Planner
from apf_mav.planner.config import PlannerConfig
from apf_mav.sim.simulate import simulate, simulate_batch

ROOT = Path(__file__).resolve().parent.parent


def loop_step(
    cfg: PlannerConfig, obs: Obstacles, X: FloatArray, T: FloatArray
) -> list[tuple[float, float, float]]:
    """The paper's F_all per drone with plain Python loops: the baseline."""
    out = []
    k, r0, R = cfg.k_obs, cfg.rho_0, cfg.reach_exponent
    centers = obs.center.tolist()
    radii = obs.radius.tolist()
    heights = obs.height.tolist()
    cones = obs.is_cone.tolist()
    pts = X.tolist()
    tgt = T.tolist()
    for i, (x, y, z) in enumerate(pts):
        gx, gy, gz = x - tgt[i][0], y - tgt[i][1], z - tgt[i][2]
        rg = math.sqrt(gx * gx + gy * gy + gz * gz)
        fx, fy, fz = -cfg.k_att * gx, -cfg.k_att * gy, -cfg.k_att * gz
        rgs = max(rg, 1e-9)
        for (cx, cy), r, h, cone in zip(centers, radii, heights, cones, strict=True):
            if z > h:
                continue
            dx, dy = x - cx, y - cy
            rxy = math.hypot(dx, dy)
            reff = r * (h - z) / h if cone else r
            rho = rxy - reff
            if rho > r0:
                continue
            rho = max(rho, 1e-6)
            inv = 1.0 / max(rxy, 1e-12)
            gradz = r / h if cone else 0.0
            a = 1.0 / rho - 1.0 / r0
            f1 = k * a * rgs**R / (rho * rho)
            f2 = 0.5 * R * k * a * a * rgs ** (R - 1.0) / rgs
            fx += f1 * dx * inv - f2 * gx
            fy += f1 * dy * inv - f2 * gy
            fz += f1 * gradz - f2 * gz
        for kk, (ox, oy, oz) in enumerate(pts):
            if kk == i:
                continue
            dx, dy, dz = x - ox, y - oy, z - oz
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if 0 < d <= cfg.rho_rep0:
                c = cfg.k_rep * (1.0 / d - 1.0 / cfg.rho_rep0) / (d * d * d)
                fx, fy, fz = fx + c * dx, fy + c * dy, fz + c * dz
        out.append((fx, fy, fz))
    return out


def field(n: int, m: int, seed: int = 7) -> tuple[Obstacles, FloatArray, FloatArray]:
    """m obstacles on a square sized for ~1 obstacle per 100 m², n drones among them."""
    rng = np.random.default_rng(seed)
    side = math.sqrt(m * 100.0)
    obs = Obstacles.from_arrays(
        rng.uniform(0, side, (m, 2)),
        rng.uniform(1.0, 3.0, m),
        rng.uniform(20.0, 60.0, m),
        rng.random(m) < 0.3,
    )
    X = np.column_stack((rng.uniform(0, side, (n, 2)), rng.uniform(5, 40, n)))
    # Drones fly outside the obstacles: redraw any within 0.5 m of one.
    while True:
        bad = min_clearance(X, obs) < 0.5
        if not bad.any():
            break
        X[bad] = np.column_stack(
            (rng.uniform(0, side, (int(bad.sum()), 2)), rng.uniform(5, 40, int(bad.sum())))
        )
    T = X + rng.uniform(-50, 50, (n, 3))
    return obs, X, T


def field_mission(n: int, m: int, seed: int = 7, travel: float = 60.0) -> Mission:
    """A leader and n − 1 followers among the m obstacles of :func:`field`, each follower
    starting on its slot (its offset from the leader's start), the goal ``travel`` metres
    on along x: the simulator's workload at scale."""
    obs, X, _ = field(n, m, seed)
    goal = X[0] + np.array([travel, 0.0, 0.0])
    while min_clearance(goal[None], obs)[0] < 1.0:
        goal[0] += 1.0
    vehicles: list[dict[str, object]] = [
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
    return Mission.from_dict(
        {
            "version": 1,
            "name": f"field-{n}x{m}-{seed}",
            "ground": None,
            "goal": goal.tolist(),
            "vehicles": vehicles,
            "obstacles": obstacles,
        },
        source=f"<field {n} x {m}>",
    )


def timed(fn: Callable[[], object], repeat: int, budget: float = 2.0, rounds: int = 3) -> float:
    """Best-of-``rounds`` mean seconds per call of ``fn`` (repeat calls per round, capped by
    budget), after one warm-up call when there are several rounds."""
    if rounds > 1:
        fn()
    best = math.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        count = 0
        while count < repeat and (count == 0 or time.perf_counter() - t0 < budget):
            fn()
            count += 1
        best = min(best, (time.perf_counter() - t0) / count)
    return best


def bench_step(
    n: int, m: int, method: str, repeat: int, loop_rounds: int = 3
) -> tuple[float, float]:
    obs, X, T = field(n, m)
    cfg = PlannerConfig.model_validate({"method": method})
    # Every drone is a leader of its own: explicit targets, the same work per drone.
    planner = Planner(cfg, obs, T[0], np.zeros((n, 3)), 0)
    state = planner.initial_state()
    fleet = FleetState(X, targets=T)
    vec = timed(lambda: planner.step(fleet, state), repeat)
    loop = timed(
        lambda: loop_step(cfg, obs, X, T), max(1, repeat // 50), budget=3.0, rounds=loop_rounds
    )
    return vec, loop


def bench_simulate(missions: list[Mission], steps: int) -> tuple[float, float, float, int, str]:
    """``simulate_batch`` seconds per step (its set-up and outcome bookkeeping included),
    the planner step alone on the same positions from the same state, the planner's set-up
    (part of the first), the steps simulated and the outcomes."""
    results = simulate_batch(missions, max_steps=steps)
    taken = max(r.steps for r in results) + 1  # the planner steps simulate ran
    sim = timed(lambda: simulate_batch(missions, max_steps=steps), 1, budget=5.0) / taken

    def build() -> Planner:
        return Planner.from_mission(missions[0]) if len(missions) == 1 else Planner.batch(missions)

    setup = timed(build, 1, budget=5.0)
    planner = build()
    # Every mission's positions at every step (a finished one holds its last).
    frames = np.concatenate(
        [
            np.concatenate((r.positions, np.repeat(r.positions[-1:], taken - len(r.positions), 0)))
            for r in results
        ],
        axis=1,
    )

    def run() -> None:
        state = planner.initial_state()
        for x in frames:
            _, state = planner.step(FleetState(x), state)

    plan = timed(run, 1, budget=5.0) / taken
    outcomes = sorted({r.outcome for r in results})
    return sim, plan, setup, taken - 1, "/".join(outcomes)


def bench_flight_steps(mission: Mission, method: str) -> tuple[float, float, int]:
    """Mean step time over a whole simulated flight (the planner's real workload: its state,
    escapes and fixes as they happen), and the loop baseline on the same positions."""
    result = simulate(mission, method)  # type: ignore[arg-type]
    planner = Planner.from_mission(mission, method)  # type: ignore[arg-type]
    positions = [np.array(x) for x in result.positions]

    def run() -> None:
        state = planner.initial_state()
        for x in positions:
            _, state = planner.step(FleetState(x), state)

    per_step = timed(run, 3, budget=5.0) / len(positions)
    targets = [planner.targets_for(x) for x in positions]

    def loop() -> None:
        for x, t in zip(positions, targets, strict=True):
            loop_step(planner.config, planner.obstacles, x, t)

    return per_step, timed(loop, 1, budget=5.0) / len(positions), len(positions)


def step_floor(planner: Planner, calls: int = 1000) -> float:
    """Seconds per step of what every :meth:`Planner.step` does besides its maths: take a
    FleetState, make the successor state with its own copies of the four arrays it keeps,
    and return the Commands (with its own copy of the escapes). No step, however it is
    compiled, costs less behind this API."""
    n = planner.n
    state = planner.initial_state()
    x, v, kinds = np.zeros((n, 3)), np.zeros(n), np.zeros(n, dtype=np.intp)

    def run() -> None:
        for _ in range(calls):
            fleet = FleetState(x)
            new = state.successor()
            new.step = state.step + 1
            new.potential, new.positions = v.copy(), fleet.positions.copy()
            new.goal_distance, new.targets = v.copy(), x.copy()
            Commands(
                direction=x, step_length=v, force=x, potential=v, targets=x, goal_distance=v,
                escape=kinds.copy(),
            )  # fmt: skip
            new._owned.clear()

    return timed(run, 3) / calls


def import_seconds(env: dict[str, str]) -> float:
    """Seconds a fresh interpreter takes to import :data:`KERNEL_MODULES` (numpy, scipy and
    numba already imported, so only the kernels' compile or cache load is counted)."""
    code = (
        "import time, numpy, scipy.sparse.csgraph, scipy.spatial, numba, apf_mav.core.jit\n"
        "t = time.perf_counter()\n"
        + "".join(f"import {m}\n" for m in KERNEL_MODULES)
        + "print(time.perf_counter() - t)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env={**os.environ, **env}, check=True,
        capture_output=True, text=True,
    )  # fmt: skip
    return float(out.stdout.strip())


def bench_compile() -> None:
    """The kernels' cold compile (an empty cache, as in a fresh clone: CI pays it once),
    their load from the cache, and the same imports with numba's JIT off (the baseline)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        cold = import_seconds(env)
        warm = min(import_seconds(env) for _ in range(3))
    bare = min(import_seconds({"NUMBA_DISABLE_JIT": "1"}) for _ in range(3))
    print(
        f"kernels ({', '.join(KERNEL_MODULES)}): cold compile {cold:.2f} s, "
        f"from the cache {warm * 1e3:.0f} ms, JIT off {bare * 1e3:.0f} ms\n"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args()
    reps = 200 if args.quick else 2000
    bench_compile()
    print(f"{'case':34s} {'vectorised':>12s} {'python loop':>12s} {'speed-up':>9s}  target")
    mission = Mission.from_yaml(ROOT / "missions" / "paper_formation.yaml")
    for method in ("paper", "robust"):
        vec, loop, steps = bench_flight_steps(mission, method)
        print(
            f"step    6 ×     6 {method:10s}      {vec * 1e6:9.0f} µs {loop * 1e6:9.0f} µs "
            f"{loop / vec:8.1f}×  ≤ 100 µs{' ok' if vec <= 100e-6 else ' MISSED'}, "
            f"≥ 2×{' ok' if loop >= 2 * vec else ' MISSED'}"
            f"  (mean over the {steps} steps of the paper formation)"
        )
    floor = step_floor(Planner.from_mission(mission))
    print(
        f"step    6 ×     6 floor           {floor * 1e6:9.0f} µs"
        "                          (the step's FleetState, Commands and next state alone)"
    )
    for n, m, target in ((6, 6, None), (100, 1000, 3e-3), (1000, 1000, None), (1000, 10000, None)):
        for method in ("paper", "robust"):
            big = n * m >= 10**7
            vec, loop = bench_step(
                n, m, method, reps if n < 1000 else max(5, reps // 100), 1 if big else 3
            )
            goal = f"≤ {target * 1e6:.0f} µs" if target else ("≥ 2×" if n == 6 else "")
            ok = "" if target is None else (" ok" if vec <= target else " MISSED")
            if n == 6:
                ok = " ok" if loop >= 2 * vec else " MISSED"
            print(
                f"step {n:4d} × {m:5d} {method:10s}      {vec * 1e6:9.0f} µs {loop * 1e6:9.0f} µs "
                f"{loop / vec:8.1f}×  {goal}{ok}" + ("  (random field, one step)" if n == 6 else "")
            )
    for method in ("paper", "robust"):
        result = simulate(mission, method)  # type: ignore[arg-type]
        sim = timed(lambda m=method: simulate(mission, m), 1 if args.quick else 5, budget=5.0)  # type: ignore[misc]
        planner = Planner.from_mission(mission, method)  # type: ignore[arg-type]
        X = np.array(result.positions)
        T = np.array([planner.targets_for(x) for x in X])

        def loop_sim(X: FloatArray = X, T: FloatArray = T, p: Planner = planner) -> None:
            for x, t in zip(X, T, strict=True):
                loop_step(p.config, p.obstacles, x, t)

        loop = timed(loop_sim, 1, budget=5.0)
        print(
            f"paper formation, {method:6s} ({result.steps} steps, {result.outcome}) "
            f"{sim * 1e3:7.0f} ms {loop * 1e3:9.0f} ms {loop / sim:8.1f}×  ≤ 200 ms"
            f"{' ok' if sim <= 0.2 else ' MISSED'}, ≥ 2×{' ok' if loop >= 2 * sim else ' MISSED'}"
        )
    print(f"\n{'case':34s} {'simulate':>12s} {'planner':>12s} {'ratio':>9s}  target")
    sim, plan, setup, steps, outcome = bench_simulate(
        [field_mission(100, 1000)], 150 if args.quick else 400
    )
    print(
        f"simulate 100 × 1000 per step        {sim * 1e6:9.0f} µs {plan * 1e6:9.0f} µs "
        f"{sim / plan:8.2f}×  ≤ 1.5×{' ok' if sim <= 1.5 * plan else ' MISSED'}"
        f"  ({steps} steps, {outcome}; 1 leader + 99 followers, robust; "
        f"set-up {setup * 1e3:.0f} ms in all)"
    )
    tiles = [field_mission(100, 1000, seed=7 + k) for k in range(10)]
    sim, plan, setup, steps, outcome = bench_simulate(tiles, 40 if args.quick else 100)
    print(
        f"simulate 1000 × 10000 per step      {sim * 1e6:9.0f} µs {plan * 1e6:9.0f} µs "
        f"{sim / plan:8.2f}×  "
        f"  ({steps} steps, {outcome}; simulate_batch of 10 × (100 × 1000); "
        f"set-up {setup * 1e3:.0f} ms in all)"
    )


if __name__ == "__main__":
    main()
