"""The World Magnetic Model's declination: what the navigator adds to a compass heading.

Declination D is east-positive: true heading = magnetic heading + D.  The model
is pygeomag's WMM; its default coefficients are WMM-2025, valid 2025.0-2030.0.
A date outside the model's five-year life span is refused rather than
extrapolated (the secular variation is only fitted inside it), so a drive from
another epoch needs its declination configured (e.g. the paper's 17.183 deg E
for Calgary in 2008, from NRCan).

The navigator asks :func:`declination_deg_at` once, at its first GPS fix, when
``[filter] declination_deg = "wmm"`` (the default); the calibration toolkit's
``calibration.declination`` builds on :func:`wmm`.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass

from pygeomag import GeoMag


class MagneticModelError(ValueError):
    """The magnetic model has no trustworthy answer for this place and date."""


@dataclass(frozen=True, slots=True)
class ModelDeclination:
    degrees: float  # east positive
    model: str  # e.g. "WMM-2025"
    uncertainty_deg: float | None  # the model's own 1-sigma, where it publishes one


def decimal_year(when: dt.datetime) -> float:
    if when.tzinfo is not None:
        when = when.astimezone(dt.UTC).replace(tzinfo=None)
    start = dt.datetime(when.year, 1, 1)
    length = (dt.datetime(when.year + 1, 1, 1) - start).total_seconds()
    return when.year + (when - start).total_seconds() / length


def wmm(lat_deg: float, lon_deg: float, alt_m: float, when: dt.datetime) -> ModelDeclination:
    """Declination from the WMM at a GPS position (altitude above the ellipsoid) and date."""
    if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
        raise MagneticModelError(f"position {lat_deg}, {lon_deg} is not a latitude/longitude")
    year = decimal_year(when)
    model = GeoMag()
    first, last = model.life_span
    if not first <= year < last:
        raise MagneticModelError(
            f"{when:%Y-%m-%d} is outside the {model.model} life span {first:g}-{last:g}: "
            "configure the declination instead (e.g. from NRCan / NOAA for that date)"
        )
    result = model.calculate(lat_deg, lon_deg, alt_m / 1000.0, year)
    uncertainty: float | None
    try:
        uncertainty = float(result.calculate_uncertainty().d)
    except Exception:  # the error model exists for WMM-2015..2025 only
        uncertainty = None
    return ModelDeclination(float(result.d), str(model.model), uncertainty)


def declination_deg_at(lat_deg: float, lon_deg: float, alt_m: float, utc_ns: int) -> float:
    """WMM declination (deg, east positive) in the form the navigator asks for at its
    first GPS fix (``fusion.navigator.MagneticModel``)."""
    when = dt.datetime.fromtimestamp(utc_ns / 1e9, tz=dt.UTC)
    return wmm(lat_deg, lon_deg, alt_m, when).degrees
