"""Magnetic declination: from a configured value, or from the World Magnetic Model.

Declination D is east-positive: true heading = magnetic heading + D.  The
paper added 17.183 deg E (NRCan CGRF, University of Calgary campus, 2008,
+-0.5 deg) to the HMR3300 heading.

The model is pygeomag's WMM; its default coefficients are WMM-2025, valid
2025.0-2030.0, so they cover this project's dates (2026).  A date outside the
selected model's five-year life span is refused rather than extrapolated:
there is no WMM for 2008 in pygeomag (WMM-2010 starts in 2010), so the
paper's value can only be used as a configured one.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

from pygeomag import GeoMag

from calibration.prepare import ModelInputError

PAPER_CALGARY_2008_DEG = 17.183  # east; Park & Gao 2008 section 3.2


class DeclinationError(ModelInputError):
    """No trustworthy declination for this place and date."""


@dataclass(frozen=True, slots=True)
class Declination:
    degrees: float  # east positive
    source: str  # "config" or the model name, e.g. "WMM-2025"
    uncertainty_deg: float | None = None

    @property
    def radians(self) -> float:
        return math.radians(self.degrees)


def decimal_year(when: dt.datetime) -> float:
    if when.tzinfo is not None:
        when = when.astimezone(dt.UTC).replace(tzinfo=None)
    start = dt.datetime(when.year, 1, 1)
    length = (dt.datetime(when.year + 1, 1, 1) - start).total_seconds()
    return when.year + (when - start).total_seconds() / length


def from_model(lat_deg: float, lon_deg: float, alt_m: float, when: dt.datetime) -> Declination:
    """Declination from the WMM at a GPS position (altitude above the ellipsoid) and date."""
    if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
        raise DeclinationError(f"position {lat_deg}, {lon_deg} is not a latitude/longitude")
    year = decimal_year(when)
    model = GeoMag()
    first, last = model.life_span
    if not first <= year < last:
        raise DeclinationError(
            f"{when:%Y-%m-%d} is outside the {model.model} life span {first:g}-{last:g}: "
            "configure the declination instead (e.g. from NRCan / NOAA for that date)"
        )
    result = model.calculate(lat_deg, lon_deg, alt_m / 1000.0, year)
    uncertainty: float | None
    try:
        uncertainty = float(result.calculate_uncertainty().d)
    except Exception:  # the error model exists for WMM-2015..2025 only
        uncertainty = None
    return Declination(float(result.d), str(model.model), uncertainty)


def declination(
    configured_deg: float | None = None,
    lat_deg: float | None = None,
    lon_deg: float | None = None,
    alt_m: float = 0.0,
    when: dt.datetime | None = None,
) -> Declination:
    """The configured declination if given, else the WMM at the position and date."""
    if configured_deg is not None:
        if not -180.0 <= configured_deg <= 180.0:
            raise DeclinationError(f"configured declination {configured_deg} deg is out of range")
        return Declination(float(configured_deg), "config")
    if lat_deg is None or lon_deg is None or when is None:
        raise DeclinationError(
            "no declination configured and no GPS position and date to compute one"
        )
    return from_model(lat_deg, lon_deg, alt_m, when)


def declination_deg_at(lat_deg: float, lon_deg: float, alt_m: float, utc_ns: int) -> float:
    """WMM declination (deg, east positive) in the form the navigator asks for at its
    first GPS fix (``fusion.navigator.Navigator(magnetic_model=...)``)."""
    when = dt.datetime.fromtimestamp(utc_ns / 1e9, tz=dt.UTC)
    return from_model(lat_deg, lon_deg, alt_m, when).degrees


def true_heading(magnetic_rad: float, decl: Declination) -> float:
    """True heading (rad, 0..2 pi) from a magnetic one."""
    return (magnetic_rad + decl.radians) % (2 * math.pi)
