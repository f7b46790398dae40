"""The mission-file reference, generated from the schema itself so that it cannot drift:
``python -m apf_mav.mission.reference > docs/mission-reference.md`` (a test checks that the
file in the repository is what this prints).

Every key with its type, default, bounds and meaning, section by section, then the rules
between fields (``apf_mav.mission.schema``) and what flying adds (``check_flyable``).
"""

from __future__ import annotations

import inspect
import sys
import types
import typing
from typing import Any, Literal

from annotated_types import Ge, Gt, Le, Lt, MaxLen, MinLen
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from apf_mav.mission import checks, schema
from apf_mav.mission.schema import Mission
from apf_mav.planner.config import MAX_DISTANCE, Bounds

__all__ = ["reference_markdown"]

_TITLE = "# Mission file reference"


def _type(annotation: Any) -> str:
    """A field's type as the file writes it."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Annotated:
        return _type(args[0])
    if origin in (typing.Union, types.UnionType):
        parts = [_type(a) for a in args if a is not type(None)]
        text = " or ".join(parts)
        return f"{text} or null" if type(None) in args else text
    if origin is Literal:
        return " \\| ".join(f"`{a}`" for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_type(args[0])}"
        return f"[{', '.join(_type(a) for a in args)}]"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "mapping"
    return {float: "number", int: "integer", str: "string", bool: "true / false"}.get(
        annotation, str(annotation)
    )


def _bounds(info: FieldInfo) -> str:
    out: list[str] = []
    metadata = (*info.metadata, *_own_bounds(info.annotation))
    floor = any(isinstance(m, Bounds) and m.low is not None for m in metadata)
    for m in metadata:
        if isinstance(m, Gt | Ge) and floor:
            continue  # "> 0, ≥ 0.001 m" says no more than "≥ 0.001 m"
        if isinstance(m, Gt):
            out.append(f"> {m.gt}")
        elif isinstance(m, Ge):
            out.append(f"≥ {m.ge}")
        elif isinstance(m, Lt):
            out.append(f"< {m.lt}")
        elif isinstance(m, Le):
            out.append(f"≤ {m.le}")
        elif isinstance(m, MinLen):
            out.append(f"at least {m.min_length} long" if m.min_length > 1 else "not empty")
        elif isinstance(m, MaxLen):
            out.append(f"at most {m.max_length} long")
        elif isinstance(m, Bounds):
            out.append(m.describe())
    return ", ".join(out)


def _own_bounds(annotation: Any) -> list[Bounds]:
    """The :class:`Bounds` of a field's type, through ``| None`` (not into vectors, whose
    coordinates the introduction bounds)."""
    if typing.get_origin(annotation) is typing.Annotated:
        return [m for m in annotation.__metadata__ if isinstance(m, Bounds)]
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        return [b for arg in typing.get_args(annotation) for b in _own_bounds(arg)]
    return []


def _default(info: FieldInfo) -> str:
    if info.is_required():
        return "required"
    value = (
        info.default_factory()  # type: ignore[call-arg]
        if info.default_factory is not None
        else info.default
    )
    if value is PydanticUndefined:
        return "required"
    if isinstance(value, BaseModel):
        return "see below"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"`{value}`"


def _model(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _model(arg)
        if found is not None:
            return found
    return None


def _is_list(annotation: Any) -> bool:
    if typing.get_origin(annotation) is tuple:
        args = typing.get_args(annotation)
        return len(args) == 2 and args[1] is Ellipsis
    return any(_is_list(a) for a in typing.get_args(annotation))


def _section(model: type[BaseModel], path: str, out: list[str], seen: set[str]) -> None:
    title = path or "top level"
    out += ["", f"## `{title}`", "", inspect.cleandoc(model.__doc__ or "").split("\n\n")[0], ""]
    out += ["| key | type | default | bounds | meaning |", "|---|---|---|---|---|"]
    nested: list[tuple[type[BaseModel], str]] = []
    for name, info in model.model_fields.items():
        key = info.alias or name
        annotation = info.annotation
        meaning = (info.description or "").replace("|", "\\|")
        out.append(
            f"| `{key}` | {_type(annotation)} | {_default(info)} | {_bounds(info)} | {meaning} |"
        )
        sub = _model(annotation)
        if sub is not None:
            child = f"{path}.{key}" if path else key
            if _is_list(annotation):
                child += "[]"
            if sub.__name__ not in seen:
                seen.add(sub.__name__)
                nested.append((sub, child))
    for sub, child in nested:
        _section(sub, child, out, seen)


def _rules(doc: str, heading: str) -> list[str]:
    """The numbered rules of a module docstring (the lines from the first "1." on)."""
    lines = inspect.cleandoc(doc).splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith("1."))
    body: list[str] = []
    for line in lines[start:]:
        if not line.strip():
            break
        body.append(line)
    return ["", heading, "", *body]


def reference_markdown() -> str:
    """The whole reference, as Markdown."""
    out = [
        _TITLE,
        "",
        "Generated from the schema (`python -m apf_mav.mission.reference`); do not edit by",
        "hand. Positions are ENU metres at `origin` (x east, y north, z up); angles are in",
        f"degrees. Every coordinate (and slot offset) is within ±{MAX_DISTANCE:g} m. Unknown",
        "keys are errors; every error names the file, the line and the key.",
    ]
    _section(Mission, "", out, {"Mission"})
    out += _rules(schema.__doc__ or "", "## Checked when loading")
    out += _rules(checks.__doc__ or "", "## Checked before flying (`apf-mav check`, `apf-mav fly`)")
    return "\n".join(out).rstrip() + "\n"


if __name__ == "__main__":
    sys.stdout.write(reference_markdown())
