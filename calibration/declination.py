"""Magnetic declination: from a configured value, or from the World Magnetic Model.

Declination D is east-positive: true heading = magnetic heading + D.  The
paper added 17.183 deg E (NRCan CGRF, University of Calgary campus, 2008,
+-0.5 deg) to the HMR3300 heading.  The model itself (pygeomag's WMM-2025,
valid 2025.0-2030.0, dates outside it refused) is ``fusion.magnetic``, which the
navigator asks at its first fix; there is no WMM for 2008 in pygeomag (WMM-2010
starts in 2010), so the paper's value can only be used as a configured one.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

from calibration.prepare import ModelInputError
from fusion.magnetic import MagneticModelError, wmm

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


def from_model(lat_deg: float, lon_deg: float, alt_m: float, when: dt.datetime) -> Declination:
    """Declination from the WMM at a GPS position (altitude above the ellipsoid) and date."""
    try:
        found = wmm(lat_deg, lon_deg, alt_m, when)
    except MagneticModelError as e:
        raise DeclinationError(str(e)) from None
    return Declination(found.degrees, found.model, found.uncertainty_deg)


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


def true_heading(magnetic_rad: float, decl: Declination) -> float:
    """True heading (rad, 0..2 pi) from a magnetic one."""
    return (magnetic_rad + decl.radians) % (2 * math.pi)
