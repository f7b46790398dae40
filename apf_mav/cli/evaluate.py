"""``apf-mav evaluate``: Table 2 on randomised layouts, every method on the same ones."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn
from rich.table import Table

from apf_mav.cli.common import check_writable, escape, positive_int, seed, writing
from apf_mav.errors import UsageError
from apf_mav.planner import METHODS
from apf_mav.sim import evaluate as ev

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    p = sub.add_parser("evaluate", help="Table 2: success rates on randomised scenarios")
    p.add_argument("--trials", type=positive_int, default=200, help="trials per row (default 200)")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument(
        "--workers",
        type=positive_int,
        default=os.cpu_count() or 1,
        help="processes (default: cores)",
    )
    p.add_argument("--rows", help="comma-separated subset of near,type1,type2,formation")
    p.add_argument("--methods", help="comma-separated subset of traditional,paper,robust")
    p.add_argument("--json", metavar="FILE", help="write every run and the table as JSON")
    p.add_argument(
        "--ablation",
        action="store_true",
        help="also run robust with each fix switched off in turn (what each fix buys)",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace, out: Console) -> int:
    if args.json:
        check_writable(args.json, "--json")  # before minutes of work, not after
    rows = args.rows.split(",") if args.rows else list(ev.ROWS)
    for row in rows:
        if row not in ev.ROWS:
            raise UsageError(f"--rows: unknown row {row!r} (choose from {', '.join(ev.ROWS)})")
    methods: list[str] = args.methods.split(",") if args.methods else list(METHODS)
    for m in methods:
        if m not in METHODS:
            raise UsageError(f"--methods: unknown method {m!r} (choose from {', '.join(METHODS)})")
    columns = methods + (list(ev.ABLATIONS) if args.ablation else [])
    started = time.perf_counter()
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=out,
        transient=True,
    ) as progress:
        task = progress.add_task("simulating", total=args.trials * len(rows) * len(columns))
        cells, trials = ev.evaluate(
            trials=args.trials,
            seed=args.seed,
            workers=args.workers,
            rows=rows,
            methods=columns,
            progress=lambda done, total: progress.update(task, completed=done),
        )
    elapsed = time.perf_counter() - started
    table = Table(
        "scenario",
        "paper trad.",
        "paper impr.",
        *[f"{m}" for m in methods],
        title=f"Table 2 — {args.trials} trials per cell, seed {args.seed} ({elapsed:.1f} s)",
    )
    for row in rows:
        trad, impr = ev.PAPER_TABLE2[row]
        cols = []
        for m in methods:
            c = cells[(row, m)]
            lo, hi = c.interval
            cols.append(
                f"{c.rate * 100:5.1f} % [{lo * 100:.0f}–{hi * 100:.0f}]\n"
                f"coll {c.collided}, path " + ("—" if c.reached == 0 else f"{c.mean_path:.1f} m")
            )
        table.add_row(ev.ROW_TITLES[row], f"{trad * 100:.0f} %", f"{impr * 100:.0f} %", *cols)
    out.print(table)
    out.print("success rate [95 % Wilson interval]; collisions; mean path length of successes")
    if args.ablation:
        ablation = Table(
            "scenario",
            "robust",
            *[a.removeprefix("robust-") for a in ev.ABLATIONS],
            title="What each fix buys: robust with that one fix off "
            "(success %, collisions, least clearance of any run)",
        )

        def brief(c: ev.Cell | None) -> str:
            if c is None:
                return "—"
            return f"{c.rate * 100:.1f} %, {c.collided}\n{c.min_clearance:.2f} m"

        for row in rows:
            ablation.add_row(
                ev.ROW_TITLES[row],
                brief(cells.get((row, "robust"))),
                *[brief(cells[(row, a)]) for a in ev.ABLATIONS],
            )
        out.print(ablation)
    if args.json:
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
                    "paper": ev.PAPER_TABLE2[row],
                }
                for (row, m), c in cells.items()
            },
            "runs": [t.__dict__ for t in trials],
        }
        with writing(args.json, "--json"):
            Path(args.json).write_text(json.dumps(payload, indent=1, default=float))
        out.print(f"results written to {escape(args.json)}")
    return 0
