"""``apf-mav sweep``: a parameter sweep (planner gains, generator parameters) × rows ×
methods × trials on Dask, a local cluster by default or the one at ``--scheduler``.

Every argument and the whole spec are checked before any work. The results go to ``--out``
as jobs finish (:class:`~apf_mav.sim.sweep.Store`); ``--resume`` goes on with a sweep
stopped by Ctrl-C (or anything else), skipping what finished. Ctrl-C (or SIGTERM) stops
within a second or two, keeping everything finished, with exit code 130 (143); a second
one exits at once. ``--plot`` draws, per row and method, the success rate over the swept
keys, marking the default configuration and the best cell.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import signal
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn
from rich.table import Table

from apf_mav.cli.common import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    check_directory,
    check_image,
    console,
    escape,
    positive_int,
)
from apf_mav.errors import UsageError
from apf_mav.sim import evaluate as ev
from apf_mav.sim import sweep as sw

__all__ = ["add_parser", "plot", "run", "top_table"]


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="parameter sweeps on Dask: success rates over a grid of planner gains",
        description="Run a sweep spec (rows, trials, methods, a grid or random sample of "
        "planner.* and forest.* keys) on Dask: a local cluster on 127.0.0.1 by default, or "
        "the one at --scheduler. One row per cell in --out as jobs finish; --resume skips "
        "what finished. Needs the cluster extra: pip install 'apf_mav[cluster]'.",
    )
    p.add_argument("spec", metavar="SPEC.yaml", help="the sweep spec")
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="an existing Dask scheduler (tcp://HOST:8786); default: a local cluster",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        help="the local cluster's worker processes (default: cores)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="the results directory (default: SPEC's name + '-results', here)",
    )
    p.add_argument(
        "--resume", action="store_true", help="go on with the sweep in --out: skip what finished"
    )
    p.add_argument(
        "--plot",
        metavar="FILE",
        help="draw the success rate over the swept keys (one or two), per row and method",
    )
    p.add_argument(
        "--top", type=positive_int, default=5, help="configurations listed per method (5)"
    )
    p.add_argument(
        "--dashboard",
        nargs="?",
        const="127.0.0.1:8787",
        metavar="ADDR",
        help="the local cluster's Dask dashboard (off unless asked; default 127.0.0.1:8787)",
    )
    p.set_defaults(handler=run)


# --- Ctrl-C and SIGTERM ------------------------------------------------------------------


class _Stop:
    """The first SIGINT/SIGTERM raises ``KeyboardInterrupt`` (the sweep stops, what
    finished is kept); a second one exits at once."""

    def __init__(self, out: Console) -> None:
        self.out = out
        self.signum: int | None = None

    @property
    def code(self) -> int:
        return EXIT_TERMINATED if self.signum == signal.SIGTERM else EXIT_INTERRUPTED

    def _first(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._second)
        raise KeyboardInterrupt

    def _second(self, signum: int, frame: FrameType | None) -> None:
        try:
            self.out.show_cursor(True)
            self.out.file.flush()
        except Exception:  # in the middle of a write: leave it
            pass
        os._exit(EXIT_TERMINATED if signum == signal.SIGTERM else EXIT_INTERRUPTED)

    @contextmanager
    def installed(self) -> Iterator[None]:
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s in old:
            signal.signal(s, self._first)
        try:
            yield
        finally:
            for s, handler in old.items():
                signal.signal(s, handler if handler is not None else signal.SIG_DFL)


# --- the verb ----------------------------------------------------------------------------


def run(args: argparse.Namespace, out: Console) -> int:
    if args.plot:
        check_image(args.plot, "--plot")
    if args.scheduler and args.workers:
        raise UsageError("--workers sizes the local cluster: not with --scheduler")
    if args.scheduler and args.dashboard:
        raise UsageError("--dashboard is the local cluster's: a --scheduler has its own")
    if args.dashboard and importlib.util.find_spec("bokeh") is None:
        raise UsageError("--dashboard needs bokeh: pip install 'bokeh>=3.1'")
    spec = sw.load_spec(args.spec)
    if args.plot and len(spec.keys) > 2:
        raise UsageError(f"--plot draws one or two swept keys (the spec sweeps {len(spec.keys)})")
    out_dir = args.out or f"{Path(args.spec).stem}-results"
    check_directory(out_dir, "--out")
    store = sw.Store(out_dir, spec, resume=args.resume)
    total = sum(1 for _ in spec.cells())
    stop = _Stop(out)
    with stop.installed():
        try:
            rows = _run(args, out, spec, store, total)
        except sw.SweepInterrupted as exc:
            console(stderr=True).print(
                f"[yellow]interrupted:[/] {exc.done} of {exc.total} cells done, kept in "
                f"{escape(out_dir)} (--resume goes on)"
            )
            return stop.code
        except KeyboardInterrupt:  # while the cluster started or stopped
            console(stderr=True).print("[yellow]interrupted[/]")
            return stop.code
    out.print(f"{len(rows)} cells in {escape(out_dir)}/cells.parquet and cells.csv")
    out.print(top_table(spec, rows, args.top))
    if args.plot:
        plot(spec, rows, args.plot)
        out.print(f"plot written to {escape(args.plot)}")
    return EXIT_OK


def _run(
    args: argparse.Namespace, out: Console, spec: sw.Spec, store: sw.Store, total: int
) -> list[dict[str, Any]]:
    if not [j for j in spec.jobs() if j.id not in store.done]:
        return store.write_cells()  # nothing left: no cluster needed
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=out,
        transient=True,
    ) as progress:
        task = progress.add_task("cells", total=total)
        with sw.client(args.scheduler, args.workers or os.cpu_count() or 1, args.dashboard) as c:
            if args.dashboard:
                out.print(f"dashboard: {escape(c.dashboard_link)}")
            return sw.run_sweep(
                spec, store, c, progress=lambda done, _: progress.update(task, completed=done)
            )


# --- what people look at -----------------------------------------------------------------


def _label(params: dict[str, Any]) -> str:
    return ", ".join(f"{k.split('.', 1)[1]}={_show(v)}" for k, v in params.items())


def _hashable(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def _show(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _ranked(spec: sw.Spec, rows: Sequence[dict[str, Any]], method: str
            ) -> list[tuple[str, int, int, dict[str, dict[str, Any]]]]:  # fmt: skip
    """(params json, successes, trials, {row: cell}) per configuration with every row
    finished, best pooled success rate first (ties: the lower bound, then spec order)."""
    groups: dict[str, dict[str, dict[str, Any]]] = {}
    for r in rows:
        if r["method"] == method:
            groups.setdefault(r["params"], {})[r["row"]] = r
    ranked = []
    for params, cells in groups.items():
        if len(cells) == len(spec.rows):
            s = sum(c["successes"] for c in cells.values())
            n = sum(c["trials"] for c in cells.values())
            ranked.append((params, s, n, cells))
    order = {p: i for i, p in enumerate(groups)}
    ranked.sort(key=lambda g: (-g[1] / g[2], -ev.wilson(g[1], g[2])[0], order[g[0]]))
    return ranked


def top_table(spec: sw.Spec, rows: Sequence[dict[str, Any]], top: int) -> Table:
    """The best configurations per method: pooled success over the rows [Wilson 95 %],
    each row's rate, contacts, and the default configuration's place."""
    table = Table(
        "method", "configuration", "success, all rows", *spec.rows, "contacts",
        title=f"Top configurations ({spec.trials} trials per cell, seed {spec.seed})",
    )  # fmt: skip
    for method in spec.methods:
        ranked = _ranked(spec, rows, method)
        for i, (params, s, n, cells) in enumerate(ranked[:top]):
            lo, hi = ev.wilson(s, n)
            default = any(c["default"] for c in cells.values())
            table.add_row(
                method if i == 0 else "",
                _label(json.loads(params)) + (" (default)" if default else ""),
                f"{100 * s / n:.1f} % [{100 * lo:.0f}–{100 * hi:.0f}]",
                *[f"{100 * cells[r]['rate']:.0f} %" for r in spec.rows],
                str(sum(c["contacts"] for c in cells.values())),
            )
    return table


def plot(spec: sw.Spec, rows: Sequence[dict[str, Any]], path: str) -> None:
    """Per row and method: a line with its interval over one swept key, or a heatmap over
    two (a scatter for a random sample); the default configuration and the best cell
    marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    keys = list(spec.keys)
    panels = [(row, m) for row in spec.rows for m in spec.methods]
    cols = len(spec.methods)
    fig, axes = plt.subplots(
        len(spec.rows),
        cols,
        figsize=(4.2 * cols, 3.4 * len(spec.rows)),
        squeeze=False,
        layout="constrained",
    )
    values = {k: list(dict.fromkeys(dict(c)[k] for c in spec.configs)) for k in keys}
    grid = len(spec.configs) == math.prod(len(v) for v in values.values())
    image = None
    for (row, method), ax in zip(panels, axes.flat, strict=True):
        # a [low, high] value (forest.length, …) is a list in the rows, a tuple in the spec
        cells = [{k: _hashable(v) for k, v in r.items()} for r in rows
                 if r["row"] == row and r["method"] == method]  # fmt: skip
        ax.set_title(f"{row} · {method}", fontsize=9)
        if not cells:
            ax.text(0.5, 0.5, "no cell finished", ha="center", transform=ax.transAxes)
            continue
        best = max(cells, key=lambda r: (r["rate"], r["ci_low"]))
        defaults = {k: _hashable(v) for k, v in spec.defaults(row).items()}
        if len(keys) == 1:
            (k,) = keys
            cells.sort(key=lambda r: r[k])
            x = np.array([r[k] for r in cells], dtype=float)
            y = np.array([r["rate"] for r in cells])
            ax.fill_between(x, [r["ci_low"] for r in cells], [r["ci_high"] for r in cells],
                            alpha=0.25, label="95 % interval")  # fmt: skip
            ax.plot(x, y, "o-", label="success rate")
            ax.plot([best[k]], [best["rate"]], "*", ms=14, color="tab:red", label="best")
            if k in defaults:
                ax.axvline(float(defaults[k]), ls="--", color="grey", label="default")
            ax.set_xlabel(k)
            ax.set_ylim(-0.02, 1.02)
            ax.set_ylabel("success rate")
            ax.legend(fontsize=7)
            continue
        kx, ky = keys
        if grid:
            xs, ys = values[kx], values[ky]
            sx, sy = sorted(xs), sorted(ys)
            rate = np.full((len(sy), len(sx)), np.nan)
            for r in cells:
                rate[sy.index(r[ky]), sx.index(r[kx])] = r["rate"]
            image = ax.imshow(rate, origin="lower", vmin=0, vmax=1, cmap="viridis",
                              aspect="auto")  # fmt: skip
            for (j, i), v in np.ndenumerate(rate):
                if not np.isnan(v):
                    ax.text(i, j, f"{100 * v:.0f}", ha="center", va="center", fontsize=7,
                            color="white" if v < 0.6 else "black")  # fmt: skip
            ax.set_xticks(range(len(sx)), [_show(v) for v in sx], fontsize=7)
            ax.set_yticks(range(len(sy)), [_show(v) for v in sy], fontsize=7)
            ax.plot(sx.index(best[kx]), sy.index(best[ky]), "*", ms=16, color="tab:red",
                    label="best")  # fmt: skip
            dx, dy = defaults.get(kx), defaults.get(ky)
            if dx in sx and dy in sy:
                ax.plot(sx.index(dx), sy.index(dy), "s", ms=15, mfc="none", mec="white",
                        mew=2, label="default")  # fmt: skip
        else:
            image = ax.scatter(
                [r[kx] for r in cells], [r[ky] for r in cells],
                c=[r["rate"] for r in cells], vmin=0, vmax=1, cmap="viridis",
            )  # fmt: skip
            ax.plot([best[kx]], [best[ky]], "*", ms=16, color="tab:red", label="best")
            if kx in defaults and ky in defaults:
                ax.plot([defaults[kx]], [defaults[ky]], "s", ms=12, mfc="none", mec="k",
                        mew=2, label="default")  # fmt: skip
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        ax.legend(fontsize=7, loc="upper right")
    if image is not None:
        fig.colorbar(image, ax=axes, shrink=0.8, label="success rate")
    fig.suptitle(f"{Path(spec.source).name}: success rate ({spec.trials} trials per cell)")
    try:
        fig.savefig(path, dpi=80)
    except OSError as exc:
        raise UsageError(f"--plot {path}: cannot write ({exc.strerror or exc})") from exc
    finally:
        plt.close(fig)
