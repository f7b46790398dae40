"""Mission files: the YAML schema of DESIGN.md §3, loaded into frozen, validated objects.

``Mission.from_yaml(path)`` and ``Mission.from_dict(d)`` are the only ways in; both raise
:class:`~apf_mav.errors.MissionError`, whose ``str()`` is one line naming the file, the line
(where YAML gives one), the field path and the problem::

    missions/x.yaml:14: vehicles[2].slot.distance: must be > 0 (got -3.0)

Validation runs in three layers, and only the first problem found is reported:

1. the document: readable, valid YAML, one mapping, no duplicate keys, ``version: 1``,
   numbers finite;
2. the schema (pydantic, strict types, unknown keys are errors);
3. the rules between fields: unique ids and system ids, none equal to the controller's,
   exactly one leader, followers with slots, starts and the goal outside obstacles, no two
   vehicles starting or ending on top of each other, cruise speed within max speed, a
   geofence with min < max.

What only flying needs (an origin, homes, altitudes, the ``on_arrival`` rules) is checked by
:func:`apf_mav.preflight.check_flyable`, so paper-exact offline missions still load.

Positions are in the world frame: ENU metres at ``origin`` (DESIGN.md §2). Angles are in
degrees in the file and in radians in code.
"""

from __future__ import annotations

import difflib
import math
import types
import typing
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, Self

import numpy as np
import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    model_validator,
)
from pydantic_core import PydanticCustomError

from apf_mav.config import Method, PlannerConfig
from apf_mav.errors import MissionError

__all__ = [
    "SUPPORTED_VERSION",
    "FlightConfig",
    "Geofence",
    "Mission",
    "Obstacle",
    "Origin",
    "Slot",
    "Vehicle",
    "obstacle_clearance",
    "parse_override",
]

SUPPORTED_VERSION = 1

Loc = tuple[str | int, ...]

# ----------------------------------------------------------------------------------------
# Errors raised inside validators carry their own message and, in ``ctx["at"]``, the path
# below the model that raised them; ``_RULE`` is their pydantic error type.
_RULE = "apf_mav_rule"


def _rule(problem: str, *at: str | int) -> PydanticCustomError:
    return PydanticCustomError(_RULE, "{problem}", {"problem": problem, "at": tuple(at)})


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


def _vector(n: int) -> Callable[[Any], Any]:
    """Before-validator: a list of exactly ``n`` items (element types are pydantic's job)."""

    def check(value: Any) -> Any:
        if isinstance(value, list | tuple) and len(value) == n:
            return tuple(value)
        raise _rule(f"must be a list of {n} numbers (got {_show(value)})")

    return check


Vec2 = Annotated[tuple[float, float], BeforeValidator(_vector(2))]
Vec3 = Annotated[tuple[float, float, float], BeforeValidator(_vector(3))]

_CONFIG = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


# ----------------------------------------------------------------------------------------
# The models


class Origin(BaseModel):
    """The world frame's origin: WGS-84 latitude and longitude (degrees), altitude AMSL (m)."""

    model_config = _CONFIG

    lat: float = Field(ge=-90, le=90)
    lon: float = Field(ge=-180, le=180)
    alt: float


class Obstacle(BaseModel):
    """A vertical cylinder or cone standing on ``center``; both extend downward unchanged.

    Cylinder solid: horizontal distance to the axis ≤ ``radius`` for z ≤ ``height``.
    Cone solid: horizontal distance ≤ ``radius · (height − z) / height`` for z ≤ ``height``
    (apex at ``height``).
    """

    model_config = _CONFIG

    type: Literal["cylinder", "cone"]
    center: Vec2
    radius: float = Field(gt=0)
    height: float = Field(gt=0)


class Slot(BaseModel):
    """A follower's place relative to the leader, in the world frame (no leader heading).

    Either ``offset: [dx, dy, dz]`` or the paper's ``distance`` l, ``azimuth_deg`` α and
    ``elevation_deg`` β, which mean ``X_g = X_0 − l cos α cos β``,
    ``Y_g = Y_0 − l sin α cos β``, ``Z_g = Z_0 − l sin β``.
    """

    model_config = _CONFIG

    # ``offset`` is also the property every slot has, whichever form it was written in:
    # the field keeps the name the file uses as its alias.
    given_offset: Vec3 | None = Field(default=None, alias="offset")
    distance: float | None = Field(default=None, gt=0)
    azimuth_deg: float | None = None
    elevation_deg: float | None = Field(default=None, ge=-90, le=90)

    @model_validator(mode="after")
    def _one_form(self) -> Self:
        angles = {
            "distance": self.distance,
            "azimuth_deg": self.azimuth_deg,
            "elevation_deg": self.elevation_deg,
        }
        given = [name for name, value in angles.items() if value is not None]
        if self.given_offset is not None and given:
            raise _rule("give either offset or distance/azimuth_deg/elevation_deg, not both")
        if self.given_offset is None:
            if not given:
                raise _rule("give offset: [dx, dy, dz] or distance, azimuth_deg and elevation_deg")
            for name in angles:
                if name not in given:
                    others = " and ".join(n for n in angles if n != name)
                    raise _rule(f"is required with {others}", name)
        return self

    @property
    def offset(self) -> tuple[float, float, float]:
        """The slot as the vector from the leader to the follower, ``X_g − X_0`` (metres)."""
        if self.given_offset is not None:
            return self.given_offset
        assert self.distance is not None
        assert self.azimuth_deg is not None
        assert self.elevation_deg is not None
        l = self.distance  # noqa: E741 - the paper's symbol
        a = math.radians(self.azimuth_deg)
        b = math.radians(self.elevation_deg)
        return (-l * math.cos(a) * math.cos(b), -l * math.sin(a) * math.cos(b), -l * math.sin(b))


class Vehicle(BaseModel):
    """One vehicle: its role, where it starts, where it stands on the ground, its link."""

    model_config = _CONFIG

    id: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")
    role: Literal["leader", "follower"]
    start: Vec3
    home: Vec2 | None = Field(
        default=None, description="ground point it stands on before take-off (default: below start)"
    )
    slot: Slot | None = None
    system_id: int = Field(ge=1, le=255)
    connection: str = Field(default="mock", min_length=1)

    @model_validator(mode="after")
    def _slot_for_followers(self) -> Self:
        if self.role == "follower" and self.slot is None:
            raise _rule("a follower needs a slot", "slot")
        if self.role == "leader" and self.slot is not None:
            raise _rule("the leader has no slot (it flies to goal)", "slot")
        if self.connection != "mock" and "://" not in self.connection:
            raise _rule(
                "must be 'mock' or a MAVSDK URL such as 'udpin://127.0.0.1:14541' "
                f"(got {_show(self.connection)})",
                "connection",
            )
        return self

    @property
    def is_leader(self) -> bool:
        return self.role == "leader"

    @property
    def home_xy(self) -> tuple[float, float]:
        """``home``, or the ground point below ``start`` when none is given."""
        return self.home if self.home is not None else (self.start[0], self.start[1])

    @property
    def offset(self) -> tuple[float, float, float]:
        """The slot offset from the leader; ``(0, 0, 0)`` for the leader."""
        return self.slot.offset if self.slot is not None else (0.0, 0.0, 0.0)


class Geofence(BaseModel):
    """An axis-aligned box in the world frame, ``min`` < ``max`` on every axis."""

    model_config = _CONFIG

    min: Vec3
    max: Vec3

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        for axis, lo, hi in zip("xyz", self.min, self.max, strict=True):
            if lo >= hi:
                raise _rule(f"min must be < max on every axis ({axis}: {lo:g} >= {hi:g})")
        return self

    def contains(self, point: Sequence[float]) -> bool:
        return all(lo <= p <= hi for lo, p, hi in zip(self.min, point, self.max, strict=True))


class FlightConfig(BaseModel):
    """The ``flight:`` section: what only flying needs (DESIGN.md §3)."""

    model_config = _CONFIG

    rate_hz: float = Field(default=20.0, gt=0, le=100, description="planner and setpoint rate")
    cruise_speed: float = Field(default=3.0, gt=0, le=30, description="m/s along the planned path")
    max_speed: float = Field(default=6.0, gt=0, le=30, description="m/s, no setpoint is faster")
    min_altitude: float = Field(default=1.0, ge=0, description="m above ground, nothing lower")
    goal_tolerance: float = Field(default=0.5, gt=0, description="leader 'arrived' radius (m)")
    slot_tolerance: float = Field(default=1.0, gt=0, description="follower 'in slot' radius (m)")
    min_separation: float = Field(default=1.5, gt=0, description="hold the fleet below this (m)")
    arrival_hold_s: float = Field(default=2.0, ge=0, description="s in tolerance to count arrival")
    link_timeout_s: float = Field(default=1.0, gt=0, description="s without telemetry = link lost")
    yaw: Literal["fixed", "along_track"] = "fixed"
    on_arrival: Literal["hold", "land", "return"] = "land"
    on_abort: Literal["hold", "land", "return"] = "land"
    geofence: Geofence | None = Field(
        default_factory=lambda: Geofence(min=(-20.0, -20.0, 0.0), max=(120.0, 120.0, 80.0)),
        description="null: no fence",
    )
    controller_system_id: int = Field(default=245, ge=1, le=255)

    @model_validator(mode="after")
    def _speeds(self) -> Self:
        if self.cruise_speed > self.max_speed:
            raise _rule(
                f"must be <= flight.max_speed {self.max_speed:g} (got {self.cruise_speed:g})",
                "cruise_speed",
            )
        return self


def _default_planner() -> PlannerConfig:
    return PlannerConfig.model_validate({})


def _default_flight() -> FlightConfig:
    return FlightConfig()


class Mission(BaseModel):
    """A validated mission. Build it with :meth:`from_yaml` or :meth:`from_dict`."""

    model_config = _CONFIG

    version: Literal[1]
    name: str = Field(min_length=1)
    origin: Origin | None = None
    ground: float | None = Field(default=0.0, description="z of the ground; null: no ground")
    goal: Vec3
    vehicles: tuple[Vehicle, ...] = Field(min_length=1)
    obstacles: tuple[Obstacle, ...] = ()
    planner: PlannerConfig = Field(default_factory=_default_planner)
    flight: FlightConfig = Field(default_factory=_default_flight)

    _source: Path | None = PrivateAttr(None)

    # -- the rules between fields ------------------------------------------------------

    @model_validator(mode="after")
    def _rules(self) -> Self:
        for rule in (
            self._unique_ids,
            self._one_leader,
            self._separation_margin,
            self._outside_obstacles,
            self._apart,
        ):
            rule()
        return self

    def _unique_ids(self) -> None:
        ids: dict[str, int] = {}
        sids: dict[int, int] = {}
        controller = self.flight.controller_system_id
        for i, v in enumerate(self.vehicles):
            if v.id in ids:
                raise _rule(
                    f"duplicate id {v.id!r} (also vehicles[{ids[v.id]}])", "vehicles", i, "id"
                )
            ids[v.id] = i
            if v.system_id in sids:
                raise _rule(
                    f"duplicate system id {v.system_id} (also vehicles[{sids[v.system_id]}])",
                    "vehicles", i, "system_id",
                )  # fmt: skip
            sids[v.system_id] = i
            if v.system_id == controller:
                raise _rule(
                    f"{v.system_id} is flight.controller_system_id, the controller's own id",
                    "vehicles", i, "system_id",
                )  # fmt: skip

    def _one_leader(self) -> None:
        leaders = [i for i, v in enumerate(self.vehicles) if v.is_leader]
        if not leaders:
            raise _rule("no leader: exactly one vehicle needs role: leader", "vehicles")
        if len(leaders) > 1:
            raise _rule(
                f"a second leader (vehicles[{leaders[0]}] is one): exactly one is allowed",
                "vehicles", leaders[1], "role",
            )  # fmt: skip

    def _separation_margin(self) -> None:
        collision = 2 * self.planner.vehicle_radius
        if self.flight.min_separation <= collision:
            raise _rule(
                f"must be > 2·planner.vehicle_radius = {collision:g} m, where drones collide "
                f"(got {self.flight.min_separation:g})",
                "flight", "min_separation",
            )  # fmt: skip

    def _outside_obstacles(self) -> None:
        r = self.planner.vehicle_radius
        points: list[tuple[Loc, tuple[float, float, float]]] = [
            (("vehicles", i, "start"), v.start) for i, v in enumerate(self.vehicles)
        ]
        points.append((("goal",), self.goal))
        for loc, point in points:
            for j, obstacle in enumerate(self.obstacles):
                clearance = obstacle_clearance(obstacle, point)
                if clearance < r:
                    where = (
                        f"inside obstacles[{j}] ({obstacle.type})"
                        if clearance <= 0
                        else f"{clearance:.2f} m from obstacles[{j}] ({obstacle.type}), "
                        f"closer than planner.vehicle_radius {r:g} m"
                    )
                    raise _rule(where, *loc)

    def _apart(self) -> None:
        collision = 2 * self.planner.vehicle_radius
        starts = self.starts
        offsets = self.slot_offsets
        for what, points in (("start", starts), ("slot", offsets)):
            for i in range(1, len(points)):
                gaps = np.linalg.norm(points[:i] - points[i], axis=1)
                k = int(np.argmin(gaps))
                if gaps[k] < collision:
                    other = self.vehicles[k]
                    if what == "start":
                        whose = f"{other.id}'s start"
                    elif other.is_leader:
                        whose = f"the leader {other.id!r}"
                    else:
                        whose = f"{other.id}'s slot"
                    raise _rule(
                        f"{gaps[k]:.2f} m from {whose}, closer than 2·planner.vehicle_radius "
                        f"{collision:g} m",
                        "vehicles", i, what,
                    )  # fmt: skip

    # -- identity ----------------------------------------------------------------------

    def __eq__(self, other: object) -> bool:
        # Where a mission was read from is not part of what it is.
        if not isinstance(other, Mission):
            return NotImplemented
        return self.__dict__ == other.__dict__

    def __hash__(self) -> int:
        return hash(tuple(self.__dict__.values()))

    # -- convenience -------------------------------------------------------------------

    @property
    def source(self) -> Path | None:
        """The file this mission was read from, if any (not part of the schema)."""
        return self._source

    @property
    def leader_index(self) -> int:
        return next(i for i, v in enumerate(self.vehicles) if v.is_leader)

    @property
    def leader(self) -> Vehicle:
        return self.vehicles[self.leader_index]

    @property
    def followers(self) -> tuple[Vehicle, ...]:
        """The followers, in file order."""
        return tuple(v for v in self.vehicles if not v.is_leader)

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(v.id for v in self.vehicles)

    @property
    def slot_offsets(self) -> np.ndarray:
        """``(n, 3)`` slot offsets from the leader, vehicles in file order (leader: zeros)."""
        return np.array([v.offset for v in self.vehicles], dtype=float).reshape(-1, 3)

    @property
    def starts(self) -> np.ndarray:
        """``(n, 3)`` start positions, vehicles in file order."""
        return np.array([v.start for v in self.vehicles], dtype=float).reshape(-1, 3)

    @property
    def goal_array(self) -> np.ndarray:
        """``(3,)`` the leader's goal."""
        return np.array(self.goal, dtype=float)

    @property
    def final_positions(self) -> np.ndarray:
        """``(n, 3)`` where each vehicle ends: the goal plus its slot offset."""
        final: np.ndarray = self.goal_array + self.slot_offsets
        return final

    # -- loading -----------------------------------------------------------------------

    @classmethod
    def from_yaml(cls, path: str | Path) -> Mission:
        """Read and validate a mission file; raises :class:`MissionError` (one line)."""
        path = Path(path)
        text = _read(path)
        node, data = _parse(text, path)
        return _build(data, file=path, lines=_Lines(node), source=path)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str | Path | None = None) -> Mission:
        """Validate a mission given as a dict (as YAML would give it).

        ``source`` is only remembered as :attr:`source` (and named in errors); line numbers
        come only from :meth:`from_yaml`.
        """
        src = Path(source) if source is not None else None
        return _build(d, file=src, lines=None, source=src)

    def to_dict(self) -> dict[str, Any]:
        """The mission as plain YAML-able data; ``from_dict(m.to_dict()) == m``."""
        data: dict[str, Any] = _thaw(self.model_dump(mode="python", by_alias=True))
        for vehicle in data["vehicles"]:
            if vehicle["slot"] is not None:
                vehicle["slot"] = {k: v for k, v in vehicle["slot"].items() if v is not None}
        return data

    def to_yaml(self) -> str:
        """The mission as a YAML document that loads back to an equal mission."""
        return yaml.dump(self.to_dict(), Dumper=_Dumper, sort_keys=False)

    # -- variants ----------------------------------------------------------------------

    def with_overrides(self, overrides: Mapping[str, Any]) -> Mission:
        """A copy with fields replaced by dotted path, validated like the file.

        ``m.with_overrides({"planner.k_obs": 20, "vehicles[1].slot.offset": [-3, 0, 0]})``.
        Values are Python values (``parse_override`` turns ``key=value`` text into one).
        Errors are :class:`MissionError` naming the path.
        """
        data = self.to_dict()
        label = f"{self.source} (with overrides)" if self.source else "<overrides>"
        for dotted, value in overrides.items():
            _assign(data, dotted, value, label)
        return _build(data, file=label, lines=None, source=self.source)

    def with_method(self, method: Method) -> Mission:
        """A copy planned with ``method`` (traditional | paper | robust)."""
        return self.with_overrides({"planner.method": method})


# ----------------------------------------------------------------------------------------
# Geometry: the one point-vs-solid distance validation needs (kept local: the planner's
# vectorised geometry is a different module with different needs).


def obstacle_clearance(obstacle: Obstacle, point: Sequence[float] | np.ndarray) -> float:
    """True 3-D distance from ``point`` to the obstacle's solid; 0 inside it.

    Both solids extend downward unchanged (a cone keeps widening below z = 0).
    """
    x, y, z = (float(c) for c in point)
    cx, cy = obstacle.center
    r, h = obstacle.radius, obstacle.height
    rho = math.hypot(x - cx, y - cy)
    if obstacle.type == "cylinder":
        if z <= h:
            return max(rho - r, 0.0)
        return math.hypot(max(rho - r, 0.0), z - h)
    # cone: in the (rho, z) half-plane the solid lies below the line from the apex (0, h)
    # to (r, 0); its boundary is the ray from the apex along u = (r, -h) / |(r, -h)|.
    if z <= h and rho <= r * (h - z) / h:
        return 0.0
    length = math.hypot(r, h)
    along = (rho * r - (z - h) * h) / length  # projection of (rho, z - h) on u
    if along <= 0:
        return math.hypot(rho, z - h)  # the apex is nearest
    return (rho * h - r * (h - z)) / length  # distance to the slanted side


# ----------------------------------------------------------------------------------------
# Loading: text -> (node tree, data) -> Mission, every failure a one-line MissionError.


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError("no such file", file=path) from None
    except IsADirectoryError:
        raise MissionError("is a directory, not a mission file", file=path) from None
    except PermissionError:
        raise MissionError("permission denied", file=path) from None
    except UnicodeDecodeError as exc:
        raise MissionError(f"not UTF-8 text (byte {exc.start})", file=path) from None
    except OSError as exc:
        raise MissionError(f"cannot read: {exc.strerror or exc}", file=path) from None


def _parse(text: str, path: Path) -> tuple[yaml.Node | None, Any]:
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
        raise MissionError(f"invalid YAML: {problem}", file=path, line=line) from None
    except yaml.YAMLError as exc:
        raise MissionError(f"invalid YAML: {exc}", file=path) from None
    except RecursionError:
        raise MissionError("invalid YAML: nested too deeply", file=path) from None
    finally:
        loader.dispose()
    if node is None:
        raise MissionError("empty file: expected a mission (version: 1, name, ...)", file=path)
    try:
        _no_duplicate_keys(node, (), path)
    except RecursionError:
        raise MissionError("nested too deeply", file=path) from None
    return node, data


def _no_duplicate_keys(
    node: yaml.Node, loc: Loc, path: Path, ancestors: frozenset[int] = frozenset()
) -> None:
    if id(node) in ancestors:
        raise MissionError(
            "contains itself (a recursive YAML alias)",
            file=path, line=node.start_mark.line + 1, path=_dotted(loc) or None,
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
                        file=path, line=line, path=_dotted(loc) or None,
                    )  # fmt: skip
                seen[key.value] = line
                _no_duplicate_keys(value, (*loc, key.value), path, ancestors)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _no_duplicate_keys(item, (*loc, i), path, ancestors)


class _Lines:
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


def _build(
    data: Any,
    *,
    file: str | Path | None,
    lines: _Lines | None,
    source: Path | None,
) -> Mission:
    def fail(problem: str, loc: Loc = ()) -> MissionError:
        line = lines(loc) if lines is not None else None
        return MissionError(problem, file=file, line=line, path=_dotted(loc) or None)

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
            f"unsupported version {_show(version)} (this apf_mav reads version "
            f"{SUPPORTED_VERSION})",
            ("version",),
        )
    try:
        for loc, value in _leaves(data, (), frozenset()):
            if isinstance(value, float) and not math.isfinite(value):
                raise fail(f"must be a finite number (got {value})", loc)
        frozen = _freeze(data)
    except _SelfContainingError as exc:
        raise fail("contains itself", exc.loc) from None
    except RecursionError:
        raise fail("nested too deeply") from None
    try:
        mission = Mission.model_validate(frozen, strict=True)
    except ValidationError as exc:
        loc, error = _first(exc, lines)
        raise fail(_problem(error, loc), loc) from None
    mission._source = source
    return mission


def _first(exc: ValidationError, lines: _Lines | None) -> tuple[Loc, Any]:
    """The error to report: the first in the file; a misspelt key before the one it hides."""
    errors = [(_full_loc(e), e) for e in exc.errors()]
    misspelt = {loc[:-1] for loc, e in errors if e["type"] == "extra_forbidden"}

    def rank(item: tuple[Loc, Any]) -> tuple[int, float]:
        loc, error = item
        if error["type"] == "missing" and loc[:-1] in misspelt:
            return (1, 0)  # "unknown key 'heigth' (did you mean 'height'?)" says more
        line = lines(loc) if lines is not None else None
        return (0, line or 0)

    return min(errors, key=rank)  # min is stable: pydantic's order breaks ties


def _full_loc(error: Any) -> Loc:
    loc: Loc = tuple(error["loc"])
    if error["type"] == _RULE:
        loc = (*loc, *error["ctx"]["at"])
    return loc


def _problem(error: Any, loc: Loc) -> str:
    """One pydantic error as a short problem statement, the value the user gave included."""
    kind: str = error["type"]
    ctx: dict[str, Any] = error.get("ctx") or {}
    got = f"(got {_show(error.get('input'))})"
    if kind == _RULE:
        return str(ctx["problem"])
    if kind == "missing":
        return "is required"
    if kind == "extra_forbidden":
        known = _known_keys(loc[:-1])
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


def _known_keys(loc: Loc) -> list[str]:
    """The field names of the model at ``loc`` (for "did you mean"), if it is one."""
    annotation: Any = Mission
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


def _dotted(loc: Loc) -> str:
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


def _thaw(data: Any) -> Any:
    """Tuples -> lists, for YAML output and editing."""
    if isinstance(data, Mapping):
        return {key: _thaw(value) for key, value in data.items()}
    if isinstance(data, list | tuple):
        return [_thaw(value) for value in data]
    return data


class _Dumper(yaml.SafeDumper):
    """Writes vectors (lists of numbers) inline, as the mission files do."""


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flow = all(isinstance(v, int | float) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


# ----------------------------------------------------------------------------------------
# Overrides


_ANGLE_KEYS = ("distance", "azimuth_deg", "elevation_deg")


def _split_path(dotted: str) -> Loc:
    """``"vehicles[2].slot.distance"`` -> ``("vehicles", 2, "slot", "distance")``."""
    parts: list[str | int] = []
    for chunk in dotted.split("."):
        name, *indexes = chunk.split("[")
        if name:
            parts.append(name)
        for index in indexes:
            if not index.endswith("]") or not index[:-1].isdigit():
                raise ValueError(dotted)
            parts.append(int(index[:-1]))
        if not name and not indexes:
            raise ValueError(dotted)
    if not parts or not isinstance(parts[0], str):
        raise ValueError(dotted)
    return tuple(parts)


def _assign(data: dict[str, Any], dotted: str, value: Any, label: str) -> None:
    try:
        loc = _split_path(dotted)
    except ValueError:
        raise MissionError(
            f"bad override path {dotted!r} (expected a.b[3].c)", file=label
        ) from None
    target: Any = data
    for depth, part in enumerate(loc[:-1]):
        here = _dotted(loc[: depth + 1])
        if isinstance(part, int):
            if not isinstance(target, list):
                raise MissionError("is not a list", file=label, path=_dotted(loc[:depth]))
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
            raise MissionError("no such item", file=label, path=_dotted(loc))
        target[last] = value
    elif isinstance(target, dict):
        target[last] = value  # an unknown key is refused by validation, with its path
    else:
        raise MissionError("is not a mapping", file=label, path=_dotted(loc[:-1]))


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
