"""Forests: a formation crossing random clutter, the evaluation rows beyond Table 2.

Table 2's rows hold one or two obstacles each; real clutter holds dozens. A forest layout
(distances in metres, angles in degrees, all uniform unless said):

- *the flight*: the leader starts at (0, 0, z0), z0 ∈ [8, 14], and flies ``length`` ∈
  [90, 110] along a heading ∈ [0, 360) to a goal at the same altitude + [−2, 2];
- *the formation*: Table 3's five followers, their slots turned to the heading (Table 3's
  −x is "behind the leader"), starting on their slots;
- *the obstacles*: ``count`` of them (20: ``sparse``, 100: ``forest``) standing on the
  ground at z = 0, each a cylinder (radius [0.5, 2], height [15, 40]) or, one in three, a
  cone (base radius [1, 3], height [20, 45]), their axes uniform over the field: from
  the start to the goal along the heading, ``width`` = 40 across it;
- *the gaps*: any two obstacles' surfaces at least ``gap`` = 1.5 apart at the ground (the
  widest level: a cone narrows upwards), and every start and every final slot at least
  ``clear`` = 3 from every surface, horizontally;
- obstacles are drawn in turn and a draw that breaks a gap is dropped, up to 200 draws per
  obstacle; a layout that cannot hold ``count`` is drawn again from the same generator.

With the obstacles' tops at 15–45 and the flight at 5–17, a forest cannot be flown over
within its own height: every method has to find its way through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["FOREST_ROWS", "CrowdedForestError", "ForestSpec", "forest_layout"]


@dataclass(frozen=True)
class ForestSpec:
    """The parameters of a forest row (see the module docs)."""

    count: int
    length: tuple[float, float] = (90.0, 110.0)
    width: float = 40.0
    altitude: tuple[float, float] = (8.0, 14.0)
    goal_climb: float = 2.0
    gap: float = 1.5
    clear: float = 3.0
    cone_share: float = 1.0 / 3.0
    cylinder_radius: tuple[float, float] = (0.5, 2.0)
    cylinder_height: tuple[float, float] = (15.0, 40.0)
    cone_radius: tuple[float, float] = (1.0, 3.0)
    cone_height: tuple[float, float] = (20.0, 45.0)
    draws_per_obstacle: int = 200


#: The forest rows of ``apf-mav evaluate``: sparse (~20 obstacles) and dense (~100).
FOREST_ROWS: dict[str, ForestSpec] = {
    "sparse": ForestSpec(count=20),
    "forest": ForestSpec(count=100),
}


class CrowdedForestError(ValueError):
    """The field could not hold the obstacles asked for with their gaps."""


def forest_layout(
    rng: np.random.Generator,
    spec: ForestSpec,
    name: str,
    followers: tuple[tuple[float, float, float], ...],
) -> dict[str, Any]:
    """One forest mission (as a mission dict) drawn from ``rng``; ``followers`` are the
    slot offsets in the formation's own frame (x forward, y left, z up).

    Raises :class:`CrowdedForestError` when the obstacles do not fit (draw again)."""
    heading = math.radians(rng.uniform(0.0, 360.0))
    u = np.array([math.cos(heading), math.sin(heading)])
    left = np.array([-u[1], u[0]])
    length = rng.uniform(*spec.length)
    z0 = rng.uniform(*spec.altitude)
    start = np.array([0.0, 0.0, z0])
    goal = np.array([length * u[0], length * u[1], z0 + rng.uniform(-1.0, 1.0) * spec.goal_climb])
    slots = [np.array([o[0] * u[0] + o[1] * left[0], o[0] * u[1] + o[1] * left[1], o[2]])
             for o in followers]  # fmt: skip
    keep_clear = np.array(
        [start[:2], goal[:2]]
        + [start[:2] + s[:2] for s in slots]
        + [goal[:2] + s[:2] for s in slots]
    )
    centers = np.zeros((0, 2))
    radii = np.zeros(0)
    obstacles: list[dict[str, Any]] = []
    for _ in range(spec.count):
        for _ in range(spec.draws_per_obstacle):
            cone = bool(rng.random() < spec.cone_share)
            radius = rng.uniform(*(spec.cone_radius if cone else spec.cylinder_radius))
            height = rng.uniform(*(spec.cone_height if cone else spec.cylinder_height))
            along = rng.uniform(0.0, length)
            across = rng.uniform(-0.5, 0.5) * spec.width
            c = along * u + across * left
            if len(radii) and (
                np.hypot(*(centers - c).T) - radii - radius < spec.gap
            ).any():
                continue
            if (np.hypot(*(keep_clear - c).T) - radius < spec.clear).any():
                continue
            break
        else:
            full = f"{name}: no room for obstacle {len(obstacles)} of {spec.count}"
            raise CrowdedForestError(full)
        centers = np.vstack((centers, c))
        radii = np.append(radii, radius)
        obstacles.append(
            {
                "type": "cone" if cone else "cylinder",
                "center": [float(c[0]), float(c[1])],
                "radius": float(radius),
                "height": float(height),
            }
        )
    vehicles: list[dict[str, Any]] = [
        {"id": "leader", "role": "leader", "start": [float(v) for v in start], "system_id": 1}
    ]
    for k, s in enumerate(slots, start=1):
        vehicles.append(
            {
                "id": f"f{k}",
                "role": "follower",
                "start": [float(v) for v in start + s],
                "slot": {"offset": [float(v) for v in s]},
                "system_id": k + 1,
            }
        )
    return {
        "version": 1,
        "name": name,
        "ground": 0.0,
        "goal": [float(v) for v in goal],
        "vehicles": vehicles,
        "obstacles": obstacles,
    }
