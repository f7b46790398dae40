"""The ``apf-mav`` command line: check, plan, evaluate, fly, replay.

A thin layer: parse arguments, call the library, print with rich. Every error the user can
cause is an :class:`~apf_mav.errors.ApfMavError`; it becomes one red line on stderr and
exit code 1, never a traceback.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from apf_mav.cli import check, evaluate, fly, plan, replay
from apf_mav.cli.common import Handler, console, escape
from apf_mav.errors import ApfMavError

__all__ = ["build_parser", "main"]

#: Exit code on Ctrl-C outside a flight (a flight reports its own).
EXIT_INTERRUPTED = 130


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="apf-mav",
        description="Leader–follower drone formations through 3-D obstacles with an improved "
        "artificial potential field, offline or over MAVLink.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for verb in (check, plan, evaluate, fly, replay):
        verb.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    out = console()
    handler: Handler = args.handler
    try:
        return handler(args, out)
    except ApfMavError as exc:
        console(stderr=True).print(f"[red]error:[/] {escape(str(exc))}")
        return 1
    except KeyboardInterrupt:
        console(stderr=True).print("[red]interrupted[/]")
        return EXIT_INTERRUPTED
