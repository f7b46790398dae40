"""``apf-mav plan MISSION``: simulate a mission offline at the paper's fixed step."""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from apf_mav.cli.common import (
    EXIT_NOT_REACHED,
    EXIT_OK,
    MISSION_HELP,
    check_image,
    escape,
    formation_line,
    positive_int,
    writing,
)
from apf_mav.mission import Mission
from apf_mav.mission.shipped import resolve
from apf_mav.planner import METHODS, Method
from apf_mav.planner.config import MAX_STEPS
from apf_mav.sim.simulate import simulate

__all__ = ["add_parser", "run"]


def _max_steps(text: str) -> int:
    """An argparse type: a step count from 1 to MAX_STEPS, as ``planner.max_steps``."""
    value = positive_int(text)
    if value > MAX_STEPS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_STEPS} (got {value})")
    return value


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "plan",
        help="simulate a mission offline and print the outcome",
        description="Simulate a mission offline at the paper's fixed step d (ideal "
        "kinematics): outcome, steps, per-vehicle path length and clearance. Exits 3 when the "
        "formation does not reach the goal.",
    )
    p.add_argument("mission", metavar="MISSION", help=MISSION_HELP)
    p.add_argument("--method", choices=METHODS, help="override planner.method")
    p.add_argument(
        "--max-steps",
        type=_max_steps,
        default=None,
        help=f"override planner.max_steps (at most {MAX_STEPS})",
    )
    p.add_argument(
        "--plot", metavar="FILE.png", help="write the 3-D paths, a top view and ρ_g over steps"
    )
    p.add_argument("--events", action="store_true", help="list trap detections and escapes")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace, out: Console) -> int:
    if args.plot:
        check_image(args.plot, "--plot")
    mission = Mission.from_yaml(resolve(args.mission))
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
        f"largest final slot error {result.max_formation_error:.3f} m, "
        f"{sum(e.kind == 'trapped' for e in result.events)} trap detection(s)"
    )
    line = formation_line(result.formation_stats, result.mission_slot_stats, "every step")
    if line:
        out.print(f"formation error on the way {line}")
    if args.events:
        for e in result.events:
            who = escape(mission.vehicles[e.drone].id)
            out.print(f"  step {e.step:5d} {who}: {e.kind} {escape(e.detail)}")
    if args.plot:
        from apf_mav.cli.plots import plot_simulation

        with writing(args.plot, "--plot"):
            plot_simulation(mission, result, args.plot)
        out.print(f"plot written to {escape(args.plot)}")
    return EXIT_OK if result.outcome == "reached" else EXIT_NOT_REACHED
