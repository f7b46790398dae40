"""The mission schema: the YAML of docs/design.md §3 as frozen, validated pydantic models.

Validation of one mission happens in three layers, and only the first problem found is
reported (:mod:`apf_mav.mission.loader` does the first and turns every failure into one
:class:`~apf_mav.errors.MissionError` line):

1. the document: readable, valid YAML (no control characters), one mapping, no duplicate
   keys, at most a million values with its aliases expanded, ``version: 1``, numbers
   finite;
2. the schema here (strict types, unknown keys are errors, numbers within their bounds, a
   ``name`` that is safe in a file name);
3. the rules between fields, here: unique ids and system ids, none equal to the
   controller's, exactly one leader, followers with slots, starts and the goal outside
   obstacles, no two vehicles starting or ending on top of each other, cruise speed within
   max speed, a geofence with min < max.

What only flying needs (an origin, homes, altitudes, the ``on_arrival`` rules) is checked by
:func:`apf_mav.mission.checks.check_flyable`, so paper-exact offline missions still load.

Positions are in the world frame: ENU metres at ``origin`` (docs/design.md §2). Angles are
in degrees in the file and in radians in code. Every coordinate and slot offset lies within
±:data:`~apf_mav.planner.config.MAX_DISTANCE` (100 km), every length is at most that, and
an obstacle's radius and height are at least :data:`MIN_OBSTACLE` (1 cm).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, Self

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    field_validator,
    model_validator,
)

from apf_mav.core import formation
from apf_mav.mission import loader, overrides
from apf_mav.mission._validation import Loc, rule, show
from apf_mav.planner.config import MAX_DISTANCE, Bounds, Method, PlannerConfig

__all__ = [
    "MAX_NAME_LENGTH",
    "MIN_OBSTACLE",
    "FlightConfig",
    "Geofence",
    "Mission",
    "Obstacle",
    "Origin",
    "Policy",
    "Slot",
    "Vehicle",
    "obstacle_clearance",
]

#: What the fleet does on arrival and on an abort (docs/design.md §3).
Policy = Literal["hold", "land", "return"]

#: The smallest radius and height of an obstacle (m): 1 cm. Thinner ones are no obstacle a
#: drone could meet, and the geometry of a cone divides by its height.
MIN_OBSTACLE = 0.01

#: The longest mission ``name``: it names the flight's log file.
MAX_NAME_LENGTH = 64

# A name is one safe file-name part: no path separator, no leading dot, no control
# character; spaces only between other characters.
_NAME = re.compile(r"[A-Za-z0-9_-](?:[A-Za-z0-9_. -]*[A-Za-z0-9_.-])?")


def _coordinate(value: float) -> float:
    """After-validator: a coordinate (or offset) within ±MAX_DISTANCE."""
    if abs(value) > MAX_DISTANCE:
        raise rule(f"must be within ±{MAX_DISTANCE:g} m (got {show(value)})")
    return value


#: A position's coordinate or an offset's component (m), within ±MAX_DISTANCE.
Coordinate = Annotated[float, AfterValidator(_coordinate)]


def _vector(n: int) -> Callable[[Any], Any]:
    """Before-validator: a list of exactly ``n`` items (element types are pydantic's job)."""

    def check(value: Any) -> Any:
        if isinstance(value, list | tuple) and len(value) == n:
            return tuple(value)
        raise rule(f"must be a list of {n} numbers (got {show(value)})")

    return check


Vec2 = Annotated[tuple[Coordinate, Coordinate], BeforeValidator(_vector(2))]
Vec3 = Annotated[tuple[Coordinate, Coordinate, Coordinate], BeforeValidator(_vector(3))]

#: An obstacle's radius or height (m): MIN_OBSTACLE to MAX_DISTANCE.
ObstacleSize = Annotated[float, Bounds(MIN_OBSTACLE, MAX_DISTANCE)]
#: A length of the mission (m), at most MAX_DISTANCE (its lower bound is the field's).
Length = Annotated[float, Bounds(high=MAX_DISTANCE)]

_CONFIG = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


# ----------------------------------------------------------------------------------------
# The models


class Origin(BaseModel):
    """The world frame's origin: WGS-84 latitude and longitude (degrees), altitude AMSL (m)."""

    model_config = _CONFIG

    lat: float = Field(ge=-90, le=90, description="latitude (°, WGS-84)")
    lon: float = Field(ge=-180, le=180, description="longitude (°, WGS-84)")
    alt: Coordinate = Field(description="altitude of the frame's origin (m AMSL): the ground's")


class Obstacle(BaseModel):
    """A vertical cylinder or cone standing on ``center``; both extend downward unchanged.

    Cylinder solid: horizontal distance to the axis ≤ ``radius`` for z ≤ ``height``.
    Cone solid: horizontal distance ≤ ``radius · (height − z) / height`` for z ≤ ``height``
    (apex at ``height``).
    """

    model_config = _CONFIG

    type: Literal["cylinder", "cone"] = Field(description="its shape")
    center: Vec2 = Field(description="the axis's x, y (m)")
    radius: ObstacleSize = Field(gt=0, description="radius (m); a cone's at its base, z = 0")
    height: ObstacleSize = Field(gt=0, description="z of the top (m); a cone's apex")


class Slot(BaseModel):
    """A follower's place relative to the leader, in the world frame (no leader heading).

    Either ``offset: [dx, dy, dz]`` or the paper's ``distance`` l, ``azimuth_deg`` α and
    ``elevation_deg`` β, which mean ``X_g = X_0 − l cos α cos β``,
    ``Y_g = Y_0 − l sin α cos β``, ``Z_g = Z_0 − l sin β``.
    """

    model_config = _CONFIG

    # ``offset`` is also the property every slot has, whichever form it was written in:
    # the field keeps the name the file uses as its alias.
    given_offset: Vec3 | None = Field(
        default=None, alias="offset", description="X_g − X_0 (m): the slot as a vector"
    )
    distance: Length | None = Field(default=None, gt=0, description="the paper's l (m)")
    azimuth_deg: float | None = Field(default=None, description="the paper's α (°)")
    elevation_deg: float | None = Field(
        default=None, ge=-90, le=90, description="the paper's β (°)"
    )

    @model_validator(mode="after")
    def _one_form(self) -> Self:
        angles = {
            "distance": self.distance,
            "azimuth_deg": self.azimuth_deg,
            "elevation_deg": self.elevation_deg,
        }
        given = [name for name, value in angles.items() if value is not None]
        if self.given_offset is not None and given:
            raise rule("give either offset or distance/azimuth_deg/elevation_deg, not both")
        if self.given_offset is None:
            if not given:
                raise rule("give offset: [dx, dy, dz] or distance, azimuth_deg and elevation_deg")
            for name in angles:
                if name not in given:
                    others = " and ".join(n for n in angles if n != name)
                    raise rule(f"is required with {others}", name)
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

    id: str = Field(
        min_length=1,
        pattern=r"^[A-Za-z0-9_.\-]+$",
        description="its name in messages and logs: letters, digits, _ . -",
    )
    role: Literal["leader", "follower"] = Field(description="exactly one leader")
    start: Vec3 = Field(description="where the mission begins (m); outside every obstacle")
    home: Vec2 | None = Field(
        default=None, description="ground point it stands on before take-off (default: below start)"
    )
    slot: Slot | None = Field(default=None, description="a follower's place; none for the leader")
    system_id: int = Field(ge=1, le=255, description="its MAVLink system id, unique")
    connection: str = Field(
        default="mock",
        min_length=1,
        description="'mock', or a MAVSDK URL such as 'udpin://127.0.0.1:14541'",
    )

    @model_validator(mode="after")
    def _slot_for_followers(self) -> Self:
        if self.role == "follower" and self.slot is None:
            raise rule("a follower needs a slot", "slot")
        if self.role == "leader" and self.slot is not None:
            raise rule("the leader has no slot (it flies to goal)", "slot")
        if self.connection != "mock" and "://" not in self.connection:
            raise rule(
                "must be 'mock' or a MAVSDK URL such as 'udpin://127.0.0.1:14541' "
                f"(got {show(self.connection)})",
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

    min: Vec3 = Field(description="the box's lowest x, y, z (m)")
    max: Vec3 = Field(description="the box's highest x, y, z (m)")

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        for axis, lo, hi in zip("xyz", self.min, self.max, strict=True):
            if lo >= hi:
                raise rule(f"min must be < max on every axis ({axis}: {lo:g} >= {hi:g})")
        return self

    def contains(self, point: Sequence[float]) -> bool:
        return all(lo <= p <= hi for lo, p, hi in zip(self.min, point, self.max, strict=True))


class FlightConfig(BaseModel):
    """The ``flight:`` section: what only flying needs (docs/design.md §3)."""

    model_config = _CONFIG

    rate_hz: float = Field(default=20.0, gt=0, le=100, description="planner and setpoint rate")
    cruise_speed: float = Field(default=3.0, gt=0, le=30, description="m/s along the planned path")
    max_speed: float = Field(default=6.0, gt=0, le=30, description="m/s, no setpoint is faster")
    min_altitude: Length = Field(default=1.0, ge=0, description="m above ground, nothing lower")
    goal_tolerance: Length = Field(default=0.5, gt=0, description="leader 'arrived' radius (m)")
    slot_tolerance: Length = Field(default=1.0, gt=0, description="follower 'in slot' radius (m)")
    min_separation: Length = Field(default=1.5, gt=0, description="hold the fleet below this (m)")
    arrival_hold_s: float = Field(default=2.0, ge=0, description="s in tolerance to count arrival")
    link_timeout_s: float = Field(default=1.0, gt=0, description="s without telemetry = link lost")
    ready_timeout_s: float = Field(
        default=90.0,
        gt=0,
        description="s each vehicle may take to be ready to arm (ArduCopter: ~45 s from boot)",
    )
    yaw: Literal["fixed", "along_track"] = Field(
        default="fixed", description="heading: north, or along the horizontal velocity"
    )
    on_arrival: Policy = Field(
        default="land", description="after arrival: hover, land in place, or fly home and land"
    )
    on_abort: Policy = Field(
        default="land", description="after a failsafe: the same choices (return lands in place)"
    )
    geofence: Geofence | None = Field(
        default_factory=lambda: Geofence(min=(-20.0, -20.0, 0.0), max=(120.0, 120.0, 80.0)),
        description="null: no fence",
    )
    controller_system_id: int = Field(
        default=245, ge=1, le=255, description="the controller's own MAVLink system id"
    )

    @model_validator(mode="after")
    def _speeds(self) -> Self:
        if self.cruise_speed > self.max_speed:
            raise rule(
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

    version: Literal[1] = Field(description="the file format")
    name: str = Field(
        min_length=1,
        description="names the flight's log: letters, digits, spaces and _ . -, up to 64",
    )
    origin: Origin | None = Field(
        default=None, description="where the world frame is on the Earth (needed to fly)"
    )
    ground: Coordinate | None = Field(default=0.0, description="z of the ground; null: no ground")
    goal: Vec3 = Field(description="the leader's target (m)")
    vehicles: tuple[Vehicle, ...] = Field(min_length=1, description="the formation")
    obstacles: tuple[Obstacle, ...] = Field(default=(), description="cylinders and cones")
    planner: PlannerConfig = Field(
        default_factory=_default_planner, description="the planner (the paper's Table 1)"
    )
    flight: FlightConfig = Field(
        default_factory=_default_flight, description="what only flying needs"
    )

    _source: Path | None = PrivateAttr(None)

    @field_validator("name")
    @classmethod
    def _safe_name(cls, name: str) -> str:
        # The name is part of the flight log's file name: it must not leave the log
        # directory, hide the file or put control characters into it.
        if len(name) > MAX_NAME_LENGTH or _NAME.fullmatch(name) is None:
            raise rule(
                f"may contain only letters, digits, spaces and _ . - (at most "
                f"{MAX_NAME_LENGTH}, no leading dot, no leading or trailing space): it names "
                f"the flight's log file (got {show(name)})"
            )
        return name

    # -- the rules between fields ------------------------------------------------------

    @model_validator(mode="after")
    def _rules(self) -> Self:
        for check in (
            self._unique_ids,
            self._one_leader,
            self._separation_margin,
            self._outside_obstacles,
            self._apart,
        ):
            check()
        return self

    def _unique_ids(self) -> None:
        ids: dict[str, int] = {}
        sids: dict[int, int] = {}
        controller = self.flight.controller_system_id
        for i, v in enumerate(self.vehicles):
            if v.id in ids:
                raise rule(
                    f"duplicate id {v.id!r} (also vehicles[{ids[v.id]}])", "vehicles", i, "id"
                )
            ids[v.id] = i
            if v.system_id in sids:
                raise rule(
                    f"duplicate system id {v.system_id} (also vehicles[{sids[v.system_id]}])",
                    "vehicles", i, "system_id",
                )  # fmt: skip
            sids[v.system_id] = i
            if v.system_id == controller:
                raise rule(
                    f"{v.system_id} is flight.controller_system_id, the controller's own id",
                    "vehicles", i, "system_id",
                )  # fmt: skip

    def _one_leader(self) -> None:
        leaders = [i for i, v in enumerate(self.vehicles) if v.is_leader]
        if not leaders:
            raise rule("no leader: exactly one vehicle needs role: leader", "vehicles")
        if len(leaders) > 1:
            raise rule(
                f"a second leader (vehicles[{leaders[0]}] is one): exactly one is allowed",
                "vehicles", leaders[1], "role",
            )  # fmt: skip

    def _separation_margin(self) -> None:
        collision = 2 * self.planner.vehicle_radius
        if self.flight.min_separation <= collision:
            raise rule(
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
                    raise rule(where, *loc)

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
                    raise rule(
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
        return formation.final_positions(self.goal_array, self.slot_offsets, self.leader_index)

    # -- loading -----------------------------------------------------------------------

    @classmethod
    def from_yaml(cls, path: str | Path) -> Mission:
        """Read and validate a mission file; raises :class:`MissionError` (one line)."""
        return loader.load_yaml(cls, Path(path))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str | Path | None = None) -> Mission:
        """Validate a mission given as a dict (as YAML would give it).

        ``source`` is only remembered as :attr:`source` (and named in errors); line numbers
        come only from :meth:`from_yaml`.
        """
        src = Path(source) if source is not None else None
        return loader.build(cls, d, file=src, lines=None, source=src)

    def to_dict(self) -> dict[str, Any]:
        """The mission as plain YAML-able data; ``from_dict(m.to_dict()) == m``."""
        data: dict[str, Any] = loader.thaw(self.model_dump(mode="python", by_alias=True))
        for vehicle in data["vehicles"]:
            if vehicle["slot"] is not None:
                vehicle["slot"] = {k: v for k, v in vehicle["slot"].items() if v is not None}
        return data

    def to_yaml(self) -> str:
        """The mission as a YAML document that loads back to an equal mission."""
        return loader.dump_yaml(self.to_dict())

    # -- variants ----------------------------------------------------------------------

    def with_overrides(self, overrides_: Mapping[str, Any]) -> Mission:
        """A copy with fields replaced by dotted path, validated like the file.

        ``m.with_overrides({"planner.k_obs": 20, "vehicles[1].slot.offset": [-3, 0, 0]})``.
        Values are Python values (``parse_override`` turns ``key=value`` text into one).
        Errors are :class:`MissionError` naming the path.
        """
        return overrides.apply(self, overrides_)

    def with_method(self, method: Method) -> Mission:
        """A copy planned with ``method`` (traditional | paper | robust)."""
        return self.model_copy(update={"planner": self.planner.for_method(method)})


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
