"""SiRF binary: framing and resync, week rollover, message decoding, commands."""

from __future__ import annotations

import datetime as dt
import math

import pytest

from drivers import gpstime, sirf
from drivers.records import ClockStatus, FixMode, GpsFix, GpsTimeMark, SatelliteView, Stamp
from drivers.sirf import commands, ecef
from drivers.sirf.spec import MID52, checksum, frame
from drivers.tables import ConfigError
from tests.drivers.contract import feed_chunked
from tests.support.shared import gpsd_corpus

POLL = bytes.fromhex("a0a2000284000084b0b3")


def frames(data: bytes, chunk: int | None = None) -> tuple[list[bytes], sirf.SirfFramer]:
    framer = sirf.make_framer()
    return [f.data for f in feed_chunked(framer, data, chunk)], framer


def test_frame_layout_matches_the_reference_example() -> None:
    assert frame(b"\x84\x00") == POLL
    assert commands.poll_version() == POLL
    assert checksum(bytes(range(256)) * 4) == (sum(range(256)) * 4) & 0x7FFF


def test_resync_one_byte_after_a_false_start() -> None:
    # A0 A2 inside a payload, a corrupted frame, and junk: every good frame survives.
    tricky = frame(b"\x06\xa0\xa2\x00\x05hello")
    corrupted = bytearray(frame(b"\x0b\x84"))
    corrupted[-3] ^= 0xFF
    data = b"\xa0\xa2\x00" + tricky + bytes(corrupted) + b"junk\xa0" + POLL + b"\xa0\xa2\x03"
    got, framer = frames(data)
    assert got == [tricky, POLL]
    assert framer.stats.rejected["bad-checksum"] >= 1
    assert got == frames(data, chunk=1)[0] == frames(data, chunk=3)[0]


def test_partial_length_waits_for_more_bytes() -> None:
    framer = sirf.make_framer()
    assert framer.feed(POLL[:5]) == []
    assert [f.data for f in framer.feed(POLL[5:])] == [POLL]
    assert framer.stats.rejected == {}


def test_false_length_at_the_end_does_not_swallow_frames() -> None:
    # A false header claiming 1000 bytes, then a partial frame, then end of input.
    data = b"\xa0\xa2\x03\xe8" + POLL[:7]
    framer = sirf.make_framer()
    assert framer.feed(data) == []
    assert framer.flush() == []
    assert framer.stats.rejected["truncated"] >= 1
    data = b"\xa0\xa2\x03\xe8" + POLL + POLL
    got, framer = frames(data)
    assert got == [POLL, POLL]


def test_a_false_header_does_not_hold_back_the_frames_behind_it() -> None:
    # A corrupted length (1000 bytes) followed by whole frames: they come out as they
    # arrive, with their own arrival times, not when 1008 bytes have come in.
    good = [frame(bytes([41]) + bytes([k]) * 90) for k in range(12)]
    framer = sirf.make_framer()
    got = []
    for k, data in enumerate([b"\xa0\xa2\x03\xe8", *good]):
        got += [(f.data, f.arrival_ns) for f in framer.feed(data, arrival_ns=k)]
    assert got == [(data, k + 1) for k, data in enumerate(good)]
    assert framer.stats.rejected == {"bad-length": 1}


def test_bad_length_is_rejected_immediately() -> None:
    got, framer = frames(b"\xa0\xa2\xff\xff" + POLL)
    assert got == [POLL]
    assert framer.stats.rejected["bad-length"] == 1


def test_options_are_strict() -> None:
    with pytest.raises(ConfigError, match=r"sirf\.leap_second: unknown key"):
        sirf.make_decoder({"leap_second": 18})
    with pytest.raises(ConfigError, match="reference_date"):
        sirf.make_decoder({"reference_date": "yesterday"})


def _decode(data: bytes, options: dict[str, object]) -> list[object]:
    decoder = sirf.make_decoder(options)
    return [r for f in sirf.make_framer().feed(data) for r in decoder.decode(f)]


def test_bu303b_week_rollover_against_the_capture_date() -> None:
    data = (gpsd_corpus() / "bu303b-nofix.log").read_bytes()
    payload = data[data.index(b"\xa0\xa2") :]
    fixes = [r for r in _decode(payload, {"reference_date": "2005-06-08"}) if isinstance(r, GpsFix)]
    assert len(fixes) == 6
    assert {f.gps_week for f in fixes} == {1192}  # 10-bit 168 + 1024
    assert all(f.fix_mode == FixMode.NO_FIX and f.lat_rad is None for f in fixes)
    # leap seconds from the table (13 s in 2002); gpsd prints 00:05:59.970 with its 18 s
    first = dt.datetime.fromtimestamp((fixes[0].time_utc_ns or 0) / 1e9, dt.UTC)
    assert first.isoformat() == "2002-11-10T00:06:04.970000+00:00"
    later = _decode(payload, {"reference_date": "2015-06-08"})  # 9.8+ years off: next epoch
    assert {r.gps_week for r in later if isinstance(r, GpsFix)} == {2216}


def test_week_zero_after_the_2019_rollover() -> None:
    fix = GpsFix(Stamp(0), "t", None, FixMode.NO_FIX, gps_week=2048, gps_tow_s=1.0, num_sats=0)
    wire = sirf.encode(fix)
    assert wire[4 + 22 : 4 + 24] == b"\x00\x00"  # 10-bit week 0 on the wire
    got = [r for r in _decode(wire, {"reference_date": "2019-06-01"}) if isinstance(r, GpsFix)]
    assert got[0].gps_week == 2048
    got = [r for r in _decode(wire, {"reference_date": "2001-01-01"}) if isinstance(r, GpsFix)]
    assert got[0].gps_week == 1024


def test_mid2_position_and_velocity_from_ecef() -> None:
    lat, lon, h = math.radians(48.15), math.radians(11.58), 500.0
    fix = GpsFix(
        Stamp(0), "t", gpstime.utc_datetime_to_ns(dt.datetime(2025, 7, 8, 12)), FixMode.FIX_3D,
        lat_rad=lat, lon_rad=lon, alt_m=h, vel_n=3.0, vel_e=4.0, vel_d=0.0, num_sats=7, hdop=1.2,
    )  # fmt: skip
    (got,) = [r for r in _decode(sirf.encode(fix), {}) if isinstance(r, GpsFix)]
    assert got.fix_mode == FixMode.FIX_3D and got.num_sats == 7 and got.hdop == 1.2
    assert abs(got.lat_rad - lat) < 2e-7 and abs(got.lon_rad - lon) < 2e-7  # type: ignore[operator]
    assert abs((got.speed_mps or 0) - 5.0) < 0.15
    assert abs(math.degrees(got.track_rad or 0) - math.degrees(math.atan2(4, 3))) < 2.0
    assert got.time_utc_ns == fix.time_utc_ns


def test_ecef_round_trip() -> None:
    for lat_deg, lon_deg, h in ((0, 0, 0), (48.15, 11.58, 500), (-89.9, -179.9, 9000), (90, 0, 10)):
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        back = ecef.to_geodetic(*ecef.to_ecef(lat, lon, h))
        assert abs(back[0] - lat) < 1e-10 and abs(back[2] - h) < 1e-3  # < 1 mm
        if abs(lat_deg) < 90:
            assert abs(back[1] - lon) < 1e-11


def _mid52(status: int, offset: int) -> bytes:
    return frame(MID52.struct.pack(52, 12, 0, 18, 8, 7, 2025, offset, 0, status, 0))


def test_mid52_pps_time_utc_and_gps_scale() -> None:
    utc = gpstime.utc_datetime_to_ns(dt.datetime(2025, 7, 8, 12, 0, 18))
    (mark,) = _decode(_mid52(0x07, 18), {})
    assert isinstance(mark, GpsTimeMark)
    assert mark.pps_aligned and mark.utc_ns == utc and mark.leap_seconds == 18
    # status 1: time valid but on the GPS scale: UTC = GPS - leap (table: 18 s)
    (gps_scale,) = _decode(_mid52(0x01, 0), {})
    assert isinstance(gps_scale, GpsTimeMark)
    assert gps_scale.utc_ns == utc - 18 * gpstime.NS_PER_S and gps_scale.leap_seconds is None
    decoder = sirf.make_decoder()
    assert [r for f in sirf.make_framer().feed(_mid52(0x00, 0)) for r in decoder.decode(f)] == []
    assert decoder.stats["not-valid:52"] == 1


def test_mid41_geodetic_fix_and_time_mark() -> None:
    t = gpstime.utc_datetime_to_ns(dt.datetime(2025, 7, 8, 12, 0, 1, 250000))
    fix = GpsFix(
        Stamp(0), "t", t, FixMode.FIX_3D, lat_rad=math.radians(-33.5), lon_rad=math.radians(151.25),
        alt_m=42.0, speed_mps=12.34, track_rad=math.radians(270.5), num_sats=9, hdop=0.8,
    )  # fmt: skip
    options: dict[str, object] = {"fix_from": "mid41"}
    records = _decode(sirf.encode(fix, options), options)
    mark = next(r for r in records if isinstance(r, GpsTimeMark))
    got = next(r for r in records if isinstance(r, GpsFix))
    assert mark.utc_ns == t and not mark.pps_aligned
    assert got.source == "sirf:41" and got.time_utc_ns == t
    assert abs(math.degrees(got.lat_rad or 0) + 33.5) < 1e-7
    assert got.speed_mps == 12.34 and abs(math.degrees(got.track_rad or 0) - 270.5) < 1e-9
    assert got.alt_m == 42.0


def test_mid4_and_mid7() -> None:
    clock = ClockStatus(Stamp(0), 2370, 345600.25, 8, 94000.0, 1200.0, 123456789)
    (back,) = _decode(sirf.encode(clock), {})
    assert back == clock
    view_records = _decode(frame(b"\x04\x00\xa8\x00\x00\x93\xa5\x0c" + bytes(15 * 12)), {})
    assert view_records == [SatelliteView(Stamp(0), "sirf:4", ())]


def test_binary_commands_are_exact() -> None:
    assert commands.switch_to_nmea(4800) == bytes.fromhex(
        "a0a2001881020101000001010501010100000001000100010001 12c0 0165b0b3".replace(" ", "")
    )
    assert commands.enable_pps_time() == bytes.fromhex("a0a20008a60034010000000000dbb0b3")
    assert commands.set_message_rate(52, 0)[4:12] == bytes([0xA6, 0, 52, 0, 0, 0, 0, 0])
    assert commands.set_binary_baud(38400)[4:5] == b"\x86"


def test_mid98_ublox_extended_navigation() -> None:
    from drivers.sirf.spec import MID98

    lat, lon = math.radians(52.5), math.radians(13.4)
    payload = MID98.struct.pack(
        98, round(lat * 1e8), round(lon * 1e8), 34_000, 12_340, -500, round(math.radians(90) * 1e8),
        0x40 | 4, 2005, 6, 8, 12, 30, 15_250, 10, 8, 6, 5, 4,
    )  # fmt: skip
    (fix,) = _decode(frame(payload), {})
    assert isinstance(fix, GpsFix) and fix.source == "sirf:98"
    assert fix.fix_mode == FixMode.FIX_3D
    assert fix.time_utc_ns == gpstime.utc_datetime_to_ns(
        dt.datetime(2005, 6, 8, 12, 30, 15, 250000)
    )
    assert abs((fix.lat_rad or 0) - lat) < 1e-8 and fix.alt_m == 34.0
    assert fix.speed_mps == 12.34 and abs((fix.vel_e or 0) - 12.34) < 1e-6 and fix.vel_d == 0.5
    assert fix.hdop == 1.2 and fix.pdop == 1.6
