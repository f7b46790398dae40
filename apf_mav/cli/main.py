"""The ``apf-mav`` command line: check, plan, evaluate, sweep, fly, replay, missions.

A thin layer: parse arguments, call the library, print with rich. Every error the user can
cause is an :class:`~apf_mav.errors.ApfMavError`; it becomes one red line on stderr, never a
traceback, and the exit codes are the same for every verb (:data:`EXIT_CODES`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from importlib.metadata import version

from apf_mav.cli import check, evaluate, fly, missions, plan, replay, sweep
from apf_mav.cli.common import (
    EXIT_ERROR,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    Handler,
    console,
    escape,
)
from apf_mav.errors import ApfMavError, UsageError

__all__ = ["EXIT_CODES", "build_parser", "main"]

#: What each exit code of every verb means (``apf-mav --help`` lists them).
EXIT_CODES = {
    0: "done (a flight that arrived, a plan that reached the goal)",
    1: "error: bad input file, a vehicle refused, a flight that aborted",
    2: "usage: a bad command-line argument",
    3: "an offline plan that did not reach the goal (trapped, collided, timeout)",
    130: "interrupted by SIGINT (Ctrl-C)",
    143: "terminated by SIGTERM",
}

DESCRIPTION = (
    "Leader–follower drone formations through 3-D obstacles with an improved artificial "
    "potential field: plan a mission offline, evaluate the methods, fly it over MAVLink "
    "(PX4, ArduPilot or the bundled mock vehicles), replay its log."
)


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one red line and exit code 2, like every other
    error of the command line."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    epilog = "exit codes:\n" + "\n".join(f"  {k:3d}  {v}" for k, v in EXIT_CODES.items())
    parser = _Parser(
        prog="apf-mav",
        description=DESCRIPTION,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"apf-mav {version('apf_mav')}")
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=_Parser
    )
    for verb in (check, plan, evaluate, sweep, fly, replay, missions):
        verb.add_parser(sub)
    for verb_parser in sub.choices.values():
        verb_parser.epilog = epilog
        verb_parser.formatter_class = argparse.RawDescriptionHelpFormatter
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    err = console(stderr=True)
    try:
        args = build_parser().parse_args(argv)
        handler: Handler = args.handler
        return handler(args, console())
    except UsageError as exc:
        err.print(f"[red]error:[/] {escape(str(exc))}")
        return EXIT_USAGE
    except ApfMavError as exc:
        err.print(f"[red]error:[/] {escape(str(exc))}")
        return EXIT_ERROR
    except KeyboardInterrupt:
        err.print("[yellow]interrupted[/]")
        return EXIT_INTERRUPTED
