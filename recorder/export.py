"""Positions and poses of a recording as CSV, GeoJSON or GPX (degrees at this edge).

Tracks come from the GPS fix channels (``/<port>/fix``, positions only),
the fused poses (``/pose``) and the reference trajectory (``/truth``), one
track per channel.  Times are the measurement times (publish_time), UTC.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape, quoteattr

from drivers.gpstime import utc_ns_to_iso
from drivers.records import GpsFix, TruthState
from fusion.pose import Pose
from recorder.reader import read_messages

FORMATS = ("csv", "geojson", "gpx")


@dataclass(frozen=True, slots=True)
class TrackPoint:
    track: str  # the channel
    time_ns: int
    lat_deg: float
    lon_deg: float
    alt_m: float | None = None
    heading_deg: float | None = None
    speed_mps: float | None = None
    north_m: float | None = None
    east_m: float | None = None
    sigma_north_m: float | None = None
    sigma_east_m: float | None = None
    fix_mode: int | None = None


CSV_COLUMNS = (
    "track",
    "time_utc",
    "time_ns",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "heading_deg",
    "speed_mps",
    "north_m",
    "east_m",
    "sigma_north_m",
    "sigma_east_m",
    "fix_mode",
)


def _deg(rad: float | None) -> float | None:
    return None if rad is None else math.degrees(rad)


def _speed(vel_n: float | None, vel_e: float | None) -> float | None:
    return None if vel_n is None or vel_e is None else math.hypot(vel_n, vel_e)


def track_points(path: str | Path, topics: Iterable[str] | None = None) -> list[TrackPoint]:
    wanted = None if topics is None else set(topics)
    points = []
    for m in read_messages(path, topics=wanted):
        r = m.record
        if isinstance(r, GpsFix) and r.lat_rad is not None and r.lon_rad is not None:
            points.append(
                TrackPoint(
                    m.topic,
                    m.publish_time_ns,
                    math.degrees(r.lat_rad),
                    math.degrees(r.lon_rad),
                    alt_m=r.alt_m,
                    heading_deg=_deg(r.track_rad),
                    speed_mps=r.speed_mps,
                    sigma_north_m=r.sigma_n_m,
                    sigma_east_m=r.sigma_e_m,
                    fix_mode=int(r.fix_mode),
                )
            )
        elif isinstance(r, Pose):
            points.append(
                TrackPoint(
                    m.topic,
                    r.time_ns,
                    math.degrees(r.lat_rad),
                    math.degrees(r.lon_rad),
                    heading_deg=math.degrees(r.heading_rad),
                    speed_mps=_speed(r.vel_n, r.vel_e),
                    north_m=r.north_m,
                    east_m=r.east_m,
                    sigma_north_m=r.sigma_north_m,
                    sigma_east_m=r.sigma_east_m,
                )
            )
        elif isinstance(r, TruthState):
            points.append(
                TrackPoint(
                    m.topic,
                    r.time_ns,
                    math.degrees(r.lat_rad),
                    math.degrees(r.lon_rad),
                    alt_m=r.alt_m,
                    heading_deg=_deg(r.heading_rad),
                    speed_mps=_speed(r.vel_n, r.vel_e),
                )
            )
    return points


def _tracks(points: list[TrackPoint]) -> dict[str, list[TrackPoint]]:
    tracks: dict[str, list[TrackPoint]] = {}
    for p in points:
        tracks.setdefault(p.track, []).append(p)
    return tracks


def to_csv(points: list[TrackPoint]) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for p in points:
        row: list[Any] = [p.track, utc_ns_to_iso(p.time_ns, 6), p.time_ns]
        row += [p.lat_deg, p.lon_deg, p.alt_m, p.heading_deg, p.speed_mps]
        row += [p.north_m, p.east_m, p.sigma_north_m, p.sigma_east_m, p.fix_mode]
        w.writerow(["" if v is None else (f"{v:.9f}" if isinstance(v, float) else v) for v in row])
    return out.getvalue()


def to_geojson(points: list[TrackPoint]) -> str:
    """One Feature per track: a LineString, or a Point for a track of one point (RFC 7946
    needs two or more positions in a LineString).

    Positions are [lon, lat] only: RFC 7946 makes a third element the height above the
    WGS-84 ellipsoid, and the recorded altitude is mostly above mean sea level (NMEA GGA,
    SiRF MID 41; the geoid separation is not recorded), so it goes in the property
    ``alt_m`` instead, one value per point as ``times_utc`` (docs/recording.md).
    """
    features = []
    for track, pts in _tracks(points).items():
        coords = [[p.lon_deg, p.lat_deg] for p in pts]
        geometry: dict[str, Any] = (
            {"type": "Point", "coordinates": coords[0]}
            if len(coords) == 1
            else {"type": "LineString", "coordinates": coords}
        )
        properties: dict[str, Any] = {
            "track": track,
            "points": len(pts),
            "start_utc": utc_ns_to_iso(pts[0].time_ns, 3),
            "end_utc": utc_ns_to_iso(pts[-1].time_ns, 3),
            "times_utc": [utc_ns_to_iso(p.time_ns, 3) for p in pts],
        }
        if any(p.alt_m is not None for p in pts):
            properties["alt_m"] = [p.alt_m for p in pts]
        features.append({"type": "Feature", "geometry": geometry, "properties": properties})
    return json.dumps({"type": "FeatureCollection", "features": features}, indent=1) + "\n"


def to_gpx(points: list[TrackPoint]) -> str:
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<gpx version="1.1" creator="memsnav" xmlns="http://www.topografix.com/GPX/1/1">',
    ]
    for track, pts in _tracks(points).items():
        lines.append(f"  <trk><name>{escape(track)}</name><trkseg>")
        for p in pts:
            attrs = f"lat={quoteattr(f'{p.lat_deg:.9f}')} lon={quoteattr(f'{p.lon_deg:.9f}')}"
            inner = "" if p.alt_m is None else f"<ele>{p.alt_m:.3f}</ele>"
            inner += f"<time>{utc_ns_to_iso(p.time_ns, 3)}</time>"
            lines.append(f"    <trkpt {attrs}>{inner}</trkpt>")
        lines.append("  </trkseg></trk>")
    lines.append("</gpx>")
    return "\n".join(lines) + "\n"


def export(path: str | Path, fmt: str, topics: Iterable[str] | None = None) -> str:
    return format_points(track_points(path, topics), fmt)


def format_points(points: list[TrackPoint], fmt: str) -> str:
    """``points`` in one of FORMATS."""
    if fmt == "csv":
        return to_csv(points)
    if fmt == "geojson":
        return to_geojson(points)
    if fmt == "gpx":
        return to_gpx(points)
    raise ValueError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
