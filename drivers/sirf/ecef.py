"""WGS84 Earth-centred, Earth-fixed <-> geodetic, and ECEF velocity -> NED (for SiRF MID 2)."""

from __future__ import annotations

import math

A = 6_378_137.0  # semi-major axis, m
F = 1 / 298.257223563
E2 = F * (2 - F)  # first eccentricity squared
B = A * (1 - F)
EP2 = (A * A - B * B) / (B * B)  # second eccentricity squared


def to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """ECEF (m) -> (lat rad, lon rad, height above the ellipsoid m), Bowring's formula.

    One Bowring step is good to well under a millimetre for heights a
    vehicle sees (checked against the inverse in the tests).
    """
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    if p < 1e-9:  # on the axis
        return (math.copysign(math.pi / 2, z), 0.0, abs(z) - B)
    theta = math.atan2(z * A, p * B)
    st, ct = math.sin(theta), math.cos(theta)
    lat = math.atan2(z + EP2 * B * st * st * st, p - E2 * A * ct * ct * ct)
    sl, cl = math.sin(lat), math.cos(lat)
    n = A / math.sqrt(1 - E2 * sl * sl)
    h = p / cl - n if abs(cl) > 1e-3 else abs(z) / abs(sl) - n * (1 - E2)
    return lat, lon, h


def to_ecef(lat: float, lon: float, h: float) -> tuple[float, float, float]:
    n = A / math.sqrt(1 - E2 * math.sin(lat) ** 2)
    return (
        (n + h) * math.cos(lat) * math.cos(lon),
        (n + h) * math.cos(lat) * math.sin(lon),
        (n * (1 - E2) + h) * math.sin(lat),
    )


def ecef_to_ned(
    lat: float, lon: float, vx: float, vy: float, vz: float
) -> tuple[float, float, float]:
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    north = -sl * co * vx - sl * so * vy + cl * vz
    east = -so * vx + co * vy
    down = -cl * co * vx - cl * so * vy - sl * vz
    return north, east, down


def ned_to_ecef(
    lat: float, lon: float, vn: float, ve: float, vd: float
) -> tuple[float, float, float]:
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return (
        -sl * co * vn - so * ve - cl * co * vd,
        -sl * so * vn + co * ve - cl * so * vd,
        cl * vn - sl * vd,
    )
