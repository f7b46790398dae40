"""The little of a mission file the mock needs (the format is in docs/design.md §3), read
with PyYAML.

``origin``, ``ground``, ``vehicles[*].system_id / start / home``, ``obstacles`` and
``planner.vehicle_radius``; the other fields are not checked (the mission's own validator
lives in apf_mav, which the mock does not import). A file the mock cannot use is one
:class:`MissionError` line in apf-mav's format, ``FILE:LINE: field.path: problem``::

    m.yaml:24: obstacles[0].heigth: unknown key (did you mean 'height'?)
    m.yaml:13: vehicles[1].system_id: must be an integer (got 'two')
    nope.yaml: no such file

The line is the YAML node's (the key's, for a field): the document is composed with
PyYAML's ``SafeLoader`` to keep the marks. Keys are checked in the mappings the mock reads
(the top level, ``origin``, each vehicle, each obstacle, ``planner``), against the field
names of the mission format, with a suggestion for a near miss; so are duplicate keys and
non-finite numbers anywhere.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from sitl_mock.ports import MockFleetError
from sitl_mock.referee import Obstacle

__all__ = [
    "DEFAULT_ORIGIN",
    "DEFAULT_SPACING",
    "KNOWN_KEYS",
    "MissionError",
    "MockMission",
    "MockVehicleSpec",
    "default_layout",
    "fleet_layout",
    "load_mission",
]

DEFAULT_ORIGIN = (47.397742, 8.545594, 488.0)
#: Without a mission, vehicles stand in a row along east, this many metres apart.
DEFAULT_SPACING = 5.0

#: The field names of the mission format in the mappings the mock reads, in the schema's
#: order (the "did you mean" suggestion takes the first close one). tests/sitl_mock checks
#: them against apf_mav's schema.
KNOWN_KEYS: dict[str, tuple[str, ...]] = {
    "mission": (
        "version", "name", "origin", "ground", "goal", "vehicles", "obstacles", "planner",
        "flight",
    ),
    "origin": ("lat", "lon", "alt"),
    "vehicle": ("id", "role", "start", "home", "slot", "system_id", "connection"),
    "obstacle": ("type", "center", "radius", "height"),
    "planner": (
        "method", "k_att", "k_obs", "k_rep", "rho_0", "rho_rep0", "step", "reach_exponent",
        "u_min", "goal_tolerance", "slot_tolerance", "vehicle_radius", "max_steps",
        "escape_distance", "trap_window", "trap_ratio", "reach_cap", "goal_line_of_sight",
        "progress_detector", "follower_slot_progress", "follower_still_slot",
        "tangent_escape", "cap_repulsion", "follower_reach_floor", "narrow_slots",
        "narrow_together", "follower_catch_up", "catch_up_past_obstacles", "climb_over",
        "bounded_reach", "follower_short_escape", "collision_guard",
    ),
}  # fmt: skip

#: A field path: ``("vehicles", 2, "start")``.
Loc = tuple[str | int, ...]


class MissionError(ValueError):
    """A mission file the mock cannot use; ``str()`` is ``file:line: path: problem``, the
    parts not known left out.

    Attributes
    ----------
    file : the mission file
    line : 1-based line in the file, where YAML gives one
    path : the field path in ``a.b[3].c`` form, or None for the document as a whole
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
        self.problem = problem
        self.file = file
        self.line = line
        self.path = path
        head = "" if file is None else (str(file) if line is None else f"{file}:{line}")
        super().__init__("".join(f"{p}: " for p in (head, path) if p) + problem)


@dataclass(frozen=True)
class MockVehicleSpec:
    system_id: int
    home_enu: tuple[float, float, float]


@dataclass(frozen=True)
class MockMission:
    origin: tuple[float, float, float]
    vehicles: tuple[MockVehicleSpec, ...]
    obstacles: tuple[Obstacle, ...] = ()
    vehicle_radius: float = 0.2


def default_layout(count: int, origin: tuple[float, float, float] = DEFAULT_ORIGIN) -> MockMission:
    """``count`` vehicles, system ids 1..count, homes in a row east of ``origin``."""
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    specs = tuple(
        MockVehicleSpec(s, (DEFAULT_SPACING * (s - 1), 0.0, 0.0)) for s in range(1, count + 1)
    )
    return MockMission(origin, specs)


def load_mission(path: str | Path) -> MockMission:
    """Read the fields the mock needs from a mission YAML file.

    Raises
    ------
    MissionError : the file cannot be read, is not YAML, or a field the mock reads is wrong.
    """
    file = Path(path)
    node, data = _parse(_read(file), file)
    return _Reader(file, _Lines(node)).mission(data)


def fleet_layout(count: int | None, mission: str | Path | MockMission | None) -> MockMission:
    """The vehicles of a fleet started with ``count`` and/or ``mission`` (a path or a mission):
    the mission's, or ``count`` in a row (1 without either)."""
    if mission is None:
        return default_layout(count or 1)
    m = mission if isinstance(mission, MockMission) else load_mission(mission)
    if count is not None and count != len(m.vehicles):
        raise MockFleetError(f"count={count} but the mission has {len(m.vehicles)} vehicles")
    return m


# ----------------------------------------------------------------------------------------
# The document: readable, YAML, one document, no duplicate keys


def _read(file: Path) -> str:
    try:
        return file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError("no such file", file=file) from None
    except IsADirectoryError:
        raise MissionError("is a directory, not a mission file", file=file) from None
    except PermissionError:
        raise MissionError("permission denied", file=file) from None
    except UnicodeDecodeError as exc:
        raise MissionError(f"not UTF-8 text (byte {exc.start})", file=file) from None
    except OSError as exc:
        raise MissionError(f"cannot read: {exc.strerror or exc}", file=file) from None


def _parse(text: str, file: Path) -> tuple[yaml.Node, Any]:
    """The document's node tree (for the lines) and its data."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = exc.problem or exc.context or "invalid YAML"
        if exc.context and exc.problem and exc.context.startswith("while "):
            started = exc.context_mark
            since = f" started on line {started.line + 1}" if started is not None else ""
            problem = f"{exc.problem} ({exc.context}{since})"
        elif exc.context and exc.problem:
            problem = f"{exc.context}, {exc.problem}"
        raise MissionError(f"invalid YAML: {problem}", file=file, line=line) from None
    except yaml.YAMLError as exc:
        raise MissionError(f"invalid YAML: {exc}", file=file) from None
    except RecursionError:
        raise MissionError("invalid YAML: nested too deeply", file=file) from None
    finally:
        loader.dispose()
    if node is None:
        raise MissionError("empty file: expected a mission (version: 1, name, ...)", file=file)
    try:
        _no_duplicate_keys(node, (), file, frozenset())
    except RecursionError:
        raise MissionError("nested too deeply", file=file) from None
    return node, data


def _no_duplicate_keys(node: yaml.Node, loc: Loc, file: Path, ancestors: frozenset[int]) -> None:
    if id(node) in ancestors:
        raise MissionError(
            "contains itself (a recursive YAML alias)",
            file=file, line=node.start_mark.line + 1, path=_dotted(loc) or None,
        )  # fmt: skip
    ancestors = ancestors | {id(node)}
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for key, value in node.value:
            if isinstance(key, yaml.ScalarNode) and key.tag != "tag:yaml.org,2002:merge":
                line = key.start_mark.line + 1
                if key.value in seen:
                    raise MissionError(
                        f"duplicate key {key.value!r} (first on line {seen[key.value]})",
                        file=file, line=line, path=_dotted(loc) or None,
                    )  # fmt: skip
                seen[key.value] = line
                _no_duplicate_keys(value, (*loc, key.value), file, ancestors)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _no_duplicate_keys(item, (*loc, i), file, ancestors)


class _Lines:
    """Maps a field path to the line of the YAML node it came from (1-based): a field's
    key, a list item's first line; for a field that is not there, the line of the deepest
    part that is."""

    def __init__(self, root: yaml.Node) -> None:
        self.root = root

    def __call__(self, loc: Loc) -> int:
        node = self.root
        line = node.start_mark.line + 1
        for part in loc:
            if isinstance(node, yaml.MappingNode):
                for key, value in node.value:
                    if isinstance(key, yaml.ScalarNode) and key.value == str(part):
                        line, node = key.start_mark.line + 1, value
                        break
                else:
                    return line
            elif isinstance(node, yaml.SequenceNode) and isinstance(part, int):
                if not 0 <= part < len(node.value):
                    return line
                node = node.value[part]
                line = node.start_mark.line + 1
            else:
                return line
        return line


# ----------------------------------------------------------------------------------------
# The fields the mock reads


class _Reader:
    """Reads the mock's fields from a document's data; every failure names its line."""

    def __init__(self, file: Path, lines: _Lines) -> None:
        self.file = file
        self.lines = lines

    def fail(self, problem: str, loc: Loc = ()) -> MissionError:
        return MissionError(
            problem, file=self.file, line=self.lines(loc), path=_dotted(loc) or None
        )

    def mission(self, doc: Any) -> MockMission:
        if not isinstance(doc, Mapping):
            raise self.fail(
                "the top level must be a mapping (version: 1, name, goal, vehicles, ...), "
                f"got {_kind(doc)}"
            )
        try:
            for loc, value in _leaves(doc, (), frozenset()):
                if isinstance(value, float) and not math.isfinite(value):
                    raise self.fail(f"must be a finite number (got {value})", loc)
        except _SelfContainingError as exc:
            raise self.fail("contains itself", exc.loc) from None
        except RecursionError:
            raise self.fail("nested too deeply") from None
        self.keys(doc, (), "mission")
        origin = DEFAULT_ORIGIN
        if doc.get("origin") is not None:
            o = self.mapping(doc["origin"], ("origin",), "origin")
            origin = (
                self.number(o, ("origin", "lat"), ge=-90, le=90),
                self.number(o, ("origin", "lon"), ge=-180, le=180),
                self.number(o, ("origin", "alt")),
            )
        ground = 0.0
        if doc.get("ground") is not None:
            ground = self.number(doc, ("ground",))
        vehicles = self.items(doc, ("vehicles",), required=True)
        specs: list[MockVehicleSpec] = []
        seen: dict[int, int] = {}
        for i, item in enumerate(vehicles):
            at: Loc = ("vehicles", i)
            v = self.mapping(item, at, "vehicle")
            sid = self.integer(v, (*at, "system_id"), ge=1, le=255, default=i + 1)
            if sid in seen:
                raise self.fail(
                    f"duplicate system id {sid} (also vehicles[{seen[sid]}])", (*at, "system_id")
                )
            seen[sid] = i
            start = self.vector(v, (*at, "start"), 3)
            home = start[:2] if v.get("home") is None else self.vector(v, (*at, "home"), 2)
            specs.append(MockVehicleSpec(sid, (home[0], home[1], ground)))
        obstacles: list[Obstacle] = []
        for i, item in enumerate(self.items(doc, ("obstacles",), required=False)):
            at = ("obstacles", i)
            ob = self.mapping(item, at, "obstacle")
            kind = self.required(ob, (*at, "type"))
            if kind not in ("cylinder", "cone"):
                raise self.fail(f"must be 'cylinder' or 'cone' (got {_show(kind)})", (*at, "type"))
            c = self.vector(ob, (*at, "center"), 2)
            r = self.number(ob, (*at, "radius"), gt=0)
            h = self.number(ob, (*at, "height"), gt=0)
            obstacles.append(Obstacle(str(kind), (c[0], c[1]), r, h))
        radius = 0.2
        if doc.get("planner") is not None:
            planner = self.mapping(doc["planner"], ("planner",), "planner")
            if planner.get("vehicle_radius") is not None:
                radius = self.number(planner, ("planner", "vehicle_radius"), gt=0)
        return MockMission(origin, tuple(specs), tuple(obstacles), radius)

    # -- one field each -------------------------------------------------------------------
    def keys(self, m: Mapping[Any, Any], loc: Loc, kind: str) -> None:
        """Every key of ``m`` is a field of ``kind``; a near miss gets a suggestion."""
        known = KNOWN_KEYS[kind]
        for key in m:
            if key not in known:
                close = difflib.get_close_matches(str(key), known, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise self.fail(
                    f"unknown key{hint}", (*loc, key if isinstance(key, str) else str(key))
                )

    def mapping(self, value: Any, loc: Loc, kind: str) -> Mapping[Any, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(f"must be a mapping (got {_show(value)})", loc)
        self.keys(value, loc, kind)
        return value

    def required(self, m: Mapping[Any, Any], loc: Loc) -> Any:
        if loc[-1] not in m:
            raise self.fail("is required", loc)
        return m[loc[-1]]

    def items(self, m: Mapping[Any, Any], loc: Loc, *, required: bool) -> list[Any]:
        if loc[-1] not in m and not required:
            return []
        value = self.required(m, loc)
        if value is None and not required:
            return []
        if not isinstance(value, list):
            raise self.fail(f"must be a list (got {_show(value)})", loc)
        if required and not value:
            raise self.fail("needs at least 1 item", loc)
        return value

    def number(self, m: Mapping[Any, Any], loc: Loc, **bounds: float) -> float:
        """The field at ``loc`` (the last part a key of ``m``): a number, within ``bounds``."""
        return self.a_number(self.required(m, loc), loc, **bounds)

    def a_number(
        self,
        value: Any,
        loc: Loc,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(f"must be a number (got {_show(value)})", loc)
        self.bounds(value, loc, gt=gt, ge=ge, le=le)
        return float(value)

    def integer(self, m: Mapping[Any, Any], loc: Loc, *, ge: int, le: int, default: int) -> int:
        value = m.get(loc[-1], default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(f"must be an integer (got {_show(value)})", loc)
        self.bounds(value, loc, ge=ge, le=le)
        return value

    def bounds(
        self,
        value: float,
        loc: Loc,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
    ) -> None:
        for bound, op in ((gt, ">"), (ge, ">="), (le, "<=")):
            if bound is None:
                continue
            ok = value > bound if op == ">" else value >= bound if op == ">=" else value <= bound
            if not ok:
                raise self.fail(f"must be {op} {bound:g} (got {_show(value)})", loc)

    def vector(self, m: Mapping[Any, Any], loc: Loc, n: int) -> list[float]:
        value = self.required(m, loc)
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(f"must be a list of {n} numbers (got {_show(value)})", loc)
        return [self.a_number(x, (*loc, i)) for i, x in enumerate(value)]


# ----------------------------------------------------------------------------------------
# Showing values and paths as apf-mav does


def _show(value: Any, limit: int = 40) -> str:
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
        text = "[" + ", ".join(_show(v, limit) for v in value) + "]"
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{k}: {_show(v, limit)}" for k, v in value.items()) + "}"
    else:
        text = str(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _dotted(loc: Loc) -> str:
    """``("vehicles", 2, "start")`` -> ``"vehicles[2].start"``."""
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        elif part.isidentifier():
            text += f".{part}" if text else part
        else:  # a key no schema has: shown quoted, so that the path stays one line
            text += f"[{part!r}]"
    return text


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, str):
        return "a string"
    return f"{type(value).__name__} {_show(value)}"


class _SelfContainingError(Exception):
    def __init__(self, loc: Loc) -> None:
        self.loc = loc


def _leaves(data: Any, loc: Loc, ancestors: frozenset[int]) -> Iterator[tuple[Loc, Any]]:
    """Every scalar in ``data`` with its path; a container inside itself is refused."""
    if isinstance(data, Mapping | list):
        if id(data) in ancestors:
            raise _SelfContainingError(loc)
        ancestors = ancestors | {id(data)}
    if isinstance(data, Mapping):
        for key, value in data.items():
            yield from _leaves(value, (*loc, key if isinstance(key, str) else str(key)), ancestors)
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield from _leaves(value, (*loc, i), ancestors)
    else:
        yield loc, data
