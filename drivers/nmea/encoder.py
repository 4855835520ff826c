"""Records -> the exact NMEA sentences a receiver would send (for the simulator and tests)."""

from __future__ import annotations

import datetime as dt
import math

from drivers.gpstime import NS_PER_S
from drivers.nmea.options import NmeaOptions
from drivers.nmea.spec import GSV_SATS_PER_SENTENCE, KNOTS_TO_MPS, sentence
from drivers.records import FixMode, GpsFix, GpsTimeMark, Record, SatelliteView


def _time(utc_ns: int, decimals: int) -> tuple[str, dt.datetime]:
    sec, frac = divmod(utc_ns, NS_PER_S)
    when = dt.datetime.fromtimestamp(sec, tz=dt.UTC)
    text = when.strftime("%H%M%S")
    if decimals > 0:
        text += f".{frac // 10 ** (9 - decimals):0{decimals}d}"
    return text, when


def _angle(rad: float | None, width: int, hemispheres: str, decimals: int) -> tuple[str, str]:
    if rad is None:
        return "", ""
    deg = math.degrees(rad)
    hemi = hemispheres[0] if deg >= 0 else hemispheres[1]
    deg = abs(deg)
    scale = 10**decimals
    total_minutes = round(deg * 60 * scale)  # round once, on the wire grid
    whole, minutes = divmod(total_minutes, 60 * scale)
    text = f"{whole:0{width}d}{minutes // scale:02d}"
    if decimals:
        text += f".{minutes % scale:0{decimals}d}"
    return text, hemi


def _num(value: float | None, decimals: int) -> str:
    return "" if value is None else f"{value:.{decimals}f}"


def encode_fix(fix: GpsFix, options: NmeaOptions) -> bytes:
    talker, d = options.talker, options.minute_decimals
    tod, date = ("", "")
    if fix.time_utc_ns is not None:
        tod, when = _time(fix.time_utc_ns, options.time_decimals)
        date = when.strftime("%d%m%y")
    valid = fix.fix_mode != FixMode.NO_FIX
    lat, lat_h = _angle(fix.lat_rad if valid else None, 2, "NS", d)
    lon, lon_h = _angle(fix.lon_rad if valid else None, 3, "EW", d)
    knots = None if fix.speed_mps is None or not valid else fix.speed_mps / KNOTS_TO_MPS
    track = None if fix.track_rad is None or not valid else math.degrees(fix.track_rad) % 360.0
    out = []
    for kind in options.fix_sentences:
        if kind == "GGA":
            alt = fix.alt_m if fix.fix_mode == FixMode.FIX_3D else None
            fields = [
                tod, lat, lat_h, lon, lon_h, "1" if valid else "0",
                "" if fix.num_sats is None else f"{fix.num_sats:02d}",
                _num(fix.hdop, 1), _num(alt, 1), "M" if alt is not None else "", "", "", "", "",
            ]  # fmt: skip
        elif kind == "RMC":
            fields = [
                tod, "A" if valid else "V", lat, lat_h, lon, lon_h,
                _num(knots, 3), _num(track, 2), date, "", "", "A" if valid else "N",
            ]  # fmt: skip
        elif kind == "GSA":
            fields = [
                "A",
                str(int(fix.fix_mode)),
                *[""] * 12,
                _num(fix.pdop, 1),
                _num(fix.hdop, 1),
                "",
            ]
        elif kind == "VTG":
            kmh = None if knots is None else knots * KNOTS_TO_MPS * 3.6
            fields = [
                _num(track, 2), "T", "", "M", _num(knots, 3), "N", _num(kmh, 3), "K",
                "A" if valid else "N",
            ]  # fmt: skip
        elif kind == "GLL":
            fields = [lat, lat_h, lon, lon_h, tod, "A" if valid else "V", "A" if valid else "N"]
        elif kind == "ZDA":
            if fix.time_utc_ns is None:
                continue
            out.append(encode_time(fix.time_utc_ns, options))
            continue
        else:
            raise ValueError(f"nmea encoder: cannot write a fix as {kind!r}")
        out.append(sentence(talker + kind, fields))
    return b"".join(out)


def encode_time(utc_ns: int, options: NmeaOptions) -> bytes:
    tod, when = _time(utc_ns, options.time_decimals)
    fields = [tod, f"{when.day:02d}", f"{when.month:02d}", f"{when.year:04d}", "00", "00"]
    return sentence(options.talker + "ZDA", fields)


def encode_satellites(view: SatelliteView, options: NmeaOptions) -> bytes:
    sats = view.satellites
    total = max(1, -(-len(sats) // GSV_SATS_PER_SENTENCE))
    out = []
    for n in range(total):
        fields = [str(total), str(n + 1), f"{len(sats):02d}"]
        for s in sats[n * GSV_SATS_PER_SENTENCE : (n + 1) * GSV_SATS_PER_SENTENCE]:
            elev = "" if s.elevation_rad is None else f"{round(math.degrees(s.elevation_rad)):02d}"
            az = "" if s.azimuth_rad is None else f"{round(math.degrees(s.azimuth_rad)):03d}"
            snr = "" if s.snr_dbhz is None else f"{round(s.snr_dbhz):02d}"
            fields += [f"{s.prn:02d}", elev, az, snr]
        out.append(sentence(options.talker + "GSV", fields))
    return b"".join(out)


def encode(record: Record, options: NmeaOptions) -> bytes:
    if isinstance(record, GpsFix):
        return encode_fix(record, options)
    if isinstance(record, GpsTimeMark):
        return encode_time(record.utc_ns, options)
    if isinstance(record, SatelliteView):
        return encode_satellites(record, options)
    raise ValueError(f"nmea encoder: no sentence for {type(record).__name__}")
