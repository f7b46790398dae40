"""Preflight, the mission part: what a mission needs before it can fly, beyond loading.

A mission that loads can be planned offline, and the plan can end in formation when every
follower's slot is clear of the obstacles (:func:`check_plannable`, rule 5 below, which
``apf-mav check`` applies first); paper-exact missions (Table 3 stacks followers in one
column, below z = 0, with no origin) load and plan but do not fly.
:func:`check_flyable` holds the static rules that flying adds, and raises the first broken
one as a one-line :class:`~apf_mav.errors.PreflightError`. The checks of the vehicles
themselves (link, health, parameters) belong to the flight, not here.

The rules, in the order they are checked:

1. an ``origin`` (the world frame must be placed on the Earth);
2. a ``ground`` (``null`` is for offline missions only);
3. homes apart: no two ``home`` points closer than ``flight.min_separation`` (a vehicle
   without ``home`` stands below its start), and none within ``planner.vehicle_radius`` of
   an obstacle's footprint (it takes off there, and lands there after ``return``);
4. every start at or above ``ground + flight.min_altitude`` (nothing is commanded lower),
   and so every final position (goal plus slot offset);
5. every follower's final position at least ``planner.vehicle_radius`` from every obstacle
   (the goal's is checked on loading): a slot at the goal inside an obstacle is a place the
   follower can never reach, in flight or in an offline plan (``check_plannable``);
6. inside ``flight.geofence`` (when there is one): every start, the goal, every final
   position, and every home (horizontally: ``return`` flies there);
7. ``flight.on_arrival: land`` descends in place, so it is refused when two final positions
   share a column (horizontal distance < ``flight.min_separation``) or a vehicle's column
   from its final position down to the ground comes within ``planner.vehicle_radius`` of an
   obstacle. ``return`` and ``hold`` are always allowed, and so is ``on_abort: land``: an
   emergency lands where it is.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from apf_mav.errors import PreflightError
from apf_mav.mission.schema import Mission, obstacle_clearance

__all__ = ["check_flyable", "check_plannable"]


def check_flyable(mission: Mission) -> None:
    """Raise :class:`PreflightError` naming the first rule ``mission`` breaks for flying."""

    def fail(problem: str, path: str | None = None) -> PreflightError:
        return PreflightError(problem, file=mission.source, path=path)

    flight = mission.flight
    vehicles = mission.vehicles

    if mission.origin is None:
        raise fail("required to fly (lat, lon, alt of the world frame's origin)", "origin")
    if mission.ground is None:
        raise fail("required to fly (null is for paper-exact offline missions)", "ground")
    ground = mission.ground

    # 3. homes apart
    for i, vehicle in enumerate(vehicles):
        for k in range(i):
            other = vehicles[k]
            gap = math.dist(vehicle.home_xy, other.home_xy)
            if gap < flight.min_separation:
                implied = "" if vehicle.home is not None else " (no home: below its start)"
                raise fail(
                    f"{vehicle.id}'s home{implied} is {gap:.2f} m from {other.id}'s, closer "
                    f"than flight.min_separation {flight.min_separation:g} m",
                    f"vehicles[{i}].home",
                )

    # 3b. homes clear: a vehicle takes off from its home and lands there after `return`;
    # clearance only shrinks going down, so the column is clear if its foot is.
    radius = mission.planner.vehicle_radius
    for i, vehicle in enumerate(vehicles):
        foot = (*vehicle.home_xy, ground)
        for j, obstacle in enumerate(mission.obstacles):
            if obstacle_clearance(obstacle, foot) < radius:
                implied = "" if vehicle.home is not None else " (no home: below its start)"
                raise fail(
                    f"{vehicle.id}'s home {_point(vehicle.home_xy)}{implied} is under "
                    f"obstacles[{j}] ({obstacle.type}): it can neither take off nor land there",
                    f"vehicles[{i}].home",
                )

    # 4. altitudes
    floor = ground + flight.min_altitude
    finals = mission.final_positions
    for i, vehicle in enumerate(vehicles):
        if vehicle.start[2] < floor:
            raise fail(
                f"{vehicle.id} starts at z = {vehicle.start[2]:g}, below ground + "
                f"flight.min_altitude = {floor:g}",
                f"vehicles[{i}].start",
            )
    for i, vehicle in enumerate(vehicles):
        if finals[i, 2] < floor:
            raise fail(
                f"{vehicle.id} ends at z = {finals[i, 2]:g} (goal + slot), below ground + "
                f"flight.min_altitude = {floor:g}",
                "goal" if vehicle.is_leader else f"vehicles[{i}].slot",
            )

    check_plannable(mission)  # 5. final positions clear of the obstacles

    # 6. geofence
    fence = flight.geofence
    if fence is not None:
        box = f"flight.geofence {_point(fence.min)}..{_point(fence.max)}"
        for i, vehicle in enumerate(vehicles):
            if not fence.contains(vehicle.start):
                raise fail(
                    f"{vehicle.id} starts at {_point(vehicle.start)}, outside {box}",
                    f"vehicles[{i}].start",
                )
        if not fence.contains(mission.goal):
            raise fail(f"{_point(mission.goal)} is outside {box}", "goal")
        for i, vehicle in enumerate(vehicles):
            if not fence.contains(finals[i]):
                raise fail(
                    f"{vehicle.id} ends at {_point(finals[i])} (goal + slot), outside {box}",
                    f"vehicles[{i}].slot",
                )
        for i, vehicle in enumerate(vehicles):
            x, y = vehicle.home_xy
            inside = fence.min[0] <= x <= fence.max[0] and fence.min[1] <= y <= fence.max[1]
            if not inside:
                raise fail(
                    f"{vehicle.id}'s home {_point(vehicle.home_xy)} is outside {box}",
                    f"vehicles[{i}].home",
                )

    # 7. landing in place
    if flight.on_arrival == "land":
        _check_land_in_place(mission, finals, ground, fail)


def check_plannable(mission: Mission) -> None:
    """Raise :class:`PreflightError` for a follower whose final position (goal + slot) is
    closer than ``planner.vehicle_radius`` to an obstacle (rule 5): no plan, offline or
    flown, can put it there."""
    radius = mission.planner.vehicle_radius
    finals = mission.final_positions
    for i, vehicle in enumerate(mission.vehicles):
        if vehicle.is_leader:
            continue  # its final position is the goal, refused on loading
        for j, obstacle in enumerate(mission.obstacles):
            clearance = obstacle_clearance(obstacle, finals[i])
            if clearance < radius:
                where = (
                    f"inside obstacles[{j}] ({obstacle.type})"
                    if clearance <= 0
                    else f"{clearance:.2f} m from obstacles[{j}] ({obstacle.type}), closer "
                    f"than planner.vehicle_radius {radius:g} m"
                )
                raise PreflightError(
                    f"{vehicle.id} ends at {_point(finals[i])} (goal + slot), {where}",
                    file=mission.source,
                    path=f"vehicles[{i}].slot",
                )


def _check_land_in_place(
    mission: Mission,
    finals: np.ndarray,
    ground: float,
    fail: Callable[[str, str], PreflightError],
) -> None:
    """``finals`` : (n, 3) final positions; each vehicle descends vertically to ``ground``."""
    flight = mission.flight
    vehicles = mission.vehicles
    advice = "use on_arrival: return or hold"
    for i in range(len(vehicles)):
        for k in range(i):
            gap = float(np.hypot(*(finals[i, :2] - finals[k, :2])))
            if gap < flight.min_separation:
                raise fail(
                    f"land refused: {vehicles[k].id} and {vehicles[i].id} would land "
                    f"{gap:.2f} m apart, closer than flight.min_separation "
                    f"{flight.min_separation:g} m; {advice}",
                    "flight.on_arrival",
                )
    radius = mission.planner.vehicle_radius
    for i, vehicle in enumerate(vehicles):
        # Clearance only shrinks going down (both solids widen or keep their width below
        # any height), so the column's closest point is at the ground.
        foot = (float(finals[i, 0]), float(finals[i, 1]), ground)
        for j, obstacle in enumerate(mission.obstacles):
            if obstacle_clearance(obstacle, foot) < radius:
                raise fail(
                    f"land refused: {vehicle.id}'s descent from {_point(finals[i])} crosses "
                    f"obstacles[{j}] ({obstacle.type}); {advice}",
                    "flight.on_arrival",
                )


def _point(p: tuple[float, ...] | np.ndarray) -> str:
    return "(" + ", ".join(f"{float(c):g}" for c in p) + ")"
