"""RTKLIB ``.pos`` solution text -> GpsFix + TruthState, in every layout RTKLIB writes.

A ``.pos`` file is ``%`` header lines, then one line per epoch: the time, the position,
then ``Q ns`` and the standard deviations.  RTKLIB's options choose the layout, and
the header says which was chosen (RTKLIB reads its own files the same way):

* time system: the last header line naming ``GPST``, ``UTC`` or ``JST`` (UTC+9 h)
  wins (the column titles come last); no header: GPST;
* time: ``yyyy/mm/dd hh:mm:ss[.sss]`` in that system, or ``wwww ssss.sss``: week and
  time of week counted from 1980-01-06 00:00 in that system (RTKLIB turns the time into
  UTC, or JST, before it splits it into week and time of week);
* position, by the column titles: ``latitude(deg)`` (default)::

      lat lon height Q ns sdn sde sdu sdne sdeu sdun age ratio [vn ve vu sdvn sdve sdvu ...]

  ``latitude(d'")``: lat and lon as ``d m s`` (the sign on the degrees, ``-0`` too);
  ``x-ecef(m)``: ``x y z Q ns sdx sdy sdz sdxy sdyz sdzx age ratio [vx vy vz sdvx ...]``
  (covariances rotated into north/east here); ``e-baseline(m)``:
  ``e n u Q ns sde sdn sdu ...`` from the base in the ``% ref pos`` header line;
* field separator: the character after those titles (blank by default).

Velocities are north/east/UP in the lat/lon layouts (NED here), ECEF in the ECEF one;
a velocity or standard deviation that is not finite is left out of the fix (unknown).
Q: 1 fix, 2 float, 3 sbas, 4 dgps, 5 single, 6 ppp (7 dead reckoning in some forks).
Lines that do not parse are counted and skipped, with the reason; so are epochs out of
time order (``drive_csv.in_time_order``).
"""

from __future__ import annotations

import datetime as dt
import math
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace

from drivers.gpstime import gps_to_utc_ns, utc_datetime_to_ns, utc_to_gps
from drivers.records import GpsFix, TruthState
from drivers.sirf.ecef import ecef_to_ned, ned_to_ecef, to_ecef, to_geodetic
from replay.importers.drive_csv import (
    TRUTH_MAX_QUALITY,
    ParseStats,
    epoch_records,
    largest_sigma,
    make_fix,
    records_in_time_order,
    solution_kept,
)

NS_PER_S = 1_000_000_000
JST_OFFSET_NS = 9 * 3600 * NS_PER_S
SECONDS_PER_WEEK = 604_800

# column titles that name the position layout, as RTKLIB writes (and reads) them
_POSITION_TITLES = (
    ("x-ecef(m)", "xyz"),
    ("latitude(d'\")", "llh-dms"),
    ("latitude(deg)", "llh"),
    ("e-baseline(m)", "enu"),
)
_POSITION_FIELDS = {"llh": 3, "llh-dms": 7, "xyz": 3, "enu": 3}
_CALENDAR = re.compile(r"\s*(\d+)/(\d+)/(\d+)\s+(\d+):(\d+):(\d+)(?:\.(\d*))?")


class PosFormatError(ValueError):
    """A line that does not fit the file's layout."""


@dataclass(frozen=True)
class PosLayout:
    """How a ``.pos`` file is written, read off its header (RTKLIB's defaults without one)."""

    time_system: str = "GPST"  # GPST, UTC or JST
    position: str = "llh"  # llh, llh-dms, xyz or enu
    separator: str = " "
    ref_ecef: tuple[float, float, float] | None = None  # the base, for e/n/u baselines


def layout_from_header(lines: Iterable[str]) -> PosLayout:
    """The layout the ``%`` header lines describe (later lines override earlier ones)."""
    layout = PosLayout()
    ref_text: str | None = None
    for line in lines:
        layout = _header_line(line, layout)
        if "ref pos" in line and ":" in line:
            ref_text = line.split(":", 1)[1]
    if ref_text is not None:
        layout = replace(layout, ref_ecef=_reference_position(ref_text, layout))
    return layout


def _header_line(line: str, layout: PosLayout) -> PosLayout:
    if "GPST" in line:
        layout = replace(layout, time_system="GPST")
    elif "UTC" in line:
        layout = replace(layout, time_system="UTC")
    elif "JST" in line:
        layout = replace(layout, time_system="JST")
    for title, position in _POSITION_TITLES:
        at = line.find(title)
        if at >= 0:
            after = line[at + len(title) : at + len(title) + 1]
            separator = " " if after in ("", " ", "\t", "\n", "\r") else after
            return replace(layout, position=position, separator=separator)
    return layout


def _reference_position(text: str, layout: PosLayout) -> tuple[float, float, float] | None:
    """``% ref pos : ...``: ECEF in the ECEF layout, else lat/lon/height (deg or d m s)."""
    try:
        cells = _fields(text, layout.separator)
        values = [float(v) for v in cells]
        if layout.position == "xyz" and len(values) >= 3:
            return values[0], values[1], values[2]
        if layout.position == "llh-dms" and len(values) >= 7:
            lat, lon = _dms(cells[0:3]), _dms(cells[3:6])
            return to_ecef(math.radians(lat), math.radians(lon), values[6])
        if len(values) >= 3:
            return to_ecef(math.radians(values[0]), math.radians(values[1]), values[2])
    except ValueError:
        pass
    return None


def parse_pos(
    lines: Iterable[str],
    *,
    source: str = "import:rtklib",
    max_quality: int = 6,
    truth_max_quality: int = TRUTH_MAX_QUALITY,
    stats: ParseStats | None = None,
) -> Iterator[GpsFix | TruthState]:
    """``.pos`` lines -> per epoch a GpsFix then (Q up to ``truth_max_quality``) a
    TruthState; Q above ``max_quality`` (and Q 0, no solution) skipped."""
    stats = stats if stats is not None else ParseStats()
    yield from records_in_time_order(
        _epochs(lines, source, max_quality, truth_max_quality, stats), stats
    )


def _epochs(
    lines: Iterable[str],
    source: str,
    max_quality: int,
    truth_max_quality: int,
    stats: ParseStats,
) -> Iterator[tuple[int, tuple[GpsFix | TruthState, ...]]]:
    header: list[str] = []
    layout: PosLayout | None = None
    for line_no, line in enumerate(lines, start=1):
        text = (line.removeprefix("\ufeff") if line_no == 1 else line).strip()  # a BOM
        if not text:
            continue
        if text.startswith("%"):
            header.append(text)
            layout = None  # a header line further down the file changes the layout
            continue
        if layout is None:
            layout = layout_from_header(header)
        stats.rows += 1
        try:
            quality, fix = parse_epoch(text, layout, source=source)
        except (ValueError, OverflowError) as exc:  # PosFormatError included; int(inf)
            stats.reject(line_no, str(exc))
            continue
        if not solution_kept(quality, max_quality):
            continue
        assert fix.time_utc_ns is not None  # every layout has a time
        yield fix.time_utc_ns, epoch_records(fix, quality, truth_max_quality)


def parse_epoch(
    text: str, layout: PosLayout, *, source: str = "import:rtklib"
) -> tuple[int, GpsFix]:
    """One solution line -> (Q, GpsFix); raises PosFormatError (a ValueError) on a bad line."""
    time_ns, week, sow, rest = _epoch_time(text, layout)
    cells = _fields(rest, layout.separator)
    k = _POSITION_FIELDS[layout.position]
    if len(cells) < k + 5:
        raise PosFormatError(
            f"{len(cells)} fields after the time, expected at least {k + 5} "
            f"({layout.position} position, Q, ns, 3 standard deviations)"
        )
    values = [float(v) for v in cells[k:]]
    quality, nsat = int(values[0]), int(values[1])  # written as 1.0000000 by some tools
    sd = values[2:5]
    cross = values[5:8] if len(values) > 8 else [0.0, 0.0, 0.0]  # as RTKLIB: i + 3 < n
    after = 8 if len(values) > 8 else 5
    after += 2  # age, ratio
    vel = values[after : after + 3] if len(values) >= after + 3 else None
    sd_vel = values[after + 3 : after + 6] if len(values) >= after + 6 else None
    lat, lon, h, sd_ne, vel_ned, sd_v = _position(
        layout, cells[:k], sd=sd, cross=cross, vel=vel, sd_vel=sd_vel
    )
    if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(h)):
        raise PosFormatError("position is not finite")
    fix = make_fix(
        time_ns, week=week, sow=sow, lat_deg=lat, lon_deg=lon, h_m=h, quality=quality,
        nsat=nsat, sd_ne=sd_ne, vel_ned=vel_ned, sd_vel=sd_v, source=source,
    )  # fmt: skip
    return quality, fix


def _epoch_time(text: str, layout: PosLayout) -> tuple[int, int, float, str]:
    """(UTC ns, GPS week, time of week, the rest of the line)."""
    calendar = _CALENDAR.match(text)
    if calendar is not None:
        year, month, day, hour, minute, second = (int(g) for g in calendar.groups()[:6])
        if year < 100:
            year += 2000 if year < 80 else 1900
        fraction_ns = int(((calendar.group(7) or "") + "000000000")[:9])
        try:
            midnight = dt.datetime(year, month, day, tzinfo=dt.UTC)
        except ValueError:
            raise PosFormatError(f"no such date {year}/{month}/{day}") from None
        seconds = (hour * 60 + minute) * 60 + second  # added as written (23:59:60 too)
        written_ns = utc_datetime_to_ns(midnight) + seconds * NS_PER_S + fraction_ns
        rest = text[calendar.end() :].lstrip()
        if layout.separator != " " and rest.startswith(layout.separator):
            rest = rest[1:]
        return (*_in_time_system(written_ns, layout.time_system), rest)
    week, sow = _week_tow(text, layout)
    rest = _after_fields(text, layout.separator, 2)
    if layout.time_system == "GPST":
        return gps_to_utc_ns(week, sow), week, sow, rest  # the GPS week and tow as written
    # a UTC or JST time that RTKLIB split into week and tow as if it were GPST
    written_ns = gps_to_utc_ns(week, sow, leap_seconds=0)
    return (*_in_time_system(written_ns, layout.time_system), rest)


def _in_time_system(written_ns: int, time_system: str) -> tuple[int, int, float]:
    """(UTC ns, GPS week, time of week) of a time written in ``time_system``;
    ``written_ns`` is what is written, read as if it were UTC."""
    if time_system == "GPST":
        week, sow = utc_to_gps(written_ns, leap_seconds=0)
        return gps_to_utc_ns(week, sow), week, sow
    utc_ns = written_ns - (JST_OFFSET_NS if time_system == "JST" else 0)
    week, sow = utc_to_gps(utc_ns)
    return utc_ns, week, sow


def _week_tow(text: str, layout: PosLayout) -> tuple[int, float]:
    cells = _fields(text, layout.separator)
    if len(cells) < 2:
        raise PosFormatError("no time: expected 'yyyy/mm/dd hh:mm:ss' or 'week tow'")
    try:
        week_f, sow = float(cells[0]), float(cells[1])
    except ValueError:
        raise PosFormatError("no time: expected 'yyyy/mm/dd hh:mm:ss' or 'week tow'") from None
    if not (0 <= week_f <= 3000 and week_f == int(week_f) and 0 <= sow < SECONDS_PER_WEEK):
        raise PosFormatError(f"time {cells[0]} {cells[1]} is not a GPS week and time of week")
    return int(week_f), sow


def _position(
    layout: PosLayout,
    cells: list[str],
    *,
    sd: list[float],
    cross: list[float],
    vel: list[float] | None,
    sd_vel: list[float] | None,
) -> tuple[
    float, float, float, tuple[float, float], tuple[float, float, float] | None, float | None
]:
    """lat deg, lon deg, height, (sd north, sd east), NED velocity, horizontal velocity sd."""
    if layout.position in ("llh", "llh-dms"):
        if layout.position == "llh":
            lat, lon, h = (float(c) for c in cells)
        else:
            lat, lon, h = _dms(cells[0:3]), _dms(cells[3:6]), float(cells[6])
        vel_ned = None if vel is None else (vel[0], vel[1], -vel[2])  # NEU -> NED
        sd_v = None if sd_vel is None or vel is None else largest_sigma(sd_vel[0], sd_vel[1])
        return lat, lon, h, (sd[0], sd[1]), vel_ned, sd_v
    if layout.position == "xyz":
        x, y, z = (float(c) for c in cells)
        lat_r, lon_r, h = to_geodetic(x, y, z)
        sd_ne = _north_east_sd(lat_r, lon_r, _covariance(sd, cross))
        vel_ned = None if vel is None else ecef_to_ned(lat_r, lon_r, vel[0], vel[1], vel[2])
        sd_v = None
        if vel is not None and sd_vel is not None:
            sd_v = largest_sigma(
                *_north_east_sd(lat_r, lon_r, _covariance(sd_vel, [0.0, 0.0, 0.0]))
            )
        return math.degrees(lat_r), math.degrees(lon_r), h, sd_ne, vel_ned, sd_v
    # e/n/u baseline from the base in the header
    if layout.ref_ecef is None:
        raise PosFormatError("e/n/u baseline without a usable '% ref pos' header line")
    e, n, u = (float(c) for c in cells)
    bx, by, bz = layout.ref_ecef
    blat, blon, _ = to_geodetic(bx, by, bz)
    dx, dy, dz = ned_to_ecef(blat, blon, n, e, -u)
    lat_r, lon_r, h = to_geodetic(bx + dx, by + dy, bz + dz)
    return math.degrees(lat_r), math.degrees(lon_r), h, (sd[1], sd[0]), None, None


def _covariance(sd: list[float], cross: list[float]) -> list[list[float]]:
    """x/y/z covariance from RTKLIB's standard deviations and signed square roots."""
    xy, yz, zx = (math.copysign(c * c, c) for c in cross)
    return [[sd[0] ** 2, xy, zx], [xy, sd[1] ** 2, yz], [zx, yz, sd[2] ** 2]]


def _north_east_sd(lat: float, lon: float, p: list[list[float]]) -> tuple[float, float]:
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    north = (-sl * co, -sl * so, cl)
    east = (-so, co, 0.0)

    def variance(u: tuple[float, float, float]) -> float:
        return sum(u[i] * p[i][j] * u[j] for i in range(3) for j in range(3))

    return math.sqrt(max(variance(north), 0.0)), math.sqrt(max(variance(east), 0.0))


def _dms(cells: list[str]) -> float:
    """``d m s`` -> degrees; the sign is the degrees' (RTKLIB writes ``-0`` for -0.5 deg)."""
    d, m, s = (float(c) for c in cells)
    sign = -1.0 if cells[0].lstrip().startswith("-") else 1.0
    return sign * (abs(d) + m / 60.0 + s / 3600.0)


def _fields(text: str, separator: str) -> list[str]:
    if separator == " ":
        return text.split()
    return [cell.strip() for cell in text.split(separator) if cell.strip()]


def _after_fields(text: str, separator: str, count: int) -> str:
    if separator == " ":
        parts = text.split(maxsplit=count)
        return parts[count] if len(parts) > count else ""
    parts = text.split(separator, count)
    return parts[count] if len(parts) > count else ""
