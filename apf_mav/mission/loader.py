"""Loading mission files: text → YAML node tree and data → a validated model, every
failure one :class:`~apf_mav.errors.MissionError` line naming the file, the line (where
YAML gives one), the field path and the problem::

    missions/x.yaml:14: vehicles[2].slot.distance: must be > 0 (got -3.0)

The functions take the model class to build (:class:`~apf_mav.mission.schema.Mission`),
so the schema can call them without this module importing it.
"""

from __future__ import annotations

import difflib
import math
import re
import sys
import types
import typing
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, Protocol, Self, TypeVar

import numpy as np
import yaml
from pydantic import BaseModel, ValidationError

from apf_mav.errors import MissionError
from apf_mav.files import MAX_TEXT_BYTES, regular_file
from apf_mav.mission._validation import RULE, SUPPORTED_VERSION, Loc, dotted, show

__all__ = ["Lines", "build", "dump_yaml", "load_yaml", "thaw"]


class Loadable(Protocol):
    """A model the loader can build: validated strictly, told where it came from."""

    _source: Path | None

    @classmethod
    def model_validate(cls, obj: Any, *, strict: bool | None = None) -> Self: ...


M = TypeVar("M", bound=Loadable)


def load_yaml(model: type[M], path: Path) -> M:
    """Read and validate the mission file ``path`` as ``model``."""
    node, data = _parse(_read(path), path)
    return build(model, data, file=path, lines=Lines(node), source=path)


def _read(path: Path) -> str:
    return read_text(path, "a mission file", lambda problem: MissionError(problem, file=path))


def read_text(path: Path, what: str, fail: Callable[[str], Exception]) -> str:
    """The UTF-8 text of ``path`` (``what`` it should be, e.g. "a sweep spec"), or the
    error ``fail`` makes of the problem, in one line: before it is opened, what
    :func:`~apf_mav.files.regular_file` refuses (no such file, a directory, a FIFO or a
    device, larger than :data:`~apf_mav.files.MAX_TEXT_BYTES`); then permission denied,
    not UTF-8 (at which byte), or why else it cannot be read."""
    regular_file(path, what, fail, max_bytes=MAX_TEXT_BYTES)
    try:
        return path.read_text(encoding="utf-8")
    except PermissionError:
        raise fail("permission denied") from None
    except UnicodeDecodeError as exc:
        raise fail(f"not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise fail(f"cannot read: {exc.strerror or exc}") from None


def _parse(text: str, path: Path) -> tuple[yaml.Node | None, Any]:
    def fail(problem: str, line: int, loc: Loc) -> MissionError:
        return MissionError(problem, file=path, line=line, path=dotted(loc) or None)

    try:
        loader = yaml.SafeLoader(text)  # refuses control characters right away
        try:
            node = loader.get_single_node()
            if node is not None:
                _no_alias_bomb(node, path)
                for _ in walk_nodes(node, fail, merges=True):  # before ``<<:`` merges keys in
                    pass
            data = construct(loader, node, fail) if node is not None else None
        finally:
            loader.dispose()
    except yaml.reader.ReaderError as exc:
        raise MissionError(
            f"invalid YAML: {_unacceptable(exc.character, exc.reason)}",
            file=path, line=text.count("\n", 0, exc.position) + 1,
        ) from None  # fmt: skip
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
        raise MissionError(f"invalid YAML: {problem}", file=path, line=line) from None
    except yaml.YAMLError as exc:
        raise MissionError(f"invalid YAML: {exc}", file=path) from None
    except RecursionError:
        raise MissionError("invalid YAML: nested too deeply", file=path) from None
    if node is None:
        raise MissionError("empty file: expected a mission (version: 1, name, ...)", file=path)
    return node, data


def construct(
    loader: yaml.SafeLoader, node: yaml.Node, fail: Callable[[str, int, Loc], Exception]
) -> Any:
    """``loader``'s data of the document ``node``. A scalar construction cannot read (an
    explicit ``!!float abc``, an integer of more digits than Python converts) is raised as
    what ``fail`` makes of :func:`scalar_problem`, its line and its path."""
    try:
        return loader.construct_document(node)
    except (ValueError, TypeError, OverflowError):
        pass  # a scalar that is not what its tag says: found below, on the tree
    for scalar, loc in walk_nodes(node, fail, merges=True):
        problem = scalar_problem(scalar)
        if problem is not None:
            raise fail(problem, scalar.start_mark.line + 1, loc)
    raise fail("invalid YAML: a value cannot be read", node.start_mark.line + 1, ())


_PROBE = yaml.SafeLoader("")  # a constructor for single scalars; never given a document


def scalar_problem(node: yaml.Node) -> str | None:
    """Why YAML's safe construction cannot read the scalar ``node`` as its tag says (None:
    it can, or ``node`` is no scalar)."""
    build = _PROBE.yaml_constructors.get(node.tag)
    if not isinstance(node, yaml.ScalarNode) or build is None:
        return None
    try:
        build(_PROBE, node)
    except (ValueError, TypeError, OverflowError) as exc:
        kind = node.tag.rsplit(":", 1)[-1]
        if kind == "int" and len(node.value) > sys.get_int_max_str_digits() > 0:
            return (
                f"invalid YAML: an integer of {len(node.value):,} digits (Python reads "
                f"{sys.get_int_max_str_digits():,} at most)"
            )
        text = node.value if len(node.value) <= 40 else f"{node.value[:37]}..."
        reason = str(exc).split(";")[0].split(":")[0]
        return f"invalid YAML: cannot read {text!r} as {kind} ({reason})"
    return None


#: The most values a mission may stand for with its aliases followed (in a file; in data,
#: a list or mapping given in several places counted in each): a mission with a thousand
#: obstacles has some fifteen thousand; more is an alias bomb ("billion laughs"), which
#: would take the checks below forever.
MAX_NODES = 1_000_000

#: The problem of a mission over MAX_NODES (a file's is an ``invalid YAML:`` one).
ALIAS_BOMB = f"its aliases expand it to more than {MAX_NODES:,} values (an alias bomb?)"


def _no_alias_bomb(root: yaml.Node, path: Path) -> None:
    """Refuse a document whose aliases expand it beyond MAX_NODES nodes."""
    if _expanded(root, node_parts) > MAX_NODES:
        raise MissionError(f"invalid YAML: {ALIAS_BOMB}", file=path)


def alias_bomb(root: yaml.Node) -> yaml.Node | None:
    """Where the aliases of the tree ``root`` (``<<:`` merges too) expand it beyond
    MAX_NODES values, before construction does: the innermost node that stands for more
    (none of its parts does), or None; in time linear in its distinct nodes."""
    sizes: dict[int, int] = {}
    if _expanded(root, node_parts, sizes) <= MAX_NODES:
        return None
    node, seen = root, {id(root)}
    while True:
        over = [part for part in node_parts(node)
                if sizes.get(id(part), 0) > MAX_NODES and id(part) not in seen]  # fmt: skip
        if not over:
            return node
        node = over[0]
        seen.add(id(node))


def node_parts(node: yaml.Node) -> list[yaml.Node]:
    """What is right below ``node``: a mapping's keys and values (a ``<<:`` merge key and
    what it merges in too), a list's items."""
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return list(node.value) if isinstance(node, yaml.SequenceNode) else []


def _expanded(
    root: Any, below: Callable[[Any], list[Any]], sizes: dict[int, int] | None = None
) -> int:
    """How many values ``root`` stands for (itself and all ``below`` it, a part standing in
    several places counted in each), at most MAX_NODES + 1, in time linear in its distinct
    parts (each part's count is taken once, and left in ``sizes`` by its ``id``)."""
    sizes = {} if sizes is None else sizes
    active: set[int] = set()

    def size(node: Any) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if key in active:
            return 1  # a part inside itself: walk_nodes and _leaves name it
        active.add(key)
        total = 1 + sum(size(part) for part in below(node))
        active.discard(key)
        sizes[key] = total = min(total, MAX_NODES + 1)
        return total

    return size(root)


def _unacceptable(code: int, reason: str) -> str:
    """The problem of a character YAML refuses (a control character), and its fix."""
    escape = f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"
    return (
        f"unacceptable character U+{code:04X} ({reason}; in a double-quoted string write "
        f"it as {escape})"
    )


def walk_nodes(
    root: yaml.Node,
    fail: Callable[[str, int, Loc], Exception],
    *,
    names: bool = False,
    keys_first: bool = False,
    merges: bool = False,
) -> Iterator[tuple[yaml.Node, Loc]]:
    """Every node of the tree ``root`` once (not again through an alias), parents first, in
    the file's order, with its path; without recursion. Raises what ``fail`` makes of the
    problem, its line and path for a node inside itself (a recursive alias) and a key twice
    in a mapping (a ``<<:`` merge key is not checked, and not followed unless ``merges``;
    a key it merges in is not one of the mapping's own, which override it; a list or
    mapping as a key, which construction refuses, is passed over), and with ``names`` for
    a key that is not a name. ``keys_first``: all of a mapping's keys are checked before
    anything below it, not each just before its value. ``merges``: what a ``<<:`` merge
    key merges in is walked too, where it stands, at the mapping's path."""
    walking: set[int] = set()  # the nodes being walked: one met again contains itself
    done: set[int] = set()

    def below(node: yaml.Node, loc: Loc) -> Iterator[tuple[yaml.Node, Loc]]:
        if isinstance(node, yaml.SequenceNode):
            yield from ((item, (*loc, i)) for i, item in enumerate(node.value))
        seen: dict[str, int] = {}
        for key, value in node.value if isinstance(node, yaml.MappingNode) else ():
            line = key.start_mark.line + 1
            scalar = isinstance(key, yaml.ScalarNode)
            if key.tag == "tag:yaml.org,2002:merge":
                if merges:
                    yield value, loc
                continue
            if names and (not scalar or key.tag != "tag:yaml.org,2002:str"):
                got = key.value[:40] if scalar else "a list or mapping"
                raise fail(f"a key must be a name (got {got or 'null'})", line, loc)
            if scalar and key.value in seen:
                problem = f"duplicate key {key.value!r} (first on line {seen[key.value]})"
                raise fail(problem, line, loc)
            if scalar:
                seen[key.value] = line
                yield value, (*loc, key.value)

    # (a node's id, the nodes below it left to walk); the root is below none (id 0)
    stack: list[tuple[int, Iterator[tuple[yaml.Node, Loc]]]] = [(0, iter([(root, ())]))]
    while stack:
        for node, loc in stack[-1][1]:
            if id(node) in walking:
                line = node.start_mark.line + 1
                raise fail("contains itself (a recursive YAML alias)", line, loc)
            if id(node) not in done:
                break
        else:
            walking.discard(stack[-1][0])
            done.add(stack.pop()[0])
            continue
        walking.add(id(node))
        stack.append((id(node), iter(list(below(node, loc))) if keys_first else below(node, loc)))
        yield node, loc


class Lines:
    """Maps a field path to the line of the YAML node it came from (1-based)."""

    def __init__(self, root: yaml.Node | None) -> None:
        self.root = root

    def __call__(self, loc: Loc) -> int | None:
        node = self.root
        if node is None:
            return None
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


def build(
    model: type[M],
    data: Any,
    *,
    file: str | Path | None,
    lines: Lines | None,
    source: Path | None,
) -> M:
    """Validate ``data`` (as YAML would give it) as ``model``; ``file`` and ``lines`` say
    where it came from for the error, ``source`` is remembered on the result."""
    def fail(problem: str, loc: Loc = ()) -> MissionError:
        line = lines(loc) if lines is not None else None
        return MissionError(problem, file=file, line=line, path=dotted(loc) or None)

    if not isinstance(data, Mapping):
        raise fail(
            "the top level must be a mapping (version: 1, name, goal, vehicles, ...), "
            f"got {_kind(data)}"
        )
    if "version" not in data:
        raise fail(f"is required (version: {SUPPORTED_VERSION})", ("version",))
    version = data["version"]
    if type(version) is not int or version != SUPPORTED_VERSION:
        raise fail(
            f"unsupported version {show(version)} (this apf_mav reads version "
            f"{SUPPORTED_VERSION})",
            ("version",),
        )
    try:
        if _expanded(data, _parts) > MAX_NODES:  # the same lists over and over: a bomb
            raise fail(ALIAS_BOMB)
        for loc, value in _leaves(data, (), frozenset()):
            if isinstance(value, float) and not math.isfinite(value):
                raise fail(f"must be a finite number (got {value})", loc)
        frozen = _freeze(data)
    except _SelfContainingError as exc:
        raise fail("contains itself", exc.loc) from None
    except RecursionError:
        raise fail("nested too deeply") from None
    try:
        mission = model.model_validate(frozen, strict=True)
    except ValidationError as exc:
        loc, error = _first(exc, lines)
        raise fail(_problem(error, loc, model), loc) from None
    mission._source = source
    return mission


def _first(exc: ValidationError, lines: Lines | None) -> tuple[Loc, Any]:
    """The error to report: the first in the file; a misspelt key before the one it hides."""
    errors = [(_full_loc(e), e) for e in exc.errors()]
    misspelt = {loc[:-1] for loc, e in errors if e["type"] == "extra_forbidden"}
    # pydantic also calls a list whose only item is bad too short: the item's error says why
    inside = {loc[:n] for loc, _ in errors for n in range(len(loc))}

    def rank(item: tuple[Loc, Any]) -> tuple[int, float]:
        loc, error = item
        if error["type"] == "missing" and loc[:-1] in misspelt:
            return (1, 0)  # "unknown key 'heigth' (did you mean 'height'?)" says more
        if error["type"] == "too_short" and loc in inside:
            return (1, 0)
        line = lines(loc) if lines is not None else None
        return (0, line or 0)

    return min(errors, key=rank)  # min is stable: pydantic's order breaks ties


def _full_loc(error: Any) -> Loc:
    loc: Loc = tuple(error["loc"])
    if error["type"] == RULE:
        loc = (*loc, *error["ctx"]["at"])
    return loc


def _problem(error: Any, loc: Loc, root: type[Any]) -> str:
    """One pydantic error as a short problem statement, the value the user gave included."""
    kind: str = error["type"]
    ctx: dict[str, Any] = error.get("ctx") or {}
    got = f"(got {show(error.get('input'))})"
    if kind == RULE:
        return str(ctx["problem"])
    if kind == "missing":
        return "is required"
    if kind == "extra_forbidden":
        known = _known_keys(root, loc[:-1])
        close = difflib.get_close_matches(str(loc[-1]), known, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return f"unknown key{hint}"
    simple = {
        "float_type": "must be a number",
        "float_parsing": "must be a number",
        "int_type": "must be an integer",
        "int_parsing": "must be an integer",
        "int_from_float": "must be an integer",
        "string_type": "must be a string",
        "bool_type": "must be true or false",
        "bool_parsing": "must be true or false",
        "model_type": "must be a mapping",
        "model_attributes_type": "must be a mapping",
        "dict_type": "must be a mapping",
        "tuple_type": "must be a list",
        "list_type": "must be a list",
        "finite_number": "must be a finite number",
    }
    if kind in ("float_type", "float_parsing") and isinstance(error.get("input"), str):
        return f"{simple[kind]} {got}{_number_as_text(error['input'])}"
    if kind in simple:
        return f"{simple[kind]} {got}"
    bounds = {
        "greater_than": ("gt", ">"),
        "greater_than_equal": ("ge", ">="),
        "less_than": ("lt", "<"),
        "less_than_equal": ("le", "<="),
    }
    if kind in bounds:
        key, op = bounds[kind]
        return f"must be {op} {ctx[key]:g} {got}"
    if kind == "literal_error":
        return f"must be {ctx['expected']} {got}"
    if kind == "string_too_short":
        return "must not be empty"
    if kind == "too_short":
        n = ctx["min_length"]
        return f"needs at least {n} item{'' if n == 1 else 's'}"
    if kind == "string_pattern_mismatch":
        return f"may contain only letters, digits and _ . - {got}"
    message = str(error["msg"])
    return f"{message[:1].lower()}{message[1:]} {got}"


_EXPONENT = re.compile(r"([-+]?)([0-9]+)(?:\.([0-9]*))?[eE]([-+]?)([0-9]+)")


def _number_as_text(text: str) -> str:
    """A hint for a number in exponent form that YAML 1.1 reads as text: it wants a dot
    and a signed exponent, ``1.0e-6`` and ``1.0e+3``, not ``1e-6`` or ``1e3``."""
    match = _EXPONENT.fullmatch(text)
    if match is None or not math.isfinite(float(text)):
        return ""
    sign, whole, fraction, exp_sign, exponent = match.groups()
    fixed = f"{sign}{whole}.{fraction or '0'}e{exp_sign or '+'}{exponent}"
    return f" (YAML reads {text} as text: write {fixed})"


def _known_keys(root: type[Any], loc: Loc) -> list[str]:
    """The field names of the model at ``loc`` below ``root`` (for "did you mean")."""
    annotation: Any = root
    for part in loc:
        model = _model_in(annotation)
        if isinstance(part, int):
            annotation = _item_type(annotation)
            continue
        fields = {f.alias or n: f for n, f in (model.model_fields if model else {}).items()}
        if part not in fields:
            return []
        annotation = fields[part].annotation
    model = _model_in(annotation)
    if model is None:
        return []
    return [f.alias or name for name, f in model.model_fields.items()]


def _model_in(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        for arg in typing.get_args(annotation):
            found = _model_in(arg)
            if found is not None:
                return found
    return None


def _item_type(annotation: Any) -> Any:
    args = typing.get_args(annotation)
    return args[0] if typing.get_origin(annotation) is tuple and args else None


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, str):
        return "a string"
    return f"{type(value).__name__} {show(value)}"


class _SelfContainingError(Exception):
    def __init__(self, loc: Loc) -> None:
        self.loc = loc


def _leaves(data: Any, loc: Loc, ancestors: frozenset[int]) -> Iterator[tuple[Loc, Any]]:
    """Every scalar in ``data`` with its path; a container inside itself is refused."""
    if isinstance(data, Mapping | list | tuple):
        if id(data) in ancestors:
            raise _SelfContainingError(loc)
        ancestors = ancestors | {id(data)}
    if isinstance(data, Mapping):
        for key, value in data.items():
            yield from _leaves(value, (*loc, key), ancestors)
    elif isinstance(data, list | tuple):
        for i, value in enumerate(data):
            yield from _leaves(value, (*loc, i), ancestors)
    else:
        yield loc, data


def _parts(data: Any) -> list[Any]:
    """What is right below ``data``: a mapping's keys and values, a list's items."""
    if isinstance(data, Mapping):
        return [part for pair in data.items() for part in pair]
    return list(data) if isinstance(data, list | tuple) else []


def _freeze(data: Any) -> Any:
    """Lists -> tuples, numpy -> Python (strict validation wants exact types)."""
    if isinstance(data, Mapping):
        return {key: _freeze(value) for key, value in data.items()}
    if isinstance(data, np.ndarray):
        return _freeze(data.tolist())
    if isinstance(data, list | tuple):
        return tuple(_freeze(value) for value in data)
    if isinstance(data, np.generic):
        return data.item()
    return data


def thaw(data: Any) -> Any:
    """Tuples -> lists, for YAML output and editing."""
    if isinstance(data, Mapping):
        return {key: thaw(value) for key, value in data.items()}
    if isinstance(data, list | tuple):
        return [thaw(value) for value in data]
    return data


class _Dumper(yaml.SafeDumper):
    """Writes vectors (lists of numbers) inline, as the mission files do."""


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flow = all(isinstance(v, int | float) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


def dump_yaml(data: Mapping[str, Any]) -> str:
    """``data`` as a YAML document, vectors inline as the mission files write them."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False)
