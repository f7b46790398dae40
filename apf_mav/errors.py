"""The exceptions apf_mav raises on purpose.

Every error a user can cause (a bad mission file, a vehicle that fails preflight, a lost
link, an unreadable log) is an ``ApfMavError``; the CLI turns one into a single red line
and exit code 1, so ``str()`` of each of them is exactly one line. Anything else escaping
is a bug.

::

    ApfMavError                 one root: ``except ApfMavError`` catches all of them
    ├── UsageError              a bad command-line argument
    ├── MissionError            the mission file: file, line, field path, problem
    ├── PreflightError          the mission (or a vehicle) cannot be flown as it is
    ├── FlightError             something went wrong in the air (link lost, abort, ...)
    │   ├── NotReadyError            a vehicle did not become ready to fly in time
    │   ├── FlightTimeoutError       something did not happen in time: what, how long, who
    │   └── CommandError       the autopilot refused or failed a command, and why
    ├── TelemetryError          a log cannot be written or read
    └── SweepError              a sweep spec that does not load, or a sweep that cannot run

Each class carries its data as attributes and builds its own message, so callers raise
``MissionError(problem, file=..., line=..., path=...)`` and never format strings by hand.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = [
    "ApfMavError",
    "CommandError",
    "FlightError",
    "FlightTimeoutError",
    "MissionError",
    "NotReadyError",
    "PreflightError",
    "SweepError",
    "TelemetryError",
    "UsageError",
]


def _one_line(text: str) -> str:
    """Collapse whitespace runs that contain line breaks, so a message stays on one line."""
    return " ".join(part.strip() for part in text.splitlines() if part.strip())


def _where(file: str | Path | None, line: int | None, path: str | None) -> str:
    """``file:line: path: `` with the missing parts left out."""
    head = ""
    if file is not None:
        head = str(file) if line is None else f"{file}:{line}"
    parts = [p for p in (head, path) if p]
    return "".join(f"{p}: " for p in parts)


class ApfMavError(Exception):
    """Root of every error apf_mav raises on purpose; ``str()`` is one line."""

    def __init__(self, problem: str) -> None:
        super().__init__(problem)
        self.problem = _one_line(problem)

    def __str__(self) -> str:
        return _one_line(self._message())

    def _message(self) -> str:
        """The message; subclasses add where the problem is. ``str()`` keeps it one line."""
        return self.problem

    def __reduce__(self) -> tuple[Any, ...]:
        # Keyword-only constructors do not survive the default pickling of exceptions,
        # and errors cross process boundaries (evaluate's workers): rebuild from __dict__.
        return (_rebuild, (type(self), dict(self.__dict__)))


def _rebuild(cls: type[ApfMavError], state: dict[str, Any]) -> ApfMavError:
    error = cls.__new__(cls)
    Exception.__init__(error, state.get("problem", ""))
    error.__dict__.update(state)
    return error


class MissionError(ApfMavError):
    """A mission file (or dict) that does not load.

    ``str()`` is ``file:line: path: problem``, e.g.
    ``missions/x.yaml:14: vehicles[2].slot.distance: must be > 0 (got -3.0)``; a mission
    given as a dict shows ``<dict>`` as its file, and a part that is not known is left out.

    Attributes
    ----------
    file : the mission file, or ``None`` for a dict
    line : 1-based line in the file, where YAML gives one
    path : the field path in ``a.b[3].c`` form, or ``None`` for the document as a whole
    problem : what is wrong
    """

    def __init__(
        self,
        problem: str,
        *,
        file: str | Path | None = None,
        line: int | None = None,
        path: str | None = None,
    ) -> None:
        super().__init__(problem)
        self.file = file
        self.line = line
        self.path = path

    def _message(self) -> str:
        file = self.file if self.file is not None else "<dict>"
        return _where(file, self.line, self.path) + self.problem


class PreflightError(ApfMavError):
    """The mission, or one vehicle, cannot be flown as it stands.

    ``str()`` is ``file: path: problem`` (each part only when known), e.g.
    ``missions/f.yaml: flight.on_arrival: land refused: f1 and f2 share a column (0.00 m)``.
    """

    def __init__(
        self,
        problem: str,
        *,
        file: str | Path | None = None,
        path: str | None = None,
        vehicle: str | None = None,
    ) -> None:
        super().__init__(problem)
        self.file = file
        self.path = path
        self.vehicle = vehicle

    def _message(self) -> str:
        return _where(self.file, None, self.path) + self.problem


class FlightError(ApfMavError):
    """Something went wrong in the air; ``vehicle`` names the vehicle when one is to blame.

    ``str()`` is ``vehicle f2: problem`` or just ``problem``.
    """

    def __init__(self, problem: str, *, vehicle: str | None = None) -> None:
        super().__init__(problem)
        self.vehicle = vehicle

    def _message(self) -> str:
        return (f"vehicle {self.vehicle}: " if self.vehicle else "") + self.problem


class NotReadyError(FlightError):
    """A vehicle that did not become ready to fly within ``seconds``; ``missing`` says what
    it still lacked, ``said`` the autopilot's own latest reason:
    ``vehicle f1: not ready within 30 s: no armable (PX4: Preflight Fail: …)``."""

    def __init__(
        self,
        vehicle: str,
        seconds: float,
        missing: list[str],
        *,
        said: str | None = None,
        autopilot: str | None = None,
    ) -> None:
        tail = f" ({autopilot or 'autopilot'}: {said})" if said else ""
        super().__init__(
            f"not ready within {seconds:g} s: no {', no '.join(missing)}{tail}", vehicle=vehicle
        )
        self.seconds = seconds
        self.missing = list(missing)
        self.said = said


class FlightTimeoutError(FlightError):
    """Something that did not happen in time.

    ``str()`` is ``vehicle f1: take-off not complete within 40 s (at z = 2.6 m of 6 m)``:
    ``what`` did not complete within ``seconds``; ``detail`` says where things stood.
    """

    def __init__(
        self,
        what: str,
        seconds: float,
        *,
        vehicle: str | None = None,
        detail: str | None = None,
    ) -> None:
        tail = f" ({detail})" if detail else ""
        super().__init__(f"{what} not complete within {seconds:g} s{tail}", vehicle=vehicle)
        self.what = what
        self.seconds = seconds
        self.detail = detail


class CommandError(FlightError):
    """A command the autopilot refused or that failed: ``what`` (``arming``, ``take-off``,
    ``set COM_OF_LOSS_T`` …), MAVSDK's ``reason``, and ``said``, the autopilot's own latest
    words (its STATUSTEXT) where it gave any:
    ``vehicle leader: arming failed: command denied (PX4: Preflight Fail: …)``."""

    def __init__(
        self,
        what: str,
        reason: str,
        *,
        vehicle: str | None = None,
        said: str | None = None,
        autopilot: str | None = None,
    ) -> None:
        tail = f" ({autopilot or 'autopilot'}: {said})" if said else ""
        super().__init__(f"{what} failed: {reason}{tail}", vehicle=vehicle)
        self.what = what
        self.reason = reason
        self.said = said


class UsageError(ApfMavError):
    """A bad command-line argument: ``--plot x.foo: unknown image type (use .png, .pdf …)``."""


class TelemetryError(ApfMavError):
    """A log cannot be written or read; ``str()`` is ``file: problem`` or ``problem``."""

    def __init__(self, problem: str, *, file: str | Path | None = None) -> None:
        super().__init__(problem)
        self.file = file

    def _message(self) -> str:
        return _where(self.file, None, None) + self.problem


class SweepError(ApfMavError):
    """A parameter sweep's spec that does not load, or a sweep that cannot run (no cluster
    to reach, results of another sweep in its directory).

    ``str()`` is ``file:line: key: problem`` (each part only when known), e.g.
    ``sweeps/x.yaml:7: grid.planner.k_obz: unknown key (did you mean 'k_obs'?)``.
    """

    def __init__(
        self,
        problem: str,
        *,
        file: str | Path | None = None,
        line: int | None = None,
        path: str | None = None,
    ) -> None:
        super().__init__(problem)
        self.file = file
        self.line = line
        self.path = path

    def _message(self) -> str:
        return _where(self.file, self.line, self.path) + self.problem
