"""NMEA and SiRF binary mixed on one stream (``gps``), as a receiver switching modes."""

from __future__ import annotations

import datetime as dt
import math

from drivers import gps, gpstime
from drivers.nmea import commands as nmea_commands
from drivers.records import FixMode, GpsFix, Stamp
from drivers.sirf import commands as sirf_commands
from drivers.sirf.spec import frame
from tests.drivers.contract import feed_chunked

GGA = b"$GPGGA,000345.03,4808.9993,N,01135.0798,E,1,04,01.4,00459.9,M,0046.2,M,,*53"
RMC = b"$GPRMC,000345.03,A,4808.9993,N,01135.0798,E,000.1,000.0,070419,003.0,E,A*33"
POLL = sirf_commands.poll_version()


def _fix() -> GpsFix:
    return GpsFix(
        Stamp(0), "t", gpstime.utc_datetime_to_ns(dt.datetime(2025, 7, 8, 12)), FixMode.FIX_3D,
        lat_rad=math.radians(48.1), lon_rad=math.radians(11.5), alt_m=500.0, vel_n=1.0,
        vel_e=0.0, vel_d=0.0, num_sats=6, hdop=1.0,
    )  # fmt: skip


def test_switch_from_nmea_to_binary_mid_stream() -> None:
    binary = gps.encode(_fix(), {"encode_as": "sirf"})
    data = (
        GGA + b"\r\n" + RMC + b"\r\n" + nmea_commands.switch_to_sirf(38400)
        + b"$GPGSA,A,3,20,,,"  # cut off by the mode switch
        + binary + POLL + b"\x00\xff" + binary
    )  # fmt: skip
    for chunk in (len(data), 1, 5):
        framer = gps.make_framer()
        got = feed_chunked(framer, data, chunk)
        assert [(f.protocol, f.kind) for f in got] == [
            ("nmea", "GGA"), ("nmea", "RMC"), ("nmea", "PSRF100"),
            ("sirf", "2"), ("sirf", "132"), ("sirf", "2"),
        ]  # fmt: skip
        assert framer.stats.rejected == {"non-printable": 1}


def test_mixed_stream_decodes_fixes_from_both() -> None:
    binary = gps.encode(_fix(), {"encode_as": "sirf"})
    data = GGA + b"\r\n" + RMC + b"\r\n" + binary
    framer, decoder = gps.make_framer(), gps.make_decoder({"leap_seconds": 18})
    records = [r for f in framer.feed(data) for r in decoder.decode(f)] + decoder.flush()
    sources = sorted(r.source for r in records if isinstance(r, GpsFix))
    assert sources == ["nmea:GGA+RMC", "sirf:2"]


def test_dollar_inside_a_sirf_payload_does_not_start_a_sentence() -> None:
    tricky = frame(b"\x06$GPGGA,1,2*00\r\n")
    framer = gps.make_framer()
    got = framer.feed(GGA + b"\r\n" + tricky + RMC + b"\r\n")
    assert [f.data for f in got] == [GGA, tricky, RMC]


def test_options_split_between_nmea_and_sirf_and_stay_strict() -> None:
    options = gps.gps_options({"max_sentence_bytes": 90, "leap_seconds": 17, "encode_as": "sirf"})
    assert options.nmea.max_sentence_bytes == 90 and options.sirf.leap_seconds == 17
    try:
        gps.gps_options({"no_such_option": 1})
    except ValueError as exc:
        assert "gps.no_such_option" in str(exc)
    else:
        raise AssertionError("unknown option accepted")


def test_noise_that_looks_like_a_sirf_header_does_not_delay_nmea() -> None:
    # A0 A2 with a length of 2047 (line noise at start-up, a frame cut by a mode
    # switch), then NMEA as a 4800-baud port delivers it: every sentence comes out
    # with the arrival time of its own chunk, as without the noise.
    sentences = [GGA + b"\r\n", RMC + b"\r\n"] * 10

    def stamped(first: bytes) -> list[tuple[bytes, int]]:
        framer = gps.make_framer()
        out = []
        for k, data in enumerate([first, *sentences]):
            out += [(f.data, f.arrival_ns) for f in framer.feed(data, arrival_ns=k)]
        return out + [(f.data, f.arrival_ns) for f in framer.flush()]

    clean = stamped(b"")
    assert len(clean) == 20
    assert stamped(b"\xa0\xa2\x07\xff") == clean
