"""The filter's output: one fused navigation solution."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from drivers.records import TimeQuality


class Integrity(enum.StrEnum):
    """How far a pose can be trusted (see docs/filter.md, "Integrity")."""

    OK = "ok"  # aided recently, innovations consistent with the covariance
    COASTING = "coasting"  # no GPS position used for a while: dead reckoning
    DEGRADED = "degraded"  # innovations inconsistent or a limit exceeded; sigma inflated
    RESET = "reset"  # the first poses after a reset of the state (see Navigator.resets)
    INVALID = "invalid"  # the state is not usable (held back by a full re-initialisation)


@dataclass(frozen=True, slots=True)
class Pose:
    """Fused 2-D pose at a measurement time.

    ``time_ns`` is UTC ns on the GPS-locked scale (see drivers.records).
    ``north_m``/``east_m`` are in the local tangent plane whose origin is
    ``origin_lat_rad``/``origin_lon_rad`` (the first GPS fix).  Standard
    deviations are 1-sigma from the filter covariance.
    """

    time_ns: int
    lat_rad: float
    lon_rad: float
    north_m: float
    east_m: float
    vel_n: float
    vel_e: float
    heading_rad: float  # true heading of the body x axis, from north, clockwise
    sigma_north_m: float
    sigma_east_m: float
    sigma_vel_n: float
    sigma_vel_e: float
    sigma_heading_rad: float
    model_set: str
    gps_age_s: float | None  # seconds since the last GPS position update, None before any
    time_quality: TimeQuality
    origin_lat_rad: float
    origin_lon_rad: float
    integrity: Integrity = Integrity.OK


new_pose = Pose
"""The older name of ``Pose`` (fusion/navigator.py still builds poses by it)."""
