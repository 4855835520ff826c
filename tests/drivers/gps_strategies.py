"""Hypothesis strategies for GPS records on the wire grids of NMEA and SiRF, and comparators."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from hypothesis import strategies as st

from drivers.gpstime import NS_PER_S
from drivers.records import (
    ClockStatus,
    FixMode,
    GpsFix,
    GpsTimeMark,
    SatelliteInfo,
    SatelliteView,
    Stamp,
)

STAMP = Stamp(arrival_ns=0)
# 1990..2070: inside NMEA's two-digit-year window and the SiRF 10-bit week window tests use
T_MIN_S, T_MAX_S = 631_152_000, 3_155_760_000


def utc_ns(step_ns: int, t_min_s: int = T_MIN_S, t_max_s: int = T_MAX_S) -> st.SearchStrategy[int]:
    return st.integers(t_min_s * NS_PER_S // step_ns, t_max_s * NS_PER_S // step_ns).map(
        lambda k: k * step_ns
    )


def _grid(lo: float, hi: float, step: float) -> st.SearchStrategy[float]:
    return st.integers(round(lo / step), round(hi / step)).map(lambda k: k * step)


# 10-bit weeks (SiRF) and RMC dates resolve within ~9.8 years of the reference date
# (2026-01-01 by default)
SIRF_T_MIN_S, SIRF_T_MAX_S = 1_483_228_800, 1_956_528_000  # 2017-01-01 .. 2032-01-01


@st.composite
def gps_fixes(
    draw: Any,
    *,
    with_time_when_no_fix: bool = True,
    t_min_s: int = T_MIN_S,
    t_max_s: int = T_MAX_S,
    with_pdop: bool = True,
    dop_step: float = 0.1,
    binary: bool = False,  # binary messages always carry a satellite count
) -> GpsFix:
    mode = draw(st.sampled_from(list(FixMode)))
    num_sats = draw(st.integers(0, 12) if binary else st.none() | st.integers(0, 12))
    hdop = draw(st.none() | _grid(0.6, 50.0, dop_step))
    pdop = draw(st.none() | _grid(0.6, 50.0, dop_step)) if with_pdop else None
    time = utc_ns(10_000_000, t_min_s, t_max_s)
    if mode == FixMode.NO_FIX:
        t = draw(time) if with_time_when_no_fix else None
        return GpsFix(STAMP, "test", t, mode, num_sats=num_sats, hdop=hdop, pdop=pdop)
    return GpsFix(
        STAMP,
        "test",
        draw(time),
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


def nmea_fixes(with_time_when_no_fix: bool) -> st.SearchStrategy[GpsFix]:
    # RMC dates are resolved within ~9.8 years of the reference date (2026-01-01)
    return gps_fixes(
        with_time_when_no_fix=with_time_when_no_fix, t_min_s=SIRF_T_MIN_S, t_max_s=SIRF_T_MAX_S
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
def satellite_views(draw: Any, binary: bool = False) -> SatelliteView:
    """NMEA: whole degrees, SNR may be empty, no "used".  SiRF MID 4: elevation in 0.5 deg,
    azimuth in 1.5 deg (never 0: gpsd drops such channels), SNR always, "used" flags."""
    prns = draw(st.lists(st.integers(1, 32), unique=True, max_size=12))
    sats = tuple(
        SatelliteInfo(
            prn,
            math.radians(draw(st.integers(1, 180)) * 0.5 if binary else draw(st.integers(0, 90))),
            math.radians(draw(st.integers(1, 239)) * 1.5 if binary else draw(st.integers(0, 359))),
            float(draw(st.integers(0, 99)))
            if binary
            else draw(st.none() | st.integers(0, 99).map(float)),
            draw(st.booleans()) if binary else None,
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


def time_marks(
    step_ns: int, t_min_s: int = T_MIN_S, t_max_s: int = T_MAX_S
) -> st.SearchStrategy[GpsTimeMark]:
    return utc_ns(step_ns, t_min_s, t_max_s).map(lambda t: GpsTimeMark(STAMP, "test", t))


def same_time_mark(got: GpsTimeMark, want: GpsTimeMark) -> bool:
    return got.utc_ns == want.utc_ns


def same_record(comparators: dict[type, Callable[[Any, Any], bool]]) -> Callable[[Any, Any], bool]:
    """One comparator per record type, picked by the original's type."""

    def same(got: Any, want: Any) -> bool:
        return type(got) is type(want) and comparators[type(want)](got, want)

    return same


# --- SiRF wire grids --------------------------------------------------------------------


def sirf_views() -> st.SearchStrategy[SatelliteView]:
    return satellite_views(binary=True)


def same_sirf_view(got: SatelliteView, want: SatelliteView) -> bool:
    return same_view(got, want) and all(
        g.used == w.used for g, w in zip(got.satellites, want.satellites, strict=True)
    )


# GPS weeks within 500 of the default reference date's (2026-01-01 is week 2399)
clock_statuses = st.builds(
    ClockStatus,
    stamp=st.just(STAMP),
    gps_week=st.integers(1900, 2890),
    gps_tow_s=st.integers(0, 60_479_999).map(lambda k: k / 100),
    svs_used=st.integers(0, 12),
    drift_hz=st.integers(0, 2**32 - 1).map(float),
    bias_ns=st.integers(0, 2**32 - 1).map(float),
    estimated_gps_time_ms=st.integers(0, 2**32 - 1),
)


def same_clock(got: ClockStatus, want: ClockStatus) -> bool:
    return (
        got.gps_week == want.gps_week
        and abs(got.gps_tow_s - want.gps_tow_s) < 1e-6
        and (got.svs_used, got.drift_hz, got.bias_ns, got.estimated_gps_time_ms)
        == (want.svs_used, want.drift_hz, want.bias_ns, want.estimated_gps_time_ms)
    )


def same_mid2_fix(got: GpsFix, want: GpsFix) -> bool:
    """MID 2: ECEF in whole metres, velocity in 1/8 m/s per axis, HDOP in 0.2."""
    base = (
        got.time_utc_ns == want.time_utc_ns
        and got.fix_mode == want.fix_mode
        and got.num_sats == (want.num_sats or 0)
        and close(got.hdop, want.hdop, 0.1 + 1e-9)
    )
    if not base or want.fix_mode == FixMode.NO_FIX:
        return base and got.lat_rad is None
    assert want.speed_mps is not None and want.track_rad is not None
    vn = want.speed_mps * math.cos(want.track_rad)
    ve = want.speed_mps * math.sin(want.track_rad)
    return (
        close(got.lat_rad, want.lat_rad, math.radians(2e-5))
        and close_angle(
            got.lon_rad, want.lon_rad, math.radians(2e-5) / max(math.cos(want.lat_rad or 0.0), 1e-3)
        )
        and (want.alt_m is None or close(got.alt_m, want.alt_m, 1.5))
        and close(got.vel_n, vn, 0.15)
        and close(got.vel_e, ve, 0.15)
    )
