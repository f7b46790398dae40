"""``apf-mav evaluate``: Table 2 on randomised layouts, every method on the same ones.

Every argument is checked before the first simulation. Ctrl-C (or SIGTERM) stops the
evaluation within a second or two: the queued runs are dropped, the workers terminated, and
what finished is printed as partial tables, with exit code 130 (143); a second one exits at
once. The tables fit the terminal: where the full ones would wrap they are printed compact
(short row names, Table 2's paper columns in one, the ablation turned round), and ``--wide``
prints the full ones whatever the width.
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

from rich.console import Console, Group, RenderableType
from rich.measure import Measurement
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn
from rich.table import Table

from apf_mav.cli.common import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    check_image,
    check_writable,
    console,
    escape,
    positive_int,
    seed,
    writing,
)
from apf_mav.errors import UsageError
from apf_mav.planner import METHODS
from apf_mav.sim import evaluate as ev

__all__ = ["ablation_table", "add_parser", "names", "natural_width", "run", "show", "table2"]

Cells = dict[tuple[str, str], ev.Cell]


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "evaluate",
        help="Table 2: success rates on randomised scenarios",
        description="Table 2 of the paper on randomised layouts: every method flies the same "
        "seeded layouts of each row, success rates come with 95 % intervals. Ctrl-C stops "
        "at once and prints what finished.",
    )
    p.add_argument("--trials", type=positive_int, default=200, help="trials per row (default 200)")
    p.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="seed of the layouts (default 0): one seed, one table",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=os.cpu_count() or 1,
        help="processes (default: cores)",
    )
    p.add_argument(
        "--rows",
        help=f"comma-separated subset of {','.join(ev.ROWS)}, or all (the default)",
    )
    p.add_argument("--methods", help="comma-separated subset of traditional,paper,robust")
    p.add_argument("--json", metavar="FILE", help="write every run and the table as JSON")
    p.add_argument(
        "--plot",
        metavar="FILE.png",
        help="draw success rates with their intervals, path and step ratios per row and method",
    )
    p.add_argument(
        "--ablation",
        action="store_true",
        help="also run robust with each fix switched off in turn (what each fix buys)",
    )
    p.add_argument(
        "--wide",
        action="store_true",
        help="print the full tables even where they are wider than the terminal "
        "(by default they are made compact where they would not fit)",
    )
    p.set_defaults(handler=run)


# --- arguments ---------------------------------------------------------------------------


def names(text: str | None, known: Sequence[str], option: str, what: str) -> list[str]:
    """The comma-separated ``text`` as a list without repeats (``known`` when not given or
    ``all``);
    an unknown name is a :class:`UsageError` that suggests the nearest known one."""
    if not text or text.strip() == "all":
        return list(known)
    chosen = [name.strip() for name in text.split(",")]
    for name in chosen:
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"choose from {', '.join(known)}"
            raise UsageError(f"{option}: unknown {what} {name!r} ({hint})")
    return list(dict.fromkeys(chosen))


# --- Ctrl-C and SIGTERM ------------------------------------------------------------------

#: The signals that stop an evaluation.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _Stop:
    """The handlers of :data:`STOP_SIGNALS` while the verb runs. The first signal raises
    ``KeyboardInterrupt`` (the evaluation stops, what finished is printed); a second one
    exits at once, killing any worker left."""

    def __init__(self, out: Console) -> None:
        self.out = out
        self.signum: int | None = None

    @property
    def code(self) -> int:
        """The exit code: 130 for Ctrl-C, 143 for SIGTERM."""
        return EXIT_TERMINATED if self.signum == signal.SIGTERM else EXIT_INTERRUPTED

    def _first(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum
        for s in STOP_SIGNALS:
            signal.signal(s, self._second)
        raise KeyboardInterrupt

    def _second(self, signum: int, frame: FrameType | None) -> None:
        for child in multiprocessing.active_children():  # this command's workers only
            child.kill()
        try:  # what is in the buffers, and the cursor the progress bar hid
            self.out.show_cursor(True)
            self.out.file.flush()
        except Exception:  # in the middle of a write: leave it
            pass
        os._exit(EXIT_TERMINATED if signum == signal.SIGTERM else EXIT_INTERRUPTED)

    @contextmanager
    def installed(self) -> Iterator[None]:
        if threading.current_thread() is not threading.main_thread():
            yield  # only the main thread may set handlers (main() run from a thread)
            return
        old = {s: signal.getsignal(s) for s in STOP_SIGNALS}
        for s in STOP_SIGNALS:
            signal.signal(s, self._first)
        try:
            yield
        finally:
            for s, handler in old.items():
                signal.signal(s, handler if handler is not None else signal.SIG_DFL)


# --- tables ------------------------------------------------------------------------------

#: Wider than any terminal: for measuring a table's natural width.
_UNBOUNDED = 10_000


def natural_width(out: Console, table: RenderableType) -> int:
    """The width ``table`` takes without wrapping a cell."""
    return Measurement.get(out, out.options.update(max_width=_UNBOUNDED), table).maximum


def _runs(c: ev.Cell, trials: int) -> str:
    """A partial cell says how many runs it has."""
    return "" if c.trials >= trials else f"\n{c.trials} of {trials} runs"


def table2(
    cells: Cells,
    rows: Sequence[str],
    methods: Sequence[str],
    *,
    trials: int,
    title: str,
    compact: bool,
) -> Table:
    """Table 2: each row's success rate per method beside the paper's. ``compact``: row
    keys for titles, the paper's two rates in one column, shorter cells (fits 80 columns)."""
    if compact:
        table = Table(
            "scenario", "in paper", *methods, title=title, show_edge=False, pad_edge=False
        )
    else:
        table = Table("scenario", "paper trad.", "paper impr.", *methods, title=title)
    for row in rows:
        paper = ev.PAPER_TABLE2.get(row)
        base = cells.get((row, BASELINE))
        cols = []
        for m in methods:
            c = cells.get((row, m))
            if c is None:
                cols.append("—")
                continue
            lo, hi = c.interval
            rate = f"{c.rate * 100:5.1f} % [{lo * 100:.0f}–{hi * 100:.0f}]"
            path = "—" if c.reached == 0 else f"{c.path_ratio:.2f}"
            ratio = math.nan if base is None else c.steps_against(base)
            steps = "—" if math.isnan(ratio) else f"{ratio:.2f}×"
            second = f"coll {c.collided}" + (f" · ×{path}" if compact else f", path {path}")
            cols.append(f"{rate}\n{second}\nsteps {steps}{_runs(c, trials)}")
        if paper is None:
            in_paper = ["—"] if compact else ["—", "—"]
        elif compact:
            in_paper = [f"{paper[0] * 100:.0f} → {paper[1] * 100:.0f} %"]
        else:
            in_paper = [f"{paper[0] * 100:.0f} %", f"{paper[1] * 100:.0f} %"]
        table.add_row(row if compact else ev.ROW_TITLES[row], *in_paper, *cols)
    return table


#: The method every other one's steps are measured against.
BASELINE = "traditional"

TABLE2_NOTES = (
    "success rate [95 % Wilson interval]; collisions (contacts), path: the leader's path over "
    "its straight line (mean of successes);",
    "steps: steps to the formation at the goal over traditional's, on the layouts both reached",
)
TABLE2_COMPACT_NOTES = (
    "success rate [95 % Wilson interval]; coll: collisions;",
    "×: the leader's path over its straight line (mean of successes);",
    "steps: steps to formation-at-goal over traditional's, on layouts both reached;",
    "in paper: the paper's success rates, traditional → improved",
)


def _brief(c: ev.Cell | None, trials: int) -> str:
    if c is None:
        return "—"
    return f"{c.rate * 100:.1f} %, {c.collided}\n{c.min_clearance:.2f} m{_runs(c, trials)}"


ABLATION_COMPACT_TITLE = "What each fix buys: robust with that one fix off (+: on)"
#: A compact ablation table holds at most this many scenario columns (80 columns wide);
#: more rows are split over several tables.
ABLATION_COMPACT_ROWS = 4


def ablation_table(
    cells: Cells, rows: Sequence[str], *, trials: int, compact: bool
) -> Table | Group:
    """Robust with each fix off in turn. Full: a row per scenario, a column per fix;
    ``compact``: turned round, a row per fix and a column per scenario key, at most
    :data:`ABLATION_COMPACT_ROWS` scenarios to a table (fits 80)."""
    if compact:
        parts = []
        for first in range(0, len(rows), ABLATION_COMPACT_ROWS):
            some = rows[first : first + ABLATION_COMPACT_ROWS]
            table = Table(
                "fix switched off",
                *some,
                title=ABLATION_COMPACT_TITLE if first == 0 else None,
                show_edge=False,
                pad_edge=False,
            )
            for label in ("robust", *ev.ABLATIONS):
                name = "none (robust)" if label == "robust" else ev.ablation_name(label)
                table.add_row(name, *[_brief(cells.get((row, label)), trials) for row in some])
            parts.append(table)
        return parts[0] if len(parts) == 1 else Group(*parts)
    table = Table(
        "scenario",
        "robust",
        *[ev.ablation_name(a) for a in ev.ABLATIONS],
        title="What each fix buys: robust with that one fix off, or an opt-in one on (+) "
        "(success %, collisions, least clearance of any run)",
    )
    for row in rows:
        table.add_row(
            ev.ROW_TITLES[row],
            _brief(cells.get((row, "robust")), trials),
            *[_brief(cells.get((row, a)), trials) for a in ev.ABLATIONS],
        )
    return table


ABLATION_COMPACT_NOTES = ("success %, collisions; least clearance of any run",)


@contextmanager
def _at_least(out: Console, width: int) -> Iterator[None]:
    """Print ``width`` wide for a while (``--wide``: the terminal wraps, a file does not)."""
    before = out.width
    out.width = max(before, width)
    try:
        yield
    finally:
        out.width = before


def show(
    out: Console,
    full: RenderableType,
    compact: RenderableType,
    *,
    notes: Sequence[str] = (),
    compact_notes: Sequence[str] = (),
    wide: bool = False,
) -> None:
    """``full`` where it fits the console (or with ``wide``), else ``compact``; each with
    its notes below it."""
    width = natural_width(out, full)
    if wide or width <= out.width:
        with _at_least(out, width):
            out.print(full)
            for line in notes:
                out.print(line)
        return
    out.print(compact)
    for line in compact_notes:
        out.print(line)


# --- the verb ----------------------------------------------------------------------------


def run(args: argparse.Namespace, out: Console) -> int:
    # Every argument before any work, not after minutes of it.
    if args.json:
        check_writable(args.json, "--json")
    if args.plot:
        check_image(args.plot, "--plot")
    rows = names(args.rows, ev.ROWS, "--rows", "row")
    methods = names(args.methods, METHODS, "--methods", "method")
    stop = _Stop(out)
    with stop.installed():
        try:
            return _evaluate(args, out, rows, methods, stop)
        except KeyboardInterrupt:  # after the evaluation: while printing or writing
            console(stderr=True).print("[yellow]interrupted[/]")
            return stop.code


def _evaluate(
    args: argparse.Namespace, out: Console, rows: list[str], methods: list[str], stop: _Stop
) -> int:
    columns = methods + (list(ev.ABLATIONS) if args.ablation else [])
    started = time.perf_counter()
    stopped: ev.EvaluationInterrupted | None = None
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=out,
        transient=True,
    ) as progress:
        task = progress.add_task("simulating", total=args.trials * len(rows) * len(columns))
        try:
            cells, trials = ev.evaluate(
                trials=args.trials,
                seed=args.seed,
                workers=args.workers,
                rows=rows,
                methods=columns,
                progress=lambda done, total: progress.update(task, completed=done),
            )
        except ev.EvaluationInterrupted as exc:
            stopped = exc
            cells, trials = exc.cells, exc.trials
    elapsed = time.perf_counter() - started
    if cells:
        _print_tables(args, out, cells, rows, methods, elapsed, stopped)
    if args.json:
        _write_json(args, cells, trials, elapsed, stopped)
    if args.plot and cells:
        from apf_mav.cli.plots import plot_evaluation

        what = "partial, " if stopped is not None else ""
        title = f"{args.trials} trials per cell ({what}seed {args.seed})"
        # with --ablation, the opt-in fixes switched on too: what robust could become
        drawn = methods + ([a for a in ev.ABLATIONS if "+" in a] if args.ablation else [])
        with writing(args.plot, "--plot"):
            plot_evaluation(cells, rows, drawn, args.plot, title=title)
    if stopped is None:
        if args.json:
            out.print(f"results written to {escape(args.json)}")
        if args.plot:
            out.print(f"plot written to {escape(args.plot)}")
        return EXIT_OK
    kept = ["partial results above" if cells else "nothing finished"]
    if args.json:
        kept.append(f"written to {escape(args.json)}")
    console(stderr=True).print(
        f"[yellow]interrupted:[/] {stopped.done} of {stopped.total} runs done ({'; '.join(kept)})"
    )
    return stop.code


def _print_tables(
    args: argparse.Namespace,
    out: Console,
    cells: Cells,
    rows: list[str],
    methods: list[str],
    elapsed: float,
    stopped: ev.EvaluationInterrupted | None,
) -> None:
    if stopped is None:
        title = f"Table 2 — {args.trials} trials per cell, seed {args.seed} ({elapsed:.1f} s)"
    else:
        title = (
            f"Table 2, partial: {stopped.done} of {stopped.total} runs, "
            f"seed {args.seed} ({elapsed:.1f} s)"
        )
    trials = args.trials
    show(
        out,
        table2(cells, rows, methods, trials=trials, title=title, compact=False),
        table2(cells, rows, methods, trials=trials, title=title, compact=True),
        notes=TABLE2_NOTES,
        compact_notes=TABLE2_COMPACT_NOTES,
        wide=args.wide,
    )
    if args.ablation:
        show(
            out,
            ablation_table(cells, rows, trials=trials, compact=False),
            ablation_table(cells, rows, trials=trials, compact=True),
            compact_notes=ABLATION_COMPACT_NOTES,
            wide=args.wide,
        )


def _write_json(
    args: argparse.Namespace,
    cells: Cells,
    trials: list[ev.Trial],
    elapsed: float,
    stopped: ev.EvaluationInterrupted | None,
) -> None:
    payload: dict[str, Any] = {
        "trials": args.trials,
        "seed": args.seed,
        "seconds": elapsed,
        "cells": {
            f"{row}/{m}": {
                "rate": c.rate,
                "interval": c.interval,
                "collided": c.collided,
                "outcomes": c.outcomes,
                "mean_path": c.mean_path,
                "path_ratio": c.path_ratio,
                "steps_vs_traditional": (
                    c.steps_against(cells[(row, BASELINE)])
                    if (row, BASELINE) in cells
                    else None
                ),
                "paper": ev.PAPER_TABLE2.get(row),
            }
            for (row, m), c in cells.items()
        },
        "runs": [t.__dict__ for t in trials],
    }
    if stopped is not None:
        payload["interrupted"] = {"done": stopped.done, "total": stopped.total}
    with writing(args.json, "--json"):
        Path(args.json).write_text(json.dumps(payload, indent=1, default=float))
