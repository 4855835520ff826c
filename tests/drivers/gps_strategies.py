"""Hypothesis strategies for GPS records on the wire grids of NMEA and SiRF, and comparators."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from hypothesis import strategies as st

from drivers.gpstime import NS_PER_S
from drivers.records import FixMode, GpsFix, GpsTimeMark, SatelliteInfo, SatelliteView, Stamp

STAMP = Stamp(arrival_ns=0)
# 1990..2070: inside NMEA's two-digit-year window and the SiRF 10-bit week window tests use
T_MIN_S, T_MAX_S = 631_152_000, 3_155_760_000


def utc_ns(step_ns: int) -> st.SearchStrategy[int]:
    return st.integers(T_MIN_S * NS_PER_S // step_ns, T_MAX_S * NS_PER_S // step_ns).map(
        lambda k: k * step_ns
    )


def _grid(lo: float, hi: float, step: float) -> st.SearchStrategy[float]:
    return st.integers(round(lo / step), round(hi / step)).map(lambda k: k * step)


@st.composite
def nmea_fixes(draw: Any, with_time_when_no_fix: bool) -> GpsFix:
    mode = draw(st.sampled_from(list(FixMode)))
    num_sats = draw(st.none() | st.integers(0, 12))
    hdop = draw(st.none() | _grid(0.5, 50.0, 0.1))
    pdop = draw(st.none() | _grid(0.5, 50.0, 0.1))
    if mode == FixMode.NO_FIX:
        time = draw(utc_ns(10_000_000)) if with_time_when_no_fix else None
        return GpsFix(STAMP, "test", time, mode, num_sats=num_sats, hdop=hdop, pdop=pdop)
    return GpsFix(
        STAMP,
        "test",
        draw(utc_ns(10_000_000)),
        mode,
        lat_rad=math.radians(draw(st.floats(-89.99, 89.99))),
        lon_rad=math.radians(draw(st.floats(-179.99, 179.99))),
        alt_m=draw(_grid(-100.0, 9000.0, 0.1)) if mode == FixMode.FIX_3D else None,
        speed_mps=draw(st.floats(0.0, 100.0)),
        track_rad=math.radians(draw(st.floats(0.0, 359.99))),
        num_sats=num_sats,
        hdop=hdop,
        pdop=pdop,
    )


def close(a: float | None, b: float | None, tol: float) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= tol


def close_angle(a: float | None, b: float | None, tol: float) -> bool:
    if a is None or b is None:
        return a is None and b is None
    d = (a - b + math.pi) % (2 * math.pi) - math.pi
    return abs(d) <= tol


def same_fix(
    tol_deg: float, tol_speed: float, tol_track_deg: float, tol_alt: float, tol_dop: float
) -> Callable[[GpsFix, GpsFix], bool]:
    tol_rad = math.radians(tol_deg)

    def same(got: GpsFix, want: GpsFix) -> bool:
        return (
            got.time_utc_ns == want.time_utc_ns
            and got.fix_mode == want.fix_mode
            and close(got.lat_rad, want.lat_rad, tol_rad)
            and close(got.lon_rad, want.lon_rad, tol_rad)
            and close(got.alt_m, want.alt_m, tol_alt)
            and close(got.speed_mps, want.speed_mps, tol_speed)
            and close_angle(got.track_rad, want.track_rad, math.radians(tol_track_deg))
            and got.num_sats == want.num_sats
            and close(got.hdop, want.hdop, tol_dop)
            and close(got.pdop, want.pdop, tol_dop)
        )

    return same


@st.composite
def satellite_views(draw: Any) -> SatelliteView:
    prns = draw(st.lists(st.integers(1, 32), unique=True, max_size=12))
    sats = tuple(
        SatelliteInfo(
            prn,
            math.radians(draw(st.integers(0, 90))),
            math.radians(draw(st.integers(0, 359))),
            draw(st.none() | st.integers(0, 99).map(float)),
            None,
        )
        for prn in prns
    )
    return SatelliteView(STAMP, "test", sats)


def same_view(got: SatelliteView, want: SatelliteView) -> bool:
    if len(got.satellites) != len(want.satellites):
        return False
    tol = math.radians(0.51)
    return all(
        g.prn == w.prn
        and close(g.elevation_rad, w.elevation_rad, tol)
        and close_angle(g.azimuth_rad, w.azimuth_rad, tol)
        and close(g.snr_dbhz, w.snr_dbhz, 0.51)
        for g, w in zip(got.satellites, want.satellites, strict=True)
    )


def time_marks(step_ns: int) -> st.SearchStrategy[GpsTimeMark]:
    return utc_ns(step_ns).map(lambda t: GpsTimeMark(STAMP, "test", t))


def same_time_mark(got: GpsTimeMark, want: GpsTimeMark) -> bool:
    return got.utc_ns == want.utc_ns
