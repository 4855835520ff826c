"""Local north/east grid around an origin (WGS-84, small-area approximation).

Differences of latitude and longitude scaled by the meridian and normal radii at the
origin: an equirectangular grid, not an exact tangent plane. Against exact east/north/up
at 51 deg N it is within 0.1 m at 1 km from the origin and about 3 m at 5 km: well inside
a low-cost GPS's error over a drive's area.
"""

from __future__ import annotations

import math

A = 6378137.0
E2 = 6.69437999014e-3


def radii(lat0: float) -> tuple[float, float]:
    """(meridian radius, normal radius * cos(lat0)): metres per radian of lat and of lon."""
    s = math.sin(lat0)
    w = math.sqrt(1.0 - E2 * s * s)
    return A * (1.0 - E2) / w**3, A / w * math.cos(lat0)


def to_ne(lat: float, lon: float, lat0: float, lon0: float) -> tuple[float, float]:
    rm, rn = radii(lat0)
    return (lat - lat0) * rm, _across_antimeridian(lon - lon0) * rn


def from_ne(north: float, east: float, lat0: float, lon0: float) -> tuple[float, float]:
    rm, rn = radii(lat0)
    return lat0 + north / rm, _across_antimeridian(lon0 + east / rn)


def _across_antimeridian(lon: float) -> float:
    """A longitude (or difference) brought back into [-pi, pi] by one turn if it left it:
    a drive across +-180 deg stays a few metres wide. Untouched otherwise (same bits)."""
    if lon > math.pi:
        return lon - 2.0 * math.pi
    if lon < -math.pi:
        return lon + 2.0 * math.pi
    return lon


def wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
