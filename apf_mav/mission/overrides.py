"""Overrides of a mission's fields by dotted path (``planner.k_obs=20``), validated like
the file: ``replay --set`` and the evaluation's variants use them."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol, TypeVar

import yaml

from apf_mav.errors import MissionError
from apf_mav.mission import loader
from apf_mav.mission._validation import Loc, dotted

__all__ = ["apply", "parse_override"]


class Overridable(loader.Loadable, Protocol):
    """A loaded model that can be written back out as data (a mission)."""

    @property
    def source(self) -> Path | None: ...

    def to_dict(self) -> dict[str, Any]: ...


OverridableT = TypeVar("OverridableT", bound=Overridable)


def apply(model: OverridableT, overrides: Mapping[str, Any]) -> OverridableT:
    """A copy of ``model`` with fields replaced by dotted path, validated like the file;
    errors are :class:`MissionError` naming the path."""
    data = model.to_dict()
    label = f"{model.source} (with overrides)" if model.source else "<overrides>"
    for path, value in overrides.items():
        _assign(data, path, value, label)
    return loader.build(type(model), data, file=label, lines=None, source=model.source)


_ANGLE_KEYS = ("distance", "azimuth_deg", "elevation_deg")


def _split_path(text: str) -> Loc:
    """``"vehicles[2].slot.distance"`` -> ``("vehicles", 2, "slot", "distance")``."""
    parts: list[str | int] = []
    for chunk in text.split("."):
        name, *indexes = chunk.split("[")
        if name:
            parts.append(name)
        for index in indexes:
            if not index.endswith("]") or not index[:-1].isdigit():
                raise ValueError(text)
            parts.append(int(index[:-1]))
        if not name and not indexes:
            raise ValueError(text)
    if not parts or not isinstance(parts[0], str):
        raise ValueError(text)
    return tuple(parts)


def _assign(data: dict[str, Any], path: str, value: Any, label: str) -> None:
    try:
        loc = _split_path(path)
    except ValueError:
        raise MissionError(
            f"bad override path {path!r} (expected a.b[3].c)", file=label
        ) from None
    target: Any = data
    for depth, part in enumerate(loc[:-1]):
        here = dotted(loc[: depth + 1])
        if isinstance(part, int):
            if not isinstance(target, list):
                raise MissionError("is not a list", file=label, path=dotted(loc[:depth]))
            if not 0 <= part < len(target):
                raise MissionError(f"no such item ({len(target)} given)", file=label, path=here)
            target = target[part]
        else:
            if not isinstance(target, dict) or part not in target:
                raise MissionError("unknown key", file=label, path=here)
            if target[part] is None:
                target[part] = {}  # e.g. origin: null, then origin.lat=...
            target = target[part]
    last = loc[-1]
    if len(loc) >= 2 and loc[-2] == "slot" and isinstance(target, dict):
        # a slot has one form: setting one replaces the other
        forms = {"offset": _ANGLE_KEYS, **{key: ("offset",) for key in _ANGLE_KEYS}}
        for key in forms.get(str(last), ()):
            target.pop(key, None)
    if isinstance(last, int):
        if not isinstance(target, list) or not 0 <= last < len(target):
            raise MissionError("no such item", file=label, path=dotted(loc))
        target[last] = value
    elif isinstance(target, dict):
        target[last] = value  # an unknown key is refused by validation, with its path
    else:
        raise MissionError("is not a mapping", file=label, path=dotted(loc[:-1]))


def parse_override(text: str) -> tuple[str, Any]:
    """``"planner.k_obs=20"`` -> ``("planner.k_obs", 20)``; the value is read as YAML.

    For ``--set`` options: ``mission.with_overrides(dict(map(parse_override, sets)))``.
    """
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise MissionError(f"bad override {text!r} (expected path=value)", file="<overrides>")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        raise MissionError(
            f"bad override value {raw!r}", file="<overrides>", path=key.strip()
        ) from None
    return key.strip(), value
