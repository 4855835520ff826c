"""MQTT topics and JSON payloads (the user edge: degrees, ISO 8601 UTC).  See docs/mqtt.md."""

from __future__ import annotations

import json
import math
from typing import Any

from drivers.gpstime import utc_ns_to_iso
from fusion.pose import Pose


def topic(prefix: str, vehicle: str, name: str) -> str:
    """``<prefix>/<vehicle>/<name>``, e.g. ``memsnav/car1/pose``."""
    return f"{prefix}/{vehicle}/{name}"


POSE = "pose"
STATUS = "status"
GPS_FIX = "gps/fix"


def pose_payload(pose: Pose) -> dict[str, Any]:
    """One pose as JSON-ready values; sigmas are 1-sigma from the filter covariance."""
    speed = math.hypot(pose.vel_n, pose.vel_e)
    return {
        "time": utc_ns_to_iso(pose.time_ns, digits=6),
        "time_ns": pose.time_ns,
        "lat_deg": math.degrees(pose.lat_rad),
        "lon_deg": math.degrees(pose.lon_rad),
        "north_m": pose.north_m,
        "east_m": pose.east_m,
        "vel_n_mps": pose.vel_n,
        "vel_e_mps": pose.vel_e,
        "speed_mps": speed,
        "heading_deg": math.degrees(pose.heading_rad) % 360.0,
        "sigma_north_m": pose.sigma_north_m,
        "sigma_east_m": pose.sigma_east_m,
        "sigma_vel_n_mps": pose.sigma_vel_n,
        "sigma_vel_e_mps": pose.sigma_vel_e,
        "sigma_heading_deg": math.degrees(pose.sigma_heading_rad),
        "model_set": pose.model_set,
        "gps_age_s": pose.gps_age_s,
        "time_quality": pose.time_quality.name,
        "integrity": pose.integrity.value,
        "origin_lat_deg": math.degrees(pose.origin_lat_rad),
        "origin_lon_deg": math.degrees(pose.origin_lon_rad),
    }


def dumps(payload: dict[str, Any]) -> bytes:
    """Compact JSON; a non-finite number (a diverged sigma) becomes null, never NaN."""
    return json.dumps(finite_or_null(payload), separators=(",", ":"), default=str).encode()


def finite_or_null(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None (JSON null)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_null(v) for v in value]
    return value


def offline_payload(vehicle: str, reason: str) -> bytes:
    return dumps({"state": "offline", "vehicle": vehicle, "reason": reason})
