"""The local north/east grid: round trips, and a drive across the antimeridian."""

from __future__ import annotations

import math

import pytest

from fusion.geodesy import from_ne, to_ne


@pytest.mark.parametrize("lon0_deg", [-114.0, 0.0, 179.999, -179.999])
def test_round_trip(lon0_deg: float) -> None:
    lat0, lon0 = math.radians(51.0), math.radians(lon0_deg)
    for north, east in [(0.0, 0.0), (1234.5, -678.9), (-50.0, 300.0)]:
        lat, lon = from_ne(north, east, lat0, lon0)
        assert -math.pi <= lon <= math.pi
        n, e = to_ne(lat, lon, lat0, lon0)
        assert n == pytest.approx(north, abs=1e-6) and e == pytest.approx(east, abs=1e-6)


def test_a_fix_across_the_antimeridian_is_metres_away_not_the_earth_around() -> None:
    lat0 = math.radians(-17.8)  # Fiji
    north, east = to_ne(lat0, math.radians(-179.999), lat0, math.radians(179.999))
    assert north == 0.0
    assert east == pytest.approx(212.0, abs=1.0)  # 0.002 deg of longitude at 17.8 deg S


def test_near_the_origin_the_bits_are_those_of_the_plain_difference() -> None:
    # the wrap only acts past +-180 deg: recordings replay to the same floats as before
    lat0, lon0 = 0.89, -1.99
    lat, lon = lat0 + 1e-4, lon0 - 2e-4
    _, east = to_ne(lat, lon, lat0, lon0)
    _, metres_per_radian = to_ne(lat0, lon0 + 1.0, lat0, lon0)
    assert east == (lon - lon0) * metres_per_radian
