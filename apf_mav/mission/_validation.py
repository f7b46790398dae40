"""What the mission schema and its loader share: the error type of the schema's own rules,
how a value and a field path are shown in a one-line error."""

from __future__ import annotations

from typing import Any

from pydantic_core import PydanticCustomError

__all__ = ["RULE", "SUPPORTED_VERSION", "Loc", "dotted", "rule", "show"]

#: The mission file format this apf_mav reads.
SUPPORTED_VERSION = 1

#: A field path: ``("vehicles", 2, "slot", "distance")``.
Loc = tuple[str | int, ...]

#: The pydantic error type of the schema's own rules. Their errors carry their message and,
#: in ``ctx["at"]``, the path below the model that raised them.
RULE = "apf_mav_rule"


def rule(problem: str, *at: str | int) -> PydanticCustomError:
    """A rule's error: ``problem``, at ``at`` below the model that raises it."""
    return PydanticCustomError(RULE, "{problem}", {"problem": problem, "at": tuple(at)})


def show(value: Any, limit: int = 40) -> str:
    """A value as the user wrote it (YAML-ish), shortened to ``limit`` characters."""
    if value is None:
        text = "null"
    elif isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = repr(value)
    elif isinstance(value, float):
        text = repr(value) if not value.is_integer() or abs(value) >= 1e16 else f"{value:.1f}"
    elif isinstance(value, list | tuple):
        text = "[" + ", ".join(show(v, limit) for v in value) + "]"
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{k}: {show(v, limit)}" for k, v in value.items()) + "}"
    else:
        text = str(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def dotted(loc: Loc) -> str:
    """``("vehicles", 2, "slot", "distance")`` -> ``"vehicles[2].slot.distance"``."""
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        elif isinstance(part, str) and part.isidentifier():
            text += f".{part}" if text else part
        else:  # a key no schema has: shown quoted, so that the path stays one line
            text += f"[{part!r}]"
    return text
