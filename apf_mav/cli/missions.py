"""``apf-mav missions``: the shipped missions, by name, with what each shows."""

from __future__ import annotations

import argparse
from typing import Any

from rich.console import Console
from rich.table import Table

from apf_mav.cli.common import escape
from apf_mav.mission.shipped import ALIASES, describe, shipped

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "missions",
        help="list the shipped missions (fly, plan or check one by its name)",
        description="List the missions installed with apf_mav. Any verb taking MISSION takes "
        "one of these names as well as a path: apf-mav fly demo, apf-mav plan paper_type1.",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace, out: Console) -> int:
    aliases = {target: alias for alias, target in ALIASES.items()}
    table = Table("name", "what it is", title="shipped missions", expand=False)
    for name, path in shipped().items():
        label = f"{name} ({aliases[name]})" if name in aliases else name
        table.add_row(escape(label), escape(describe(path)))
    out.print(table)
    return 0
