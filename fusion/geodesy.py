"""Local north/east tangent plane around an origin (WGS-84, small-area approximation)."""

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
    return (lat - lat0) * rm, (lon - lon0) * rn


def from_ne(north: float, east: float, lat0: float, lon0: float) -> tuple[float, float]:
    rm, rn = radii(lat0)
    return lat0 + north / rm, lon0 + east / rn


def wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
