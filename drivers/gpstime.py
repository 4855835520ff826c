"""GPS time, UTC and the 10-bit week: one place for the arithmetic.

All times are integer nanoseconds.  UTC is counted since the Unix epoch
(1970-01-01T00:00:00Z) the POSIX way (leap seconds not counted); GPS time is
counted since the GPS epoch (1980-01-06T00:00:00Z) with leap seconds counted,
so ``gps = utc - GPS_EPOCH_UTC_NS + leap_seconds * 1e9``.
"""

from __future__ import annotations

import datetime as _dt

NS_PER_S = 1_000_000_000
SECONDS_PER_WEEK = 604_800
WEEK_NS = SECONDS_PER_WEEK * NS_PER_S
GPS_EPOCH_UTC_NS = 315_964_800 * NS_PER_S  # 1980-01-06T00:00:00Z on the Unix scale

# GPS - UTC in seconds, and the UTC instant from which each value holds
# (IERS Bulletin C; no leap second has been announced after 2017-01-01).
_LEAP_TABLE: tuple[tuple[int, int], ...] = tuple(
    (int(_dt.datetime(y, m, 1, tzinfo=_dt.UTC).timestamp()) * NS_PER_S, leap)
    for (y, m, leap) in (
        (1981, 7, 1), (1982, 7, 2), (1983, 7, 3), (1985, 7, 4), (1988, 1, 5),
        (1990, 1, 6), (1991, 1, 7), (1992, 7, 8), (1993, 7, 9), (1994, 7, 10),
        (1996, 1, 11), (1997, 7, 12), (1999, 1, 13), (2006, 1, 14), (2009, 1, 15),
        (2012, 7, 16), (2015, 7, 17), (2017, 1, 18),
    )
)  # fmt: skip


def leap_seconds_at_utc(utc_ns: int) -> int:
    """GPS - UTC (s) in force at a UTC instant, from the built-in table."""
    leap = 0
    for start_ns, value in _LEAP_TABLE:
        if utc_ns >= start_ns:
            leap = value
    return leap


def gps_to_utc_ns(week: int, tow_s: float, leap_seconds: int | None = None) -> int:
    """Full GPS week + time of week -> UTC ns.  Uses the table when leap is unknown."""
    gps_ns = week * WEEK_NS + round(tow_s * NS_PER_S)
    if leap_seconds is not None:
        return GPS_EPOCH_UTC_NS + gps_ns - leap_seconds * NS_PER_S
    # The table is keyed on UTC, which depends on the leap count: start from today's count
    # and look again until it holds (twice at most; a fixed guess of 18 s was 1 s off for
    # up to 5 s after every leap second before 2017).
    leap = 18
    for _ in range(3):
        found = leap_seconds_at_utc(GPS_EPOCH_UTC_NS + gps_ns - leap * NS_PER_S)
        if found == leap:
            break
        leap = found
    return GPS_EPOCH_UTC_NS + gps_ns - leap * NS_PER_S


def utc_to_gps(utc_ns: int, leap_seconds: int | None = None) -> tuple[int, float]:
    """UTC ns -> (full GPS week, time of week in s)."""
    leap = leap_seconds if leap_seconds is not None else leap_seconds_at_utc(utc_ns)
    gps_ns = utc_ns - GPS_EPOCH_UTC_NS + leap * NS_PER_S
    week, rem = divmod(gps_ns, WEEK_NS)
    return week, rem / NS_PER_S


def resolve_week(week_mod_1024: int, reference_utc_ns: int) -> int:
    """Full GPS week from a 10-bit week, choosing the epoch nearest the reference.

    The reference is a date known to be within ~9.8 years of the truth: the
    software's build date for a live receiver, the file date for a capture.
    """
    ref_week, _ = utc_to_gps(reference_utc_ns)
    base = ref_week - (ref_week % 1024)
    candidates = (base - 1024 + week_mod_1024, base + week_mod_1024, base + 1024 + week_mod_1024)
    return min(candidates, key=lambda w: abs(w - ref_week))


def utc_ns_to_iso(utc_ns: int, digits: int = 3) -> str:
    """ISO 8601 with a ``Z`` suffix, e.g. ``2019-04-07T23:59:59.000Z``."""
    sec, frac = divmod(utc_ns, NS_PER_S)
    base = _dt.datetime.fromtimestamp(sec, tz=_dt.UTC).strftime("%Y-%m-%dT%H:%M:%S")
    if digits <= 0:
        return base + "Z"
    return f"{base}.{frac // 10 ** (9 - digits):0{digits}d}Z"


def utc_datetime_to_ns(value: _dt.datetime) -> int:
    """An aware datetime (or naive, taken as UTC) -> UTC ns, exact to the microsecond."""
    if value.tzinfo is None:
        value = value.replace(tzinfo=_dt.UTC)
    delta = value - _dt.datetime(1970, 1, 1, tzinfo=_dt.UTC)
    return (delta.days * 86_400 + delta.seconds) * NS_PER_S + delta.microseconds * 1000
