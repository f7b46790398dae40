"""Geodetic conversions for the mock, fast enough to run at telemetry rates.

``pymap3d`` costs ~100 µs a call; 100 vehicles publishing GLOBAL_POSITION_INT at 10 Hz would
spend a tenth of a core in it. :class:`EnuFrame` precomputes the origin's ECEF position and
rotation once, so a conversion is a handful of float operations (WGS-84, exact to well below a
millimetre over the mission scale; cross-checked against ``pymap3d`` in the tests).
"""

from __future__ import annotations

import math

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_B = WGS84_A * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
WGS84_EP2 = (WGS84_A**2 - WGS84_B**2) / WGS84_B**2

__all__ = ["EnuFrame", "ecef_to_geodetic", "geodetic_to_ecef"]


def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt: float) -> tuple[float, float, float]:
    """WGS-84 geodetic (degrees, metres) to ECEF metres."""
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    s = math.sin(lat)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)
    c = math.cos(lat)
    return (
        (n + alt) * c * math.cos(lon),
        (n + alt) * c * math.sin(lon),
        (n * (1 - WGS84_E2) + alt) * s,
    )


def ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """ECEF metres to WGS-84 geodetic (degrees, metres); Bowring start plus two refinements."""
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    theta = math.atan2(z * WGS84_A, p * WGS84_B)
    lat = math.atan2(
        z + WGS84_EP2 * WGS84_B * math.sin(theta) ** 3,
        p - WGS84_E2 * WGS84_A * math.cos(theta) ** 3,
    )
    for _ in range(2):
        s = math.sin(lat)
        n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)
        alt = p / math.cos(lat) - n
        lat = math.atan2(z, p * (1.0 - WGS84_E2 * n / (n + alt)))
    s = math.sin(lat)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)
    alt = p / math.cos(lat) - n
    return math.degrees(lat), math.degrees(lon), alt


class EnuFrame:
    """A local East-North-Up tangent frame at a geodetic origin."""

    def __init__(self, lat_deg: float, lon_deg: float, alt: float) -> None:
        self.lat = lat_deg
        self.lon = lon_deg
        self.alt = alt
        self._x0, self._y0, self._z0 = geodetic_to_ecef(lat_deg, lon_deg, alt)
        phi = math.radians(lat_deg)
        lam = math.radians(lon_deg)
        self._sp, self._cp = math.sin(phi), math.cos(phi)
        self._sl, self._cl = math.sin(lam), math.cos(lam)

    def to_geodetic(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        """ENU metres in this frame to (lat°, lon°, alt m)."""
        sp, cp, sl, cl = self._sp, self._cp, self._sl, self._cl
        t = cp * u - sp * n
        x = self._x0 + cl * t - sl * e
        y = self._y0 + sl * t + cl * e
        z = self._z0 + sp * u + cp * n
        return ecef_to_geodetic(x, y, z)

    def from_geodetic(
        self, lat_deg: float, lon_deg: float, alt: float
    ) -> tuple[float, float, float]:
        """(lat°, lon°, alt m) to ENU metres in this frame."""
        x, y, z = geodetic_to_ecef(lat_deg, lon_deg, alt)
        dx, dy, dz = x - self._x0, y - self._y0, z - self._z0
        sp, cp, sl, cl = self._sp, self._cp, self._sl, self._cl
        t = cl * dx + sl * dy
        e = -sl * dx + cl * dy
        n = -sp * t + cp * dz
        u = cp * t + sp * dz
        return e, n, u
