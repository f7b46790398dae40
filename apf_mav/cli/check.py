"""``apf-mav check MISSION``: validate a mission file, summarise it, say whether it can fly.

Exit 0 for a mission that plans (flyable, or planned offline only, as the paper's missions
without an ``origin``); 1 for one that does not load, or whose plan cannot reach every slot
(a follower's final slot inside an obstacle): wrong for ``plan`` and ``fly`` alike."""

from __future__ import annotations

import argparse
from typing import Any

from rich.console import Console
from rich.table import Table

from apf_mav.cli.common import MISSION_HELP, escape, vec
from apf_mav.errors import ApfMavError
from apf_mav.mission import Mission, check_flyable, check_plannable
from apf_mav.mission.shipped import resolve

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "check",
        help="validate a mission file and print a summary",
        description="Load and validate a mission (every problem is one line naming the file, "
        "the line and the field), summarise it, and say whether it can be flown as it is. "
        "Exit 1 if it does not load or no plan can reach every slot.",
    )
    p.add_argument("mission", metavar="MISSION", help=MISSION_HELP)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace, out: Console) -> int:
    mission = Mission.from_yaml(resolve(args.mission))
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
    out.print(f"  {n_cyl} cylinder(s), {n_cone} cone(s); goal {vec(mission.goal)}")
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
            vec(v.start),
            "—" if v.slot is None else vec(v.offset),
            escape(v.connection),
        )
    out.print(table)
    try:
        check_plannable(mission)  # first: a mission without an origin is planned offline
    except ApfMavError as exc:  # neither planned nor flown: the mission is wrong
        out.print(f"  [red]no plan reaches every slot:[/] {escape(str(exc))}")
        return 1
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

