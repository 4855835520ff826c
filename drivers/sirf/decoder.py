"""SiRF binary frames -> records.

* MID 2 -> :class:`GpsFix` (ECEF position and velocity converted to
  geodetic and NED; what gpsd reports) when ``fix_from = "mid2"``;
* MID 41 -> :class:`GpsTimeMark` when its UTC fields are filled (firmware
  2.3.2 and later), and the :class:`GpsFix` when ``fix_from = "mid41"``;
* MID 4 -> :class:`SatelliteView`; MID 7 -> :class:`ClockStatus`;
* MID 52 -> :class:`GpsTimeMark` with ``pps_aligned=True``;
* MID 98 (u-blox firmware on SiRF-I) -> :class:`GpsFix`, as gpsd uses it;
* any other MID: counted in :attr:`SirfDecoder.stats`, no record.

10-bit weeks are resolved against the configured reference date.
"""

from __future__ import annotations

import collections
import datetime as dt
import math
from collections import Counter
from collections.abc import Callable
from typing import Any

from drivers import gpstime
from drivers.base import Frame
from drivers.records import (
    ClockStatus,
    FixMode,
    GpsFix,
    GpsTimeMark,
    Record,
    SatelliteInfo,
    SatelliteView,
    Stamp,
)
from drivers.sirf import ecef
from drivers.sirf.options import SirfOptions
from drivers.sirf.spec import (
    HEADER_LEN,
    MID2,
    MID4_CHANNEL,
    MID4_CHANNELS,
    MID4_HEADER,
    MID7,
    MID41,
    MID52,
    MID52_ALL_VALID,
    MID98,
    MID98_UTC_VALID,
    POSMODE_3D,
    TRAILER_LEN,
    Layout,
)

_MID2, _MID4H, _MID4C = MID2.struct, MID4_HEADER.struct, MID4_CHANNEL.struct
_MID7, _MID41, _MID52, _MID98 = MID7.struct, MID41.struct, MID52.struct, MID98.struct
_DGPS_BIT = 0x80
_DAY_NS = 86_400 * gpstime.NS_PER_S
_UNIX_ORDINAL = dt.date(1970, 1, 1).toordinal()
_HALF_DEG = math.radians(0.5)
_TWO_PI = 2 * math.pi
_SAME_EPOCH_NS = 500_000_000  # two fix messages this close in time describe one epoch
_ONE_AND_HALF_DEG = math.radians(1.5)
# MID 41 fields by name (a namedtuple built from the layout table; typed loosely)
Mid41: Any = collections.namedtuple("Mid41", MID41.names)  # type: ignore[misc]
Mid98: Any = collections.namedtuple("Mid98", MID98.names)  # type: ignore[misc]
_MID52_TIME_VALID, _MID52_UTC, _MID52_OFFSET_VALID = 0x01, 0x02, 0x04


def fix_mode(mode_bits: int) -> FixMode:
    """Position mode bits 0-2 (MID 2 mode1, MID 41 nav_type) as gpsd maps them."""
    posmode = mode_bits & 0x07
    if posmode in POSMODE_3D:
        return FixMode.FIX_3D
    if 0 < posmode < 7 or mode_bits & _DGPS_BIT:
        return FixMode.FIX_2D
    return FixMode.NO_FIX


class SirfDecoder:
    def __init__(self, options: SirfOptions) -> None:
        self.options = options
        self.stats: Counter[str] = Counter()
        self._reference_ns = options.reference_utc_ns
        self._receiver_leap: int | None = None  # from MID 52, when it says the offset is valid
        self._leap_day, self._leap_value, self._last_leap_guess = -1, 0, 18
        self._weeks: dict[int, int] = {}  # 10-bit week -> full week
        self._last_fix: tuple[str, int] | None = None  # MID and time of the last fix emitted
        self._handlers: dict[str, Callable[[bytes, Stamp], list[Record]]] = {
            "2": self._mid2,
            "4": self._mid4,
            "7": self._mid7,
            "41": self._mid41,
            "52": self._mid52,
            "98": self._mid98,
        }

    def decode(self, frame: Frame) -> list[Record]:
        handler = self._handlers.get(frame.kind)
        if handler is None:
            self.stats[f"ignored:{frame.kind}"] += 1
            return []
        payload = frame.data[HEADER_LEN:-TRAILER_LEN]
        return handler(payload, Stamp(arrival_ns=frame.arrival_ns))

    # -- time (cached: these run for every message, and change once a day / week)

    def leap_seconds(self, utc_ns: int) -> int:
        if self.options.leap_seconds is not None:
            return self.options.leap_seconds
        if self._receiver_leap is not None:
            return self._receiver_leap
        day = utc_ns // _DAY_NS
        if day != self._leap_day:  # leap seconds change only at the end of a UTC day
            self._leap_day, self._leap_value = day, gpstime.leap_seconds_at_utc(utc_ns)
        return self._leap_value

    def full_week(self, week: int) -> int:
        week %= 1024
        full = self._weeks.get(week)
        if full is None:
            full = self._weeks[week] = gpstime.resolve_week(week, self._reference_ns)
        return full

    def utc_ns(self, week: int, tow_s: float) -> int:
        gps_ns = gpstime.GPS_EPOCH_UTC_NS + week * gpstime.WEEK_NS + round(tow_s * 1e9)
        leap = self.leap_seconds(gps_ns - self._last_leap_guess * gpstime.NS_PER_S)
        self._last_leap_guess = leap
        return gps_ns - leap * gpstime.NS_PER_S

    def _one_per_epoch(self, mid: str, fix: GpsFix) -> list[Record]:
        """A receiver that sends two fix messages (MID 2 and u-blox MID 98) gives one fix per
        epoch, as gpsd reports one: the second message of the same epoch is counted, not
        emitted."""
        time = fix.time_utc_ns
        last_mid, last_time = self._last_fix or ("", 0)
        if (
            time is not None
            and last_mid not in ("", mid)
            and abs(time - last_time) < _SAME_EPOCH_NS
        ):
            self.stats[f"same-epoch:{mid}"] += 1
            return []
        if time is not None:
            self._last_fix = (mid, time)
        return [fix]

    def _size_ok(self, payload: bytes, layout: Layout, size: int) -> bool:
        if len(payload) < size:
            self.stats[f"short:{layout.mid}"] += 1
            return False
        return True

    # -- messages

    def _mid2(self, payload: bytes, stamp: Stamp) -> list[Record]:
        if not self._size_ok(payload, MID2, _MID2.size):
            return []
        v = _MID2.unpack_from(payload)
        x, y, z, vx, vy, vz, mode1, hdop_raw, _mode2, week10, tow_raw, svs = v[1:13]
        if self.options.fix_from != "mid2":
            return []
        week = self.full_week(week10)
        tow_s = tow_raw / 100
        mode = fix_mode(mode1)
        time = self.utc_ns(week, tow_s)
        hdop = hdop_raw / 5 or None  # 0: not computed
        if mode == FixMode.NO_FIX:
            fix = GpsFix(
                stamp, "sirf:2", time, mode, num_sats=svs, hdop=hdop, gps_week=week, gps_tow_s=tow_s
            )
            return self._one_per_epoch("2", fix)
        lat, lon, h = ecef.to_geodetic(x, y, z)
        vn, ve, vd = ecef.ecef_to_ned(lat, lon, vx / 8, vy / 8, vz / 8)
        fix = GpsFix(
            stamp, "sirf:2", time, mode,
            lat_rad=lat, lon_rad=lon, alt_m=h if mode == FixMode.FIX_3D else None,
            speed_mps=math.hypot(vn, ve), track_rad=math.atan2(ve, vn) % _TWO_PI,
            vel_n=vn, vel_e=ve, vel_d=vd, num_sats=svs, hdop=hdop,
            gps_week=week, gps_tow_s=tow_s,
        )  # fmt: skip
        return self._one_per_epoch("2", fix)

    def _mid41(self, payload: bytes, stamp: Stamp) -> list[Record]:
        if not self._size_ok(payload, MID41, _MID41.size):
            return []
        f: Any = Mid41._make(_MID41.unpack_from(payload))
        week = self.full_week(f.week)
        tow_s = f.tow_s / 1000
        out: list[Record] = []
        utc = self._utc_fields(f)
        if utc is not None:
            out.append(GpsTimeMark(stamp, "sirf:41", utc, week, tow_s))
        if self.options.fix_from != "mid41":
            return out
        mode = fix_mode(f.nav_type) if f.nav_valid == 0 else FixMode.NO_FIX
        time = utc if utc is not None else self.utc_ns(week, tow_s)
        common = {
            "gps_week": week,
            "gps_tow_s": tow_s,
            "num_sats": f.svs,
            "hdop": f.hdop / 5 or None,
        }
        if mode == FixMode.NO_FIX:
            return out + self._one_per_epoch("41", GpsFix(stamp, "sirf:41", time, mode, **common))
        speed, track = f.speed_mps / 100, math.radians(f.course_deg / 100)
        ehpe, ehve = f.ehpe_m / 100, f.ehve_mps / 100
        fix = GpsFix(
            stamp, "sirf:41", time, mode,
            lat_rad=math.radians(f.lat_deg * 1e-7),
            lon_rad=math.radians(f.lon_deg * 1e-7),
            alt_m=f.alt_msl_m / 100 if mode == FixMode.FIX_3D else None,
            speed_mps=speed, track_rad=track,
            vel_n=speed * math.cos(track), vel_e=speed * math.sin(track),
            vel_d=-f.climb_mps / 100 if mode == FixMode.FIX_3D else None,
            # EHPE is a horizontal estimate; taken as the 1-sigma of each axis (unconfirmed)
            sigma_n_m=ehpe or None, sigma_e_m=ehpe or None, sigma_vel_mps=ehve or None,
            **common,
        )  # fmt: skip
        return out + self._one_per_epoch("41", fix)

    def _mid98(self, payload: bytes, stamp: Stamp) -> list[Record]:
        if not self._size_ok(payload, MID98, _MID98.size):
            return []
        f: Any = Mid98._make(_MID98.unpack_from(payload))
        mode = fix_mode(f.nav_type)
        time = self._utc_fields(f) if f.nav_type & MID98_UTC_VALID else None
        hdop, pdop = f.hdop / 5 or None, f.pdop / 5 or None
        if mode == FixMode.NO_FIX:
            return self._one_per_epoch(
                "98", GpsFix(stamp, "sirf:98", time, mode, hdop=hdop, pdop=pdop)
            )
        speed, track = f.speed_mps * 1e-3, (f.track_rad * 1e-8) % _TWO_PI
        fix = GpsFix(
            stamp, "sirf:98", time, mode,
            lat_rad=f.lat_rad * 1e-8, lon_rad=f.lon_rad * 1e-8,
            alt_m=f.alt_m * 1e-3 if mode == FixMode.FIX_3D else None,
            speed_mps=speed, track_rad=track,
            vel_n=speed * math.cos(track), vel_e=speed * math.sin(track),
            vel_d=-f.climb_mps * 1e-3 if mode == FixMode.FIX_3D else None,
            hdop=hdop, pdop=pdop,
        )  # fmt: skip
        return self._one_per_epoch("98", fix)

    def _utc_fields(self, f: Any) -> int | None:
        if f.utc_year == 0:
            return None  # firmware <= 2.3.1 leaves UTC zero
        if f.utc_hour > 23 or f.utc_minute > 59 or f.utc_second_ms > 60_999:
            self.stats["invalid-field:utc"] += 1
            return None
        try:
            days = dt.date(f.utc_year, f.utc_month, f.utc_day).toordinal() - _UNIX_ORDINAL
        except ValueError:
            self.stats["invalid-field:utc"] += 1
            return None
        minutes = (days * 24 + f.utc_hour) * 60 + f.utc_minute
        return int(minutes * 60 * gpstime.NS_PER_S + f.utc_second_ms * 1_000_000)

    def _mid4(self, payload: bytes, stamp: Stamp) -> list[Record]:
        size = _MID4H.size + MID4_CHANNELS * _MID4C.size
        if not self._size_ok(payload, MID4_HEADER, size):
            return []
        sats = []
        channels = payload[_MID4H.size : _MID4H.size + MID4_CHANNELS * _MID4C.size]
        for prn, az, el, state, cn0 in _MID4C.iter_unpack(channels):
            if prn == 0 or az == 0 or el == 0:  # gpsd's "good" channel test
                continue
            sats.append(
                SatelliteInfo(
                    prn, el * _HALF_DEG, az * _ONE_AND_HALF_DEG, sum(cn0) / 10, bool(state & 1)
                )
            )
        return [SatelliteView(stamp, "sirf:4", tuple(sats))]

    def _mid7(self, payload: bytes, stamp: Stamp) -> list[Record]:
        if not self._size_ok(payload, MID7, _MID7.size):
            return []
        _, week, tow, svs, drift, bias, est = _MID7.unpack_from(payload)
        return [
            ClockStatus(stamp, self.full_week(week), tow / 100, svs, float(drift), float(bias), est)
        ]

    def _mid52(self, payload: bytes, stamp: Stamp) -> list[Record]:
        if not self._size_ok(payload, MID52, _MID52.size):
            return []
        _, hh, mm, ss, day, month, year, offset, _frac, status, _ = _MID52.unpack_from(payload)
        if status & _MID52_OFFSET_VALID:
            self._receiver_leap = offset
        if not status & _MID52_TIME_VALID:
            self.stats["not-valid:52"] += 1
            return []
        try:
            days = dt.date(year, month, day).toordinal() - _UNIX_ORDINAL
        except ValueError:
            days = -1
        if days < 0 or hh > 23 or mm > 59 or ss > 60:
            self.stats["invalid-field:52.time"] += 1
            return []
        t_ns = (((days * 24 + hh) * 60 + mm) * 60 + ss) * gpstime.NS_PER_S
        leap = offset if status & _MID52_OFFSET_VALID else None
        if not status & _MID52_UTC:  # the receiver states GPS time, not UTC yet
            t_ns -= self.leap_seconds(t_ns) * gpstime.NS_PER_S
        gps_s = (t_ns - gpstime.GPS_EPOCH_UTC_NS) // gpstime.NS_PER_S + (
            leap if leap is not None else self.leap_seconds(t_ns)
        )
        week, tow = divmod(gps_s, gpstime.SECONDS_PER_WEEK)
        return [GpsTimeMark(stamp, "sirf:52", t_ns, week, float(tow), leap, pps_aligned=True)]


__all__ = ["MID52_ALL_VALID", "SirfDecoder", "fix_mode"]
