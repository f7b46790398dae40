"""``apf-mav sweep`` on the local Dask cluster against ``evaluate --workers 2`` for the same
cells, and the sweep's scaling from one worker to two.

The cells: the rows near, type1 and type2 × traditional and robust at the default planner
(a one-value grid), ``--trials`` each, in evaluate's chunks of 50. Timed in this one
process, in turn (never two at once):

* baseline: :func:`apf_mav.sim.evaluate.evaluate` with 2 worker processes;
* sweep: :func:`apf_mav.sim.sweep.run_sweep` on a 2-worker local cluster, results written
  as Parquet parts: from the first submit to the last cell (the cluster already up), and
  with the cluster's start and stop;
* the same sweep on a 1-worker local cluster;

each --repeat times in turn, the best of each kept (the machine may be shared),
and prints cells per second, the sweep's overhead over the baseline (target ≤ 10 %) and the
speed-up from 1 to 2 workers (at most 2 on a 2-core machine).

    .venv/bin/python benchmarks/bench_sweep.py [--trials 200] [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from apf_mav.sim import evaluate as ev
from apf_mav.sim import sweep as sw

ROWS = ["near", "type1", "type2"]
METHODS = ["traditional", "robust"]


def spec_text(trials: int) -> str:
    return (
        f"rows: [{', '.join(ROWS)}]\ntrials: {trials}\nmethods: [{', '.join(METHODS)}]\n"
        "grid:\n  planner.k_obs: [10.0]\n"
    )


def timed_sweep(spec: sw.Spec, workers: int, out: Path) -> tuple[float, float, float, int]:
    """(seconds running, seconds with the cluster's start and stop, CPU seconds of this
    process while running, cells)."""
    started = time.perf_counter()
    with sw.client(None, workers) as c:
        c.wait_for_workers(workers)
        store = sw.Store(out, spec, resume=False)
        t0, cpu = time.perf_counter(), time.process_time()
        rows = sw.run_sweep(spec, store, c)
        running, cpu = time.perf_counter() - t0, time.process_time() - cpu
    return running, time.perf_counter() - started, cpu, len(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=3, help="best of (default 3)")
    args = parser.parse_args()
    cells = len(ROWS) * len(METHODS)
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(spec_text(args.trials))
        spec = sw.load_spec(path)

        # In turn, --repeat times, the best of each: the machine may be shared.
        base = two = two_all = one = cpu = float("inf")
        for k in range(args.repeat):
            t0 = time.perf_counter()
            table, _ = ev.evaluate(trials=args.trials, workers=2, rows=ROWS, methods=METHODS)
            base = min(base, time.perf_counter() - t0)
            t2, t2_all, c2, n2 = timed_sweep(spec, 2, Path(tmp) / f"w2-{k}")
            two, two_all, cpu = min(two, t2), min(two_all, t2_all), min(cpu, c2)
            t1, _, _, n1 = timed_sweep(spec, 1, Path(tmp) / f"w1-{k}")
            one = min(one, t1)
            assert n1 == n2 == cells == len(table)
        rows = sw.read_cells(Path(tmp) / "w2-0")
        for r in rows:  # the same numbers as evaluate's
            c = table[(r["row"], r["method"])]
            assert (r["successes"], r["min_clearance"]) == (c.reached, c.min_clearance)

    runs = cells * args.trials
    print(f"{cells} cells × {args.trials} trials ({runs} runs), chunks of {sw.CHUNK}")
    print(f"evaluate --workers 2         {base:7.2f} s  {cells / base:6.3f} cells/s")
    print(f"sweep, local cluster, 2 w.   {two:7.2f} s  {cells / two:6.3f} cells/s "
          f"({two_all:.2f} s with the cluster's start and stop)")  # fmt: skip
    print(f"  the sweep's own process: {cpu:.2f} CPU s (scheduler, client, Parquet parts)")
    print(f"sweep, local cluster, 1 w.   {one:7.2f} s  {cells / one:6.3f} cells/s")
    print(f"sweep overhead vs evaluate --workers 2: {100 * (two / base - 1):+.1f} % "
          f"(with start/stop: {100 * (two_all / base - 1):+.1f} %; target ≤ 10 %)")  # fmt: skip
    print(f"scaling 1 → 2 workers: {one / two:.2f}×")


if __name__ == "__main__":
    main()
