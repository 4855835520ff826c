"""SiRF binary frames -> records.

* MID 2 -> :class:`GpsFix` (ECEF position and velocity converted to
  geodetic and NED; what gpsd reports) when ``fix_from = "mid2"``;
* MID 41 -> :class:`GpsTimeMark` when its UTC fields are filled (firmware
  2.3.2 and later), and the :class:`GpsFix` when ``fix_from = "mid41"``;
* MID 4 -> :class:`SatelliteView`; MID 7 -> :class:`ClockStatus`;
* MID 52 -> :class:`GpsTimeMark` with ``pps_aligned=True``;
* any other MID: counted in :attr:`SirfDecoder.stats`, no record.

10-bit weeks are resolved against the configured reference date.
"""

from __future__ import annotations

import datetime as dt
import math
from collections import Counter
from collections.abc import Callable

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
    POSMODE_3D,
    TRAILER_LEN,
    Layout,
)

_MID2, _MID4H, _MID4C = MID2.struct, MID4_HEADER.struct, MID4_CHANNEL.struct
_MID7, _MID41, _MID52 = MID7.struct, MID41.struct, MID52.struct
_DGPS_BIT = 0x80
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
        self._handlers: dict[str, Callable[[bytes, Stamp], list[Record]]] = {
            "2": self._mid2,
            "4": self._mid4,
            "7": self._mid7,
            "41": self._mid41,
            "52": self._mid52,
        }

    def decode(self, frame: Frame) -> list[Record]:
        handler = self._handlers.get(frame.kind)
        if handler is None:
            self.stats[f"ignored:{frame.kind}"] += 1
            return []
        payload = frame.data[HEADER_LEN:-TRAILER_LEN]
        return handler(payload, Stamp(arrival_ns=frame.arrival_ns))

    # -- time

    def leap_seconds(self, utc_ns_guess: int) -> int:
        if self.options.leap_seconds is not None:
            return self.options.leap_seconds
        if self._receiver_leap is not None:
            return self._receiver_leap
        return gpstime.leap_seconds_at_utc(utc_ns_guess)

    def full_week(self, week: int) -> int:
        return gpstime.resolve_week(week % 1024, self._reference_ns)

    def utc_ns(self, week: int, tow_s: float) -> int:
        guess = gpstime.gps_to_utc_ns(week, tow_s, 18)
        return gpstime.gps_to_utc_ns(week, tow_s, self.leap_seconds(guess))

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
        common = {
            "gps_week": week,
            "gps_tow_s": tow_s,
            "num_sats": svs,
            "hdop": hdop_raw / 5 or None,  # 0: not computed
        }
        time = self.utc_ns(week, tow_s)
        if mode == FixMode.NO_FIX:
            return [GpsFix(stamp, "sirf:2", time, mode, **common)]
        lat, lon, h = ecef.to_geodetic(x, y, z)
        vn, ve, vd = ecef.ecef_to_ned(lat, lon, vx / 8, vy / 8, vz / 8)
        speed = math.hypot(vn, ve)
        track = math.atan2(ve, vn) % (2 * math.pi)
        return [
            GpsFix(
                stamp, "sirf:2", time, mode,
                lat_rad=lat, lon_rad=lon, alt_m=h if mode == FixMode.FIX_3D else None,
                speed_mps=speed, track_rad=track, vel_n=vn, vel_e=ve, vel_d=vd,
                **common,
            )
        ]  # fmt: skip

    def _mid41(self, payload: bytes, stamp: Stamp) -> list[Record]:
        if not self._size_ok(payload, MID41, _MID41.size):
            return []
        f = dict(zip(MID41.names, _MID41.unpack_from(payload), strict=True))
        week = self.full_week(f["week"])
        tow_s = f["tow_s"] / 1000
        out: list[Record] = []
        utc = self._mid41_utc(f)
        if utc is not None:
            out.append(GpsTimeMark(stamp, "sirf:41", utc, week, tow_s))
        if self.options.fix_from != "mid41":
            return out
        mode = fix_mode(f["nav_type"]) if f["nav_valid"] == 0 else FixMode.NO_FIX
        time = utc if utc is not None else self.utc_ns(week, tow_s)
        common = {
            "gps_week": week,
            "gps_tow_s": tow_s,
            "num_sats": f["svs"],
            "hdop": f["hdop"] / 5 or None,
        }
        if mode == FixMode.NO_FIX:
            out.append(GpsFix(stamp, "sirf:41", time, mode, **common))
            return out
        speed, track = f["speed_mps"] / 100, math.radians(f["course_deg"] / 100)
        ehpe, ehve = f["ehpe_m"] / 100, f["ehve_mps"] / 100
        out.append(
            GpsFix(
                stamp, "sirf:41", time, mode,
                lat_rad=math.radians(f["lat_deg"] * 1e-7),
                lon_rad=math.radians(f["lon_deg"] * 1e-7),
                alt_m=f["alt_msl_m"] / 100 if mode == FixMode.FIX_3D else None,
                speed_mps=speed, track_rad=track,
                vel_n=speed * math.cos(track), vel_e=speed * math.sin(track),
                vel_d=-f["climb_mps"] / 100 if mode == FixMode.FIX_3D else None,
                # EHPE is a horizontal estimate; taken as the 1-sigma of each axis (unconfirmed)
                sigma_n_m=ehpe or None, sigma_e_m=ehpe or None, sigma_vel_mps=ehve or None,
                **common,
            )
        )  # fmt: skip
        return out

    def _mid41_utc(self, f: dict[str, int]) -> int | None:
        if f["utc_year"] == 0:
            return None  # firmware <= 2.3.1 leaves UTC zero
        try:
            when = dt.datetime(
                f["utc_year"], f["utc_month"], f["utc_day"], f["utc_hour"], f["utc_minute"],
                tzinfo=dt.UTC,
            )  # fmt: skip
        except ValueError:
            self.stats["invalid-field:41.utc"] += 1
            return None
        return gpstime.utc_datetime_to_ns(when) + f["utc_second_ms"] * 1_000_000

    def _mid4(self, payload: bytes, stamp: Stamp) -> list[Record]:
        size = _MID4H.size + MID4_CHANNELS * _MID4C.size
        if not self._size_ok(payload, MID4_HEADER, size):
            return []
        sats = []
        for i in range(MID4_CHANNELS):
            prn, az, el, state, *cn0 = _MID4C.unpack_from(payload, _MID4H.size + i * _MID4C.size)
            if prn == 0 or az == 0 or el == 0:  # gpsd's "good" channel test
                continue
            sats.append(
                SatelliteInfo(
                    prn,
                    elevation_rad=math.radians(el * 0.5),
                    azimuth_rad=math.radians(az * 1.5),
                    snr_dbhz=sum(cn0) / len(cn0),
                    used=bool(state & 0x01),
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
            t_ns = gpstime.utc_datetime_to_ns(dt.datetime(year, month, day, hh, mm, ss))
        except ValueError:
            self.stats["invalid-field:52.time"] += 1
            return []
        leap = offset if status & _MID52_OFFSET_VALID else None
        if not status & _MID52_UTC:  # the receiver states GPS time, not UTC yet
            t_ns -= self.leap_seconds(t_ns) * gpstime.NS_PER_S
        week, tow = gpstime.utc_to_gps(t_ns, leap if leap is not None else self.leap_seconds(t_ns))
        return [GpsTimeMark(stamp, "sirf:52", t_ns, week, tow, leap, pps_aligned=True)]


__all__ = ["MID52_ALL_VALID", "SirfDecoder", "fix_mode"]
