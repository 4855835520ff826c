"""RTKLIB ``.pos`` solution text (lat/lon/height format) -> GpsFix + TruthState.

Header lines start with ``%``; the last one names the columns.  Data lines::

    2025/07/08 19:34:18.499  lat(deg) lon(deg) height(m) Q ns sdn sde sdu sdne sdeu sdun
    age ratio [vn ve vu sdvn sdve sdvu sdvne sdveu sdvun]

The time is GPST unless the header says ``UTC`` (RTKLIB's ``% (... GPST ...)`` / ``UTC``
column title).  Velocities, where present, are north/east/UP (converted to NED here).
Q: 1 fix, 2 float, 3 sbas, 4 dgps, 5 single, 6 ppp.  Lines that do not parse are counted
and skipped.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterable, Iterator
from dataclasses import replace

from drivers.gpstime import gps_to_utc_ns, utc_datetime_to_ns, utc_to_gps
from drivers.records import GpsFix, TruthState
from replay.importers.drive_csv import ParseStats, make_fix

_MIN_FIELDS = 14  # date, time, lat, lon, h, Q, ns, sdn, sde, sdu, sdne, sdeu, sdun, age (ratio opt)


def parse_pos(
    lines: Iterable[str],
    *,
    source: str = "import:rtklib",
    max_quality: int = 6,
    stats: ParseStats | None = None,
) -> Iterator[GpsFix | TruthState]:
    """``.pos`` lines -> per epoch a GpsFix then a TruthState; Q above ``max_quality`` skipped."""
    stats = stats if stats is not None else ParseStats()
    is_utc = False
    for line_no, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        if text.startswith("%"):
            if "UTC" in text and "latitude" in text:
                is_utc = True
            continue
        stats.rows += 1
        cells = text.split()
        if len(cells) < _MIN_FIELDS:
            stats.reject(line_no, f"{len(cells)} fields, expected at least {_MIN_FIELDS}")
            continue
        try:
            stamp = dt.datetime.strptime(f"{cells[0]} {cells[1]}", "%Y/%m/%d %H:%M:%S.%f")
            lat, lon, h = (float(x) for x in cells[2:5])
            quality, nsat = int(float(cells[5])), int(float(cells[6]))
            sd_n, sd_e = float(cells[7]), float(cells[8])
            vel = [float(x) for x in cells[15:18]] if len(cells) >= 21 else None
            sd_v = max(float(cells[18]), float(cells[19])) if vel else None
        except ValueError as exc:
            stats.reject(line_no, str(exc))
            continue
        if quality > max_quality:
            continue
        naive_ns = utc_datetime_to_ns(stamp.replace(tzinfo=dt.UTC))
        if is_utc:
            time_ns = naive_ns
            week, sow = utc_to_gps(time_ns)
        else:
            # the text is GPST written as a calendar date: read it as GPS week/second
            week, sow = utc_to_gps(naive_ns, leap_seconds=0)
            time_ns = gps_to_utc_ns(week, sow)
        vn, ve, vu = vel if vel else (float("nan"),) * 3
        fix = make_fix(
            time_ns, week=week, sow=sow, lat_deg=lat, lon_deg=lon, h_m=h, quality=quality,
            nsat=nsat, sd_ne=(sd_n, sd_e), vel_ned=(vn, ve, -vu),
            sd_vel=sd_v if sd_v is not None else float("nan"), source=source,
        )  # fmt: skip
        if vel is None:
            fix = _without_velocity(fix)
        stats.records += 1
        yield fix
        yield TruthState(
            time_ns=time_ns,
            lat_rad=fix.lat_rad if fix.lat_rad is not None else 0.0,
            lon_rad=fix.lon_rad if fix.lon_rad is not None else 0.0,
            alt_m=h,
            vel_n=fix.vel_n,
            vel_e=fix.vel_e,
            source=source,
        )


def _without_velocity(fix: GpsFix) -> GpsFix:
    return replace(
        fix, vel_n=None, vel_e=None, vel_d=None, speed_mps=None, track_rad=None, sigma_vel_mps=None
    )
