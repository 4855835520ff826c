"""Records -> SiRF binary frames (MIDs 2, 4, 7, 41, 52), for the simulator and tests."""

from __future__ import annotations

import datetime as dt
import math

from drivers import gpstime
from drivers.records import (
    ClockStatus,
    FixMode,
    GpsFix,
    GpsTimeMark,
    Record,
    SatelliteView,
)
from drivers.sirf import ecef
from drivers.sirf.options import SirfOptions
from drivers.sirf.spec import (
    MID2,
    MID4_CHANNEL,
    MID4_CHANNELS,
    MID4_HEADER,
    MID7,
    MID41,
    MID52,
    MID52_ALL_VALID,
    frame,
)

# mode1 / nav_type position modes written for each fix mode
_POSMODE = {FixMode.NO_FIX: 0, FixMode.FIX_2D: 5, FixMode.FIX_3D: 6}


def _clamp(value: float, lo: int, hi: int) -> int:
    return max(lo, min(hi, round(value)))


def _week_tow(
    fix_time_ns: int | None, week: int | None, tow: float | None, leap: int | None
) -> tuple[int, float]:
    if week is not None and tow is not None:
        return week, tow
    if fix_time_ns is None:
        return 0, 0.0
    return gpstime.utc_to_gps(fix_time_ns, leap)


def encode_mid2(fix: GpsFix, options: SirfOptions) -> bytes:
    week, tow = _week_tow(fix.time_utc_ns, fix.gps_week, fix.gps_tow_s, options.leap_seconds)
    x = y = z = vx = vy = vz = 0.0
    if fix.fix_mode != FixMode.NO_FIX and fix.lat_rad is not None and fix.lon_rad is not None:
        x, y, z = ecef.to_ecef(fix.lat_rad, fix.lon_rad, fix.alt_m or 0.0)
        vn, ve = fix.vel_n, fix.vel_e
        if (vn is None or ve is None) and fix.speed_mps is not None and fix.track_rad is not None:
            vn = fix.speed_mps * math.cos(fix.track_rad)
            ve = fix.speed_mps * math.sin(fix.track_rad)
        vx, vy, vz = ecef.ned_to_ecef(
            fix.lat_rad, fix.lon_rad, vn or 0.0, ve or 0.0, fix.vel_d or 0.0
        )
    payload = MID2.struct.pack(
        2, round(x), round(y), round(z),
        _clamp(vx * 8, -32768, 32767), _clamp(vy * 8, -32768, 32767), _clamp(vz * 8, -32768, 32767),
        _POSMODE[fix.fix_mode], _clamp((fix.hdop or 0.0) * 5, 0, 255), 0,
        week % 1024, round(tow * 100), fix.num_sats or 0, *[0] * 12,
    )  # fmt: skip
    return frame(payload)


def encode_mid41(fix: GpsFix, options: SirfOptions) -> bytes:
    week, tow = _week_tow(fix.time_utc_ns, fix.gps_week, fix.gps_tow_s, options.leap_seconds)
    valid = fix.fix_mode != FixMode.NO_FIX
    when = dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
    ms = 0
    if fix.time_utc_ns is not None:
        sec, rem = divmod(fix.time_utc_ns, gpstime.NS_PER_S)
        when = dt.datetime.fromtimestamp(sec, tz=dt.UTC)
        ms = when.second * 1000 + rem // 1_000_000
    lat = math.degrees(fix.lat_rad) if valid and fix.lat_rad is not None else 0.0
    lon = math.degrees(fix.lon_rad) if valid and fix.lon_rad is not None else 0.0
    alt = fix.alt_m if valid and fix.alt_m is not None else 0.0
    speed = fix.speed_mps if valid and fix.speed_mps is not None else 0.0
    course = math.degrees(fix.track_rad) % 360.0 if valid and fix.track_rad is not None else 0.0
    climb = -fix.vel_d if valid and fix.vel_d is not None else 0.0
    sigma = fix.sigma_n_m or 0.0
    payload = MID41.struct.pack(
        41, 0 if valid else 1, _POSMODE[fix.fix_mode], week, round(tow * 1000),
        when.year if fix.time_utc_ns is not None else 0, when.month, when.day, when.hour,
        when.minute, ms, 0,
        round(lat * 1e7), round(lon * 1e7), round(alt * 100), round(alt * 100), 21,
        _clamp(speed * 100, 0, 65535), _clamp(course * 100, 0, 35999), 0,
        _clamp(climb * 100, -32768, 32767), 0,
        round(sigma * 100), 0, 0, _clamp((fix.sigma_vel_mps or 0.0) * 100, 0, 65535),
        0, 0, 0, 0, 0, 0, 0,
        fix.num_sats or 0, _clamp((fix.hdop or 0.0) * 5, 0, 255), 0,
    )  # fmt: skip
    return frame(payload)


def encode_mid4(view: SatelliteView) -> bytes:
    parts = [MID4_HEADER.struct.pack(4, 0, 0, MID4_CHANNELS)]
    for i in range(MID4_CHANNELS):
        if i < len(view.satellites):
            s = view.satellites[i]
            az = 0 if s.azimuth_rad is None else _clamp(math.degrees(s.azimuth_rad) / 1.5, 0, 255)
            el = 0 if s.elevation_rad is None else _clamp(math.degrees(s.elevation_rad) * 2, 0, 255)
            cn0 = 0 if s.snr_dbhz is None else _clamp(s.snr_dbhz, 0, 255)
            state = 0xBF if s.used else 0x3E  # tracking bits set; bit 0 = used in solution
            parts.append(MID4_CHANNEL.struct.pack(s.prn, az, el, state, bytes([cn0]) * 10))
        else:
            parts.append(MID4_CHANNEL.struct.pack(0, 0, 0, 0, bytes(10)))
    return frame(b"".join(parts))


def encode_mid7(clock: ClockStatus) -> bytes:
    payload = MID7.struct.pack(
        7, clock.gps_week, round(clock.gps_tow_s * 100), clock.svs_used,
        round(clock.drift_hz), round(clock.bias_ns), clock.estimated_gps_time_ms,
    )  # fmt: skip
    return frame(payload)


def encode_mid52(mark: GpsTimeMark, options: SirfOptions) -> bytes:
    leap = mark.leap_seconds
    if leap is None:
        leap = options.leap_seconds
    if leap is None:
        leap = gpstime.leap_seconds_at_utc(mark.utc_ns)
    when = dt.datetime.fromtimestamp(mark.utc_ns // gpstime.NS_PER_S, tz=dt.UTC)
    payload = MID52.struct.pack(
        52, when.hour, when.minute, when.second, when.day, when.month, when.year,
        leap, 0, MID52_ALL_VALID, 0,
    )  # fmt: skip
    return frame(payload)


def encode(record: Record, options: SirfOptions) -> bytes:
    if isinstance(record, GpsFix):
        return (
            encode_mid2(record, options)
            if options.fix_from == "mid2"
            else encode_mid41(record, options)
        )
    if isinstance(record, SatelliteView):
        return encode_mid4(record)
    if isinstance(record, ClockStatus):
        return encode_mid7(record)
    if isinstance(record, GpsTimeMark):
        return encode_mid52(record, options)
    raise ValueError(f"sirf encoder: no message for {type(record).__name__}")
