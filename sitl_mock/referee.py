"""The referee: who touched what, independently of any planner.

Obstacles are the mission's solids in the world ENU frame (z up, ground at z = 0):

- cylinder: horizontal distance to the axis ≤ radius, for z ≤ height;
- cone: horizontal distance ≤ radius·(height − z)/height, for z ≤ height (apex at height).

Both continue below z = 0. A vehicle touches an obstacle when its true 3-D clearance to the
solid is below ``vehicle_radius``, and another vehicle when their centres are closer than
``2·vehicle_radius``. Each contact is reported once, when it begins.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["Contact", "Obstacle", "Referee", "clearance", "clearances"]

FloatArray = npt.NDArray[np.float64]
#: Guards divisions by a zero-height or zero-radius cone.
TINY = 1e-12


@dataclass(frozen=True)
class Obstacle:
    """A vertical solid: ``kind`` is "cylinder" or "cone"."""

    kind: str
    center: tuple[float, float]
    radius: float
    height: float

    def __post_init__(self) -> None:
        if self.kind not in ("cylinder", "cone"):
            raise ValueError(f"obstacle type must be cylinder or cone, got {self.kind!r}")
        if self.radius <= 0 or self.height <= 0:
            raise ValueError(f"obstacle radius and height must be > 0, got {self}")


@dataclass(frozen=True)
class Contact:
    """A contact as it began."""

    time: float
    system_id: int
    other: str
    """``"obstacle <i> (<kind>)"`` or ``"vehicle <system id>"``."""
    distance: float
    """Clearance to the solid (obstacles) or centre distance (vehicles), metres."""
    position: tuple[float, float, float]

    def as_dict(self) -> dict[str, object]:
        return {
            "time": round(self.time, 3),
            "system_id": self.system_id,
            "other": self.other,
            "distance": round(self.distance, 4),
            "position": [round(c, 3) for c in self.position],
        }


def clearance(ob: Obstacle, p: Sequence[float]) -> float:
    """3-D distance from point ``p`` (x, y, z) to the solid; 0 inside. Scalar reference."""
    h = math.hypot(p[0] - ob.center[0], p[1] - ob.center[1])
    z, r, H = p[2], ob.radius, ob.height
    if ob.kind == "cylinder":
        if z <= H:
            return max(h - r, 0.0)
        if h <= r:
            return z - H
        return math.hypot(h - r, z - H)
    if z <= H and h <= r * (H - z) / H:
        return 0.0
    L = math.hypot(r, H)
    t = (h * r - (z - H) * H) / L
    if t <= 0.0:
        return math.hypot(h, z - H)
    return abs(h * H + (z - H) * r) / L


def clearances(obstacles: Sequence[Obstacle], positions: FloatArray) -> FloatArray:
    """Clearances of ``positions`` ``(n, 3)`` to every obstacle: ``(n, m)``."""
    P = np.asarray(positions, dtype=float).reshape(-1, 3)
    if not obstacles:
        return np.zeros((P.shape[0], 0))
    c = np.array([o.center for o in obstacles], dtype=float)
    r = np.array([o.radius for o in obstacles], dtype=float)
    H = np.array([o.height for o in obstacles], dtype=float)
    cone = np.array([o.kind == "cone" for o in obstacles])
    h = np.hypot(P[:, 0:1] - c[:, 0], P[:, 1:2] - c[:, 1])
    z = P[:, 2:3]
    dz = z - H
    below = z <= H
    cyl = np.where(below, np.maximum(h - r, 0.0), np.where(h <= r, dz, np.hypot(h - r, dz)))
    L = np.maximum(np.hypot(r, H), TINY)
    inside = below & (h <= r * (H - z) / np.maximum(H, TINY))
    t = (h * r - dz * H) / L
    con = np.where(inside, 0.0, np.where(t <= 0.0, np.hypot(h, dz), np.abs(h * H + dz * r) / L))
    out: FloatArray = np.where(cone, con, cyl)
    return out


class Referee:
    """Watches a fleet's true positions for contacts."""

    def __init__(self, obstacles: Sequence[Obstacle], vehicle_radius: float = 0.2) -> None:
        self.obstacles = list(obstacles)
        self.vehicle_radius = vehicle_radius
        self.contacts: list[Contact] = []
        self._active: set[tuple[int, str]] = set()

    def check(self, t: float, ids: Sequence[int], positions: FloatArray) -> list[Contact]:
        """New contacts at time ``t`` for vehicles ``ids`` at ``positions`` ``(n, 3)``."""
        P = np.asarray(positions, dtype=float).reshape(-1, 3)
        now: set[tuple[int, str]] = set()
        found: list[Contact] = []
        dist: dict[tuple[int, str], tuple[float, int]] = {}
        if self.obstacles:
            d = clearances(self.obstacles, P)
            for i, j in zip(*np.nonzero(d < self.vehicle_radius), strict=True):
                key = (ids[int(i)], f"obstacle {int(j)} ({self.obstacles[int(j)].kind})")
                now.add(key)
                dist[key] = (float(d[i, j]), int(i))
        if len(ids) > 1:
            diff = P[:, None, :] - P[None, :, :]
            dd = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
            close = np.argwhere(np.triu(dd < 2.0 * self.vehicle_radius, 1))
            for i, j in close:
                a, b = ids[int(i)], ids[int(j)]
                for me, other, k in ((a, b, int(i)), (b, a, int(j))):
                    key = (me, f"vehicle {other}")
                    now.add(key)
                    dist[key] = (float(dd[i, j]), k)
        for key in sorted(now - self._active):
            dval, k = dist[key]
            pos = (float(P[k, 0]), float(P[k, 1]), float(P[k, 2]))
            found.append(Contact(t, key[0], key[1], dval, pos))
        self._active = now
        self.contacts.extend(found)
        return found
