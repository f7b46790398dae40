"""The ``apf-mav`` command line: check, plan, evaluate, fly, replay.

A thin layer: parse arguments, call the library, print with rich. Every error the user can
cause is an :class:`~apf_mav.errors.ApfMavError`; it becomes one red line on stderr and
exit code 1, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from apf_mav.config import METHODS, Method
from apf_mav.errors import ApfMavError
from apf_mav.mission import Mission

Handler = Callable[[argparse.Namespace, Console], int]


def _console(stderr: bool = False) -> Console:
    return Console(stderr=stderr, highlight=False, soft_wrap=True)


def _load(path: str) -> Mission:
    return Mission.from_yaml(path)


# --- check ---------------------------------------------------------------------------------
def cmd_check(args: argparse.Namespace, out: Console) -> int:
    mission = _load(args.mission)
    leader = mission.leader
    out.print(
        f"[bold]{escape(mission.name)}[/]  ({escape(args.mission)}, version {mission.version})"
    )
    out.print(
        f"  {len(mission.vehicles)} vehicle(s): leader {leader.id!r} "
        f"(system id {leader.system_id}) and {len(mission.followers)} follower(s)"
    )
    n_cyl = sum(o.type == "cylinder" for o in mission.obstacles)
    n_cone = len(mission.obstacles) - n_cyl
    out.print(f"  {n_cyl} cylinder(s), {n_cone} cone(s); goal {_vec(mission.goal)}")
    out.print(
        f"  planner: {mission.planner.method}; ground "
        f"{'none (paper-exact)' if mission.ground is None else mission.ground}"
    )
    table = Table("id", "role", "system id", "start", "slot offset", "connection")
    for v in mission.vehicles:
        table.add_row(
            escape(v.id),
            v.role,
            str(v.system_id),
            _vec(v.start),
            "—" if v.slot is None else _vec(v.offset),
            escape(v.connection),
        )
    out.print(table)
    from apf_mav.preflight import check_flyable

    try:
        check_flyable(mission)
    except ApfMavError as exc:
        out.print(f"  [yellow]plans offline; not flyable as it is:[/] {escape(str(exc))}")
    else:
        out.print(
            f"  flyable: on_arrival {mission.flight.on_arrival}, on_abort {mission.flight.on_abort}"
        )
    out.print("[green]ok[/]")
    return 0


def _vec(v: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:g}" for x in v) + ")"


# --- plan ----------------------------------------------------------------------------------
def cmd_plan(args: argparse.Namespace, out: Console) -> int:
    from apf_mav.simulate import simulate

    if args.plot:
        _check_writable(args.plot, "--plot")
    mission = _load(args.mission)
    method: Method | None = args.method
    started = time.perf_counter()
    result = simulate(mission, method, args.max_steps)
    elapsed = time.perf_counter() - started
    colour = {"reached": "green", "trapped": "yellow", "collided": "red", "timeout": "yellow"}
    out.print(
        f"[bold]{escape(mission.name)}[/] with [bold]{result.method}[/]: "
        f"[{colour[result.outcome]}]{result.outcome}[/] after {result.steps} steps "
        f"({elapsed:.2f} s) — {escape(result.detail)}"
    )
    table = Table("vehicle", "path length (m)", "min clearance (m)", "final error (m)")
    for i, v in enumerate(mission.vehicles):
        table.add_row(
            escape(v.id),
            f"{result.path_lengths[i]:.2f}",
            f"{result.clearance_per_drone[i]:.3f}",
            f"{result.formation_error[i]:.3f}",
        )
    out.print(table)
    sep = "—" if np.isinf(result.min_separation) else f"{result.min_separation:.3f} m"
    out.print(
        f"min obstacle clearance {result.min_obstacle_clearance:.3f} m, min separation {sep}, "
        f"max formation error {result.max_formation_error:.3f} m, "
        f"{sum(e.kind == 'trapped' for e in result.events)} trap detection(s)"
    )
    if args.events:
        for e in result.events:
            who = escape(mission.vehicles[e.drone].id)
            out.print(f"  step {e.step:5d} {who}: {e.kind} {escape(e.detail)}")
    if args.plot:
        from apf_mav.plot import plot_simulation

        with _writing(args.plot, "--plot"):
            plot_simulation(mission, result, args.plot)
        out.print(f"plot written to {escape(args.plot)}")
    return 0 if result.outcome == "reached" else 2


# --- evaluate ------------------------------------------------------------------------------
def cmd_evaluate(args: argparse.Namespace, out: Console) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from apf_mav import evaluate as ev

    if args.json:
        _check_writable(args.json, "--json")  # before minutes of work, not after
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
        with _writing(args.json, "--json"):
            Path(args.json).write_text(json.dumps(payload, indent=1, default=float))
        out.print(f"results written to {escape(args.json)}")
    return 0


class UsageError(ApfMavError):
    """A bad command-line argument."""


def _check_writable(path: str, option: str) -> None:
    parent = Path(path).resolve().parent
    if not parent.is_dir():
        raise UsageError(f"{option} {path}: directory {parent} does not exist")


@contextmanager
def _writing(path: str, option: str) -> Iterator[None]:
    try:
        yield
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write ({exc.strerror or exc})") from exc


def _int_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: a whole number ≥ ``minimum`` (argparse prints the one-line error)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number (got {text!r})") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum} (got {value})")
        return value

    return parse


_positive_int = _int_at_least(1)
_seed = _int_at_least(0)


# --- parser --------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="apf-mav",
        description="Leader–follower drone formations through 3-D obstacles with an improved "
        "artificial potential field, offline or over MAVLink.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("check", help="validate a mission file and print a summary")
    p.add_argument("mission", metavar="MISSION")
    p.set_defaults(handler=cmd_check)

    p = sub.add_parser("plan", help="simulate a mission offline and print the outcome")
    p.add_argument("mission", metavar="MISSION")
    p.add_argument("--method", choices=METHODS, help="override planner.method")
    p.add_argument(
        "--max-steps", type=_positive_int, default=None, help="override planner.max_steps"
    )
    p.add_argument("--plot", metavar="FILE.png", help="write 3-D paths and ρ_g curves")
    p.add_argument("--events", action="store_true", help="list trap detections and escapes")
    p.set_defaults(handler=cmd_plan)

    p = sub.add_parser("evaluate", help="Table 2: success rates on randomised scenarios")
    p.add_argument("--trials", type=_positive_int, default=200, help="trials per row (default 200)")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument(
        "--workers",
        type=_positive_int,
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
    p.set_defaults(handler=cmd_evaluate)

    from apf_mav.flight import add_fly_parser
    from apf_mav.replay import add_replay_parser

    add_fly_parser(sub)
    add_replay_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    out = _console()
    handler: Handler = args.handler
    try:
        return handler(args, out)
    except ApfMavError as exc:
        _console(stderr=True).print(f"[red]error:[/] {escape(str(exc))}")
        return 1
    except KeyboardInterrupt:
        _console(stderr=True).print("[red]interrupted[/]")
        return 130


if __name__ == "__main__":
    sys.exit(main())
