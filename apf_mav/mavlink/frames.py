"""Frames at the edge: the world is ENU metres at the mission's origin (docs/design.md §2);
MAVLink speaks NED and geodetic coordinates. These are the only conversions.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pymap3d

from apf_mav.core.geometry import FloatArray
from apf_mav.mission import Origin

__all__ = ["enu_to_ned", "geodetic_to_enu", "ned_to_enu", "offset_geodetic", "point_to_enu"]


def enu_to_ned(v: Sequence[float]) -> tuple[float, float, float]:
    """A vector in the world's ENU axes to NED: ``(vn, ve, vd) = (vy, vx, −vz)``.

    The one place the flight converts axes; :func:`ned_to_enu` inverts it.
    """
    return (float(v[1]), float(v[0]), -float(v[2]))


def ned_to_enu(v: Sequence[float]) -> tuple[float, float, float]:
    """NED to ENU: ``(vx, vy, vz) = (ve, vn, −vd)``; the inverse of :func:`enu_to_ned`."""
    return (float(v[1]), float(v[0]), -float(v[2]))


def geodetic_to_enu(origin: Origin, geodetic: FloatArray) -> FloatArray:
    """(n, 3) lat °, lon °, alt m AMSL → (n, 3) ENU metres at ``origin`` (pymap3d)."""
    e, n, u = pymap3d.geodetic2enu(
        geodetic[:, 0], geodetic[:, 1], geodetic[:, 2], origin.lat, origin.lon, origin.alt
    )
    out: FloatArray = np.column_stack([e, n, u])
    return out


def point_to_enu(origin: Origin, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
    """One geodetic point (°, °, m AMSL) in ENU metres at ``origin``."""
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, origin.lat, origin.lon, origin.alt)
    return (float(e), float(n), float(u))


def offset_geodetic(
    geodetic: tuple[float, float, float], ned: Sequence[float]
) -> tuple[float, float, float]:
    """The point ``ned`` metres (north, east, down) from ``geodetic`` (lat °, lon °, alt m
    AMSL), geodetic again (pymap3d): a peer's position carried forward by its velocity."""
    lat, lon, alt = pymap3d.ned2geodetic(
        float(ned[0]), float(ned[1]), float(ned[2]), geodetic[0], geodetic[1], geodetic[2]
    )
    return (float(lat), float(lon), float(alt))
