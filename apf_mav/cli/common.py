"""What every verb of the command line shares: consoles, argument types, output checks."""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from rich.console import Console
from rich.markup import escape

from apf_mav.errors import UsageError

__all__ = [
    "EXIT_ERROR",
    "EXIT_INTERRUPTED",
    "EXIT_NOT_REACHED",
    "EXIT_OK",
    "EXIT_TERMINATED",
    "EXIT_USAGE",
    "IMAGE_SUFFIXES",
    "MISSION_HELP",
    "Handler",
    "check_directory",
    "check_image",
    "check_writable",
    "console",
    "escape",
    "float_in",
    "formation_line",
    "int_at_least",
    "positive_int",
    "seed",
    "vec",
    "writing",
]

#: A verb's handler: parsed arguments and the output console in, exit code out.
Handler = Callable[[argparse.Namespace, Console], int]

#: The help of every MISSION argument.
MISSION_HELP = "a mission file, or the name of a shipped one (apf-mav missions lists them)"

#: The exit codes every verb uses (apf_mav.cli.main.EXIT_CODES says what each means).
EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_NOT_REACHED = 0, 1, 2, 3
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143


Stats = tuple[float, float, float]


def formation_line(flown: Stats | None, mission: Stats | None, every: str) -> str:
    """The formation error as ``plan``, ``fly`` and ``replay`` print it: to the slots flown
    (the mission's, narrowed past obstacles), then to the mission's own slots; "" without
    followers."""
    if flown is None:
        return ""
    mean, p95, worst = flown
    line = (
        f"(followers to the slots flown, {every}): "
        f"mean {mean:.2f} m, p95 {p95:.2f} m, max {worst:.2f} m"
    )
    if mission is not None:
        line += f"; to the mission's slots {mission[0]:.2f} / {mission[1]:.2f} / {mission[2]:.2f} m"
    return line


def console(stderr: bool = False) -> Console:
    """The console a verb prints on (no highlighting; long lines wrap)."""
    return Console(stderr=stderr, highlight=False, soft_wrap=True)


def vec(v: Sequence[float]) -> str:
    """``(1, 2.5, -3)``; a negative zero shows as 0."""
    return "(" + ", ".join(f"{x + 0.0:g}" for x in v) + ")"


#: The image types matplotlib's Agg backend writes, by suffix.
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")


def check_writable(path: str, option: str, suffixes: Sequence[str] | None = None) -> None:
    """Refuse, before any work, an output file that cannot be written: a directory, one in a
    directory that does not exist or is not writable, or (with ``suffixes``) one of another
    type than those."""
    target = Path(path)
    if target.is_dir():
        raise UsageError(f"{option} {path}: is a directory, not a file")
    if suffixes is not None and target.suffix.lower() not in suffixes:
        kinds = ", ".join(suffixes)
        got = f"'{target.suffix}'" if target.suffix else "no suffix"
        raise UsageError(f"{option} {path}: unknown file type ({got}; use one of {kinds})")
    parent = target.resolve().parent
    if not parent.is_dir():
        raise UsageError(f"{option} {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{option} {path}: directory {parent} is not writable")


def check_image(path: str, option: str) -> None:
    """:func:`check_writable` for a plot: one of :data:`IMAGE_SUFFIXES`."""
    check_writable(path, option, IMAGE_SUFFIXES)


def check_directory(path: str, option: str) -> None:
    """Refuse, before any work, an output directory that is a file or cannot be made."""
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise UsageError(f"{option} {path}: is a file, not a directory")
    existing = target.resolve()
    while not existing.exists():
        existing = existing.parent
    if not os.access(existing, os.W_OK):
        raise UsageError(f"{option} {path}: {existing} is not writable")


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


def float_in(low: float, high: float, unit: str = "") -> Callable[[str], float]:
    """An argparse type: a number in (``low``, ``high``]."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number (got {text!r})") from None
        if not low < value <= high:
            raise argparse.ArgumentTypeError(
                f"must be in ({low:g}, {high:g}]{unit} (got {value:g})"
            )
        return value

    return parse
