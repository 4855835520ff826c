"""RTKLIB .pos times in each time system (GPST, UTC, JST) and each time layout (calendar,
GPS week and time of week) give the same UTC instant.

RTKLIB writes week/tow in UTC and JST too: ``outsols`` (solution.c) first turns the time
into the chosen system (``gpst2utc``, then + 9 h for JST) and then splits it with
``time2gpst`` into week and seconds as if it were GPST. The writer below does the same.
"""

from __future__ import annotations

import datetime as dt
import math

import pytest

from drivers.gpstime import GPS_EPOCH_UTC_NS, NS_PER_S, WEEK_NS, gps_to_utc_ns
from drivers.records import GpsFix
from replay.importers import rtklib_pos
from replay.importers.drive_csv import ParseStats
from tests.support.shared import drive0708

JST_NS = 9 * 3600 * NS_PER_S
# GPS week, time of week: 5 s into the week (in UTC still the week before), an ordinary
# epoch, 13 min before the week ends (in JST already the next week)
EPOCHS = [(2374, 5.0), (2374, 243258.5), (2374, 604000.25)]


def _written_ns(week: int, tow: float, system: str) -> int:
    """The epoch as RTKLIB shifts it before writing it: the instant whose UTC reading is
    the text in the file (GPST: the GPS time read without leap seconds)."""
    if system == "GPST":
        return gps_to_utc_ns(week, tow, leap_seconds=0)
    return gps_to_utc_ns(week, tow) + (JST_NS if system == "JST" else 0)


def _time_text(written_ns: int, layout: str) -> str:
    if layout == "calendar":
        seconds, frac = divmod(written_ns, NS_PER_S)
        t = dt.datetime.fromtimestamp(seconds, tz=dt.UTC)
        return t.strftime("%Y/%m/%d %H:%M:%S") + f".{frac // 1_000_000:03d}"
    week, rest = divmod(written_ns - GPS_EPOCH_UTC_NS, WEEK_NS)  # time2gpst
    return f"{week:4d} {rest / NS_PER_S:10.3f}"


def pos_file(system: str, layout: str) -> list[str]:
    lines = [f"%  {system:<22} latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)"]
    for i, (week, tow) in enumerate(EPOCHS):
        time = _time_text(_written_ns(week, tow, system), layout)
        lines.append(f"{time} {40.0 + i:14.9f} -105.1 1600.0 1 20 0.01 0.01 0.02")
    return lines


def test_every_time_system_in_both_layouts_gives_the_same_instant() -> None:
    """UTC week/tow came out 18 s early (its leap seconds), JST week/tow 9 h 18 s."""
    expected = [gps_to_utc_ns(week, tow) for week, tow in EPOCHS]
    for system in ("GPST", "UTC", "JST"):
        for layout in ("calendar", "week"):
            stats = ParseStats()
            lines = pos_file(system, layout)
            fixes = [r for r in rtklib_pos.parse_pos(lines, stats=stats) if isinstance(r, GpsFix)]
            case = f"{system} {layout}: {lines[1:]}"
            assert stats.bad == 0, case
            assert [f.time_utc_ns for f in fixes] == expected, case
            assert [(f.gps_week, f.gps_tow_s) for f in fixes] == [
                (week, pytest.approx(tow, abs=1e-9)) for week, tow in EPOCHS
            ], case
            assert [f.lat_rad for f in fixes] == [
                pytest.approx(math.radians(40.0 + i)) for i in range(3)
            ]


@pytest.mark.parametrize("system", ["UTC", "JST"])
def test_drive0708_pos_rewritten_as_week_and_tow_reads_the_same(system: str) -> None:
    """The real .pos (GPST calendar) rewritten as RTKLIB would with out-timesys=utc or
    jst and out-timeform=tow: the same fixes, to the nanosecond (the reviewer's utc_tow:
    every fix 18 s early and 72 epochs lost)."""
    lines = (drive0708() / "raw" / "gnss_1934_sf.pos").read_text().splitlines()
    rewritten = []
    for line in lines:
        if line.startswith("%"):
            rewritten.append(line.replace("GPST", f"{system:<4}"))
            continue
        date, clock, rest = line.split(maxsplit=2)
        gpst = dt.datetime.strptime(f"{date} {clock}", "%Y/%m/%d %H:%M:%S.%f")
        utc = gpst - dt.timedelta(seconds=18)  # GPS - UTC in 2025
        shown = utc + dt.timedelta(hours=9 if system == "JST" else 0)
        us = (shown - dt.datetime(1980, 1, 6)) // dt.timedelta(microseconds=1)
        week, us = divmod(us, 604_800 * 10**6)
        rewritten.append(f"{week} {us // 10**6}.{us % 10**6 // 1000:03d} {rest}")
    original = list(rtklib_pos.parse_pos(lines))
    stats = ParseStats()
    assert list(rtklib_pos.parse_pos(rewritten, stats=stats)) == original
    assert stats.bad == 0 and stats.records == 1200
