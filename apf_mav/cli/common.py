"""What every verb of the command line shares: consoles, argument types, output checks."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from rich.console import Console
from rich.markup import escape

from apf_mav.errors import UsageError

__all__ = [
    "Handler",
    "check_writable",
    "console",
    "escape",
    "int_at_least",
    "positive_int",
    "seed",
    "vec",
    "writing",
]

#: A verb's handler: parsed arguments and the output console in, exit code out.
Handler = Callable[[argparse.Namespace, Console], int]


def console(stderr: bool = False) -> Console:
    """The console a verb prints on (no highlighting; long lines wrap)."""
    return Console(stderr=stderr, highlight=False, soft_wrap=True)


def vec(v: Sequence[float]) -> str:
    """``(1, 2.5, -3)``."""
    return "(" + ", ".join(f"{x:g}" for x in v) + ")"


def check_writable(path: str, option: str) -> None:
    """Refuse, before any work, an output path whose directory does not exist."""
    parent = Path(path).resolve().parent
    if not parent.is_dir():
        raise UsageError(f"{option} {path}: directory {parent} does not exist")


@contextmanager
def writing(path: str, option: str) -> Iterator[None]:
    """Turn an OSError while writing ``path`` into one line naming the option."""
    try:
        yield
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write ({exc.strerror or exc})") from exc


def int_at_least(minimum: int) -> Callable[[str], int]:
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


positive_int = int_at_least(1)
seed = int_at_least(0)
