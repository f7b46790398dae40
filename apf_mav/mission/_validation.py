"""What the mission schema and its loader share: the error type of the schema's own rules,
how a value and a field path are shown in a one-line error."""

from __future__ import annotations

from collections.abc import Iterator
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
    """A value as the user wrote it (YAML-ish), shortened to ``limit`` characters. Only
    what is shown is looked at, without recursion: a list of a million items, or one
    nested a thousand deep, is shown as fast as a short one."""
    text = ""
    for piece in _pieces(value):
        text += piece
        if len(text) > limit:
            break
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _pieces(value: Any) -> Iterator[str]:
    """The text of ``value`` for :func:`show`, piece by piece, in order (the pieces of a
    list or mapping: brackets, separators and its values', as far as they are asked for)."""
    # what is left to show of each list or mapping being shown: text, or a value
    stack: list[Iterator[tuple[bool, Any]]] = [iter([(False, value)])]
    while stack:
        for is_text, item in stack[-1]:
            if is_text:
                yield item
            elif isinstance(item, list | tuple | dict):
                stack.append(_inside(item))
                break
            else:
                yield _scalar(item)
        else:
            stack.pop()


def _inside(value: list[Any] | tuple[Any, ...] | dict[Any, Any]) -> Iterator[tuple[bool, Any]]:
    """A list's or a mapping's pieces for :func:`_pieces`: ``(True, text)``, ``(False, a
    value to show)``."""
    pairs = value.items() if isinstance(value, dict) else ((None, item) for item in value)
    yield True, "{" if isinstance(value, dict) else "["
    for i, (key, item) in enumerate(pairs):
        if i:
            yield True, ", "
        if isinstance(value, dict):
            yield True, f"{key}: "
        yield False, item
    yield True, "}" if isinstance(value, dict) else "]"


def _scalar(value: Any) -> str:
    """A value that is no list or mapping, as :func:`show` writes it."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float):
        return repr(value) if not value.is_integer() or abs(value) >= 1e16 else f"{value:.1f}"
    if isinstance(value, int) and value.bit_length() > _SHOWN_BITS:  # no str(): too long
        return f"an integer of {value.bit_length():,} bits"
    return str(value)


#: An integer longer than this (bits, ~300 digits) is shown by its length: Python refuses
#: to write one of more than 4,300 digits as text, and none is worth reading in an error.
_SHOWN_BITS = 1000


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
