"""NMEA framer and decoder: the damage real receivers do, and the date across midnight."""

from __future__ import annotations

import datetime as dt
import math

import pynmea2

from drivers import nmea
from drivers.gpstime import utc_datetime_to_ns
from drivers.nmea import commands
from drivers.nmea.spec import LAYOUTS, checksum, sentence
from drivers.records import FixMode, GpsFix, GpsTimeMark, SatelliteView
from tests.drivers.contract import feed_chunked

GGA = b"$GPGGA,000345.03,4808.9993,N,01135.0798,E,1,04,01.4,00459.9,M,0046.2,M,,*53"
RMC = b"$GPRMC,000345.03,A,4808.9993,N,01135.0798,E,000.1,000.0,070419,003.0,E,A*33"
GSA = b"$GPGSA,A,3,20,,,,13,31,,04,,,,,02.7,01.4,02.3*05"


def frames(data: bytes, chunk: int | None = None) -> tuple[list[bytes], nmea.NmeaFramer]:
    framer = nmea.make_framer()
    return [f.data for f in feed_chunked(framer, data, chunk)], framer


def decode_all(lines: list[bytes]) -> list[object]:
    framer, decoder = nmea.make_framer(), nmea.make_decoder()
    records: list[object] = []
    for frame in framer.feed(b"\r\n".join(lines) + b"\r\n"):
        records += decoder.decode(frame)
    return records + decoder.flush()


def test_layouts_match_pynmea2_field_names() -> None:
    for kind, layout in LAYOUTS.items():
        names = tuple(f[1] for f in pynmea2.TalkerSentence.sentence_types[kind].fields)
        assert names[: len(layout)] == layout, kind


def test_checksum_matches_pynmea2() -> None:
    for line in (GGA, RMC, GSA):
        body = line[1:-3]
        assert checksum(body) == pynmea2.NMEASentence.checksum(body.decode())
        assert (
            sentence(body.split(b",")[0].decode(), body.decode().split(",")[1:]) == line + b"\r\n"
        )


def test_junk_nul_and_glued_sentences_keep_every_intact_sentence() -> None:
    data = (
        b"\x00\x00garbage" + GGA + b"\r\n"
        + b"$GPRMC,000346.03,A,4808\x00\x00\x00  \r\n"  # NULs inside: lost
        + GSA + RMC + b"\r\n"  # glued: the first is lost, the second kept
        + b"$GPGGA,000347.03,4808.9993,N,01135.0798,E,1,04,01.4,00459.9,M,0046.2,M,,*00\r\n"
        + b"$GPGGA,000348.03,4808.99"  # truncated at end of input
    )  # fmt: skip
    got, framer = frames(data)
    assert got == [GGA, RMC]
    assert framer.stats.rejected == {
        "non-printable": 1,
        "unterminated": 1,
        "bad-checksum": 1,
        "truncated": 1,
    }
    assert framer.stats.bytes_dropped["junk"] >= len(b"\x00\x00garbage")


def test_missing_checksum_is_rejected_not_accepted() -> None:
    got, framer = frames(b"$GPGGA,012530.562,4131.7353,N,09336.8150,W,0,00,50.\r\n" + GGA + b"\n")
    assert got == [GGA]
    assert framer.stats.rejected == {"no-checksum": 1}


def test_lf_only_and_lower_case_checksum() -> None:
    lower = GGA[:-2] + GGA[-2:].lower()
    got, _ = frames(lower + b"\n" + RMC + b"\n")
    assert got == [lower, RMC]


def test_byte_by_byte_feed_gives_the_same_frames() -> None:
    data = b"xx" + GGA + b"\r\n" + GSA + b"\r\n" + RMC + b"\r\n"
    assert frames(data, chunk=1)[0] == frames(data)[0] == [GGA, GSA, RMC]


def test_overlong_line_is_dropped() -> None:
    got, framer = frames(b"$GP" + b"A" * 500 + b"\r\n" + GGA + b"\r\n", chunk=7)
    assert got == [GGA]
    assert framer.stats.rejected["too-long"] == 1


def test_unknown_and_proprietary_sentences_are_counted_not_fatal() -> None:
    mss = sentence("GPMSS", ["0", "0", "0.000000", "200", ""]).strip()
    plcs = sentence("PLCS", ["REV", "PLN012054S07"]).strip()
    records = decode_all([mss, plcs, GGA, RMC])
    framer_frames, _ = frames(mss + b"\r\n" + plcs + b"\r\n")
    assert framer_frames == [mss, plcs]
    assert any(isinstance(r, GpsFix) for r in records)
    decoder = nmea.make_decoder()
    for f in nmea.make_framer().feed(mss + b"\r\n" + plcs + b"\r\n"):
        assert decoder.decode(f) == []
    assert decoder.stats == {"ignored:MSS": 1, "ignored:PLCS": 1}


def test_cycle_becomes_one_fix_with_gpsd_fields() -> None:
    records = decode_all([RMC, GGA, GSA])
    fixes = [r for r in records if isinstance(r, GpsFix)]
    assert len(fixes) == 1
    fix = fixes[0]
    assert fix.source == "nmea:GGA+GSA+RMC"
    assert fix.fix_mode == FixMode.FIX_3D
    assert fix.time_utc_ns == utc_datetime_to_ns(dt.datetime(2019, 4, 7, 0, 3, 45, 30000))
    assert abs(math.degrees(fix.lat_rad or 0) - (48 + 8.9993 / 60)) < 1e-12
    assert abs(math.degrees(fix.lon_rad or 0) - (11 + 35.0798 / 60)) < 1e-12
    assert fix.alt_m == 459.9
    assert fix.num_sats == 4 and fix.hdop == 1.4 and fix.pdop == 2.7
    assert abs((fix.speed_mps or 0) - 0.1 * 1852 / 3600) < 1e-12
    marks = [r for r in records if isinstance(r, GpsTimeMark)]
    assert [m.utc_ns for m in marks] == [fix.time_utc_ns]


def _cycle(hhmmss: str, ddmmyy: str | None) -> list[bytes]:
    gga = sentence("GPGGA", f"{hhmmss},4808.9993,N,01135.0798,E,1,05,1.2,460.0,M,,,,".split(","))
    out = [gga.strip()]
    if ddmmyy:
        rmc = f"{hhmmss},A,4808.9993,N,01135.0798,E,0.0,0.0,{ddmmyy},,,A"
        out.append(sentence("GPRMC", rmc.split(",")).strip())
    return out


def test_date_is_carried_across_midnight_to_gga() -> None:
    # GGA before RMC in each cycle (SiRF order); at 00:00:00 the GGA comes before
    # any RMC of the new day: its date must already be the 8th, not the 7th.
    lines = (
        _cycle("235958.00", "070419") + _cycle("235959.00", "070419") + _cycle("000000.00", None)
    )
    lines += _cycle("000001.00", None)
    fixes = [r for r in decode_all(lines) if isinstance(r, GpsFix)]
    times = [dt.datetime.fromtimestamp((f.time_utc_ns or 0) / 1e9, dt.UTC) for f in fixes]
    assert [t.isoformat() for t in times] == [
        "2019-04-07T23:59:58+00:00",
        "2019-04-07T23:59:59+00:00",
        "2019-04-08T00:00:00+00:00",
        "2019-04-08T00:00:01+00:00",
    ]


def test_no_date_yet_means_no_time_and_rmc_v_date_is_not_trusted() -> None:
    v_rmc = sentence("GPRMC", ["235948.00", "V", "", "", "", "", "", "", "161206", "", "", "N"])
    records = decode_all([*_cycle("000001.00", None), v_rmc.strip()])
    fixes = [r for r in records if isinstance(r, GpsFix)]
    assert [f.time_utc_ns for f in fixes] == [None, None]
    assert fixes[1].fix_mode == FixMode.NO_FIX and fixes[1].lat_rad is None


def test_zda_dates_the_following_cycles() -> None:
    zda = sentence("GPZDA", ["000427.00", "22", "08", "1999", "", ""]).strip()
    records = decode_all([zda, *_cycle("000428.00", None)])
    fixes = [r for r in records if isinstance(r, GpsFix)]
    assert fixes[-1].time_utc_ns == utc_datetime_to_ns(dt.datetime(1999, 8, 22, 0, 4, 28))


def test_gsv_cycle_becomes_one_satellite_view_with_used_flags_from_gsa() -> None:
    gsv1 = b"$GPGSV,2,1,05,20,76,058,40,11,73,252,,06,41,274,,13,41,185,33"
    gsv2 = b"$GPGSV,2,2,05,31,27,059,40"
    lines = [GSA, *(line + b"*%02X" % checksum(line[1:]) for line in (gsv1, gsv2))]
    views = [r for r in decode_all(lines) if isinstance(r, SatelliteView)]
    assert len(views) == 1
    sats = views[0].satellites
    assert [s.prn for s in sats] == [20, 11, 6, 13, 31]
    assert [s.used for s in sats] == [True, False, False, True, True]
    assert sats[1].snr_dbhz is None
    assert abs(math.degrees(sats[0].elevation_rad or 0) - 76) < 1e-12


def _sealed(body: bytes) -> bytes:
    return body + b"*%02X" % checksum(body[1:])


def _used(records: list[object]) -> dict[str, list[tuple[int, bool | None]]]:
    return {
        v.source: [(s.prn, s.used) for s in v.satellites]
        for v in records
        if isinstance(v, SatelliteView)
    }


def test_the_gsas_of_one_cycle_add_up_by_constellation() -> None:
    # a multi-GNSS receiver: one GSA per constellation (NMEA 4.11 system ID in field 18;
    # BeiDou PRNs overlap GPS's, so "used" is kept per constellation)
    rmc = RMC.replace(b"$GPRMC", b"$GNRMC").rpartition(b"*")[0]
    cycle = [
        _sealed(rmc),
        _sealed(b"$GNGSA,A,3,07,13,,,,,,,,,,,02.7,01.4,02.3,1"),
        _sealed(b"$GNGSA,A,3,65,66,,,,,,,,,,,02.7,01.4,02.3,2"),
        _sealed(b"$GNGSA,A,3,05,,,,,,,,,,,,02.7,01.4,02.3,4"),
        _sealed(b"$GPGSV,1,1,03,05,40,100,30,07,50,200,35,13,60,300,40"),
        _sealed(b"$GLGSV,1,1,03,65,40,100,30,66,50,200,35,70,60,300,40"),
        _sealed(b"$GBGSV,1,1,02,05,40,100,30,07,50,200,35"),
    ]
    used = _used(decode_all(cycle))
    assert used["nmea:GPGSV"] == [(5, False), (7, True), (13, True)]
    assert used["nmea:GLGSV"] == [(65, True), (66, True), (70, False)]
    assert used["nmea:GBGSV"] == [(5, True), (7, False)]
    # NMEA 4.10 and older: GNGSA without a system ID, or GPGSA + GLGSA, also add up
    older = [
        _sealed(rmc),
        _sealed(b"$GNGSA,A,3,07,13,,,,,,,,,,,02.7,01.4,02.3"),
        _sealed(b"$GNGSA,A,3,65,,,,,,,,,,,,02.7,01.4,02.3"),
        cycle[4],
        cycle[5],
    ]
    used = _used(decode_all(older))
    assert used["nmea:GPGSV"] == [(5, False), (7, True), (13, True)]
    assert used["nmea:GLGSV"] == [(65, True), (66, False), (70, False)]


def test_a_new_cycle_starts_the_used_satellites_afresh() -> None:
    first = [RMC, _sealed(b"$GPGSA,A,3,05,07,,,,,,,,,,,02.7,01.4,02.3")]
    second_rmc = _sealed(RMC.rpartition(b"*")[0].replace(b"000345.03", b"000346.03"))
    second = [second_rmc, _sealed(b"$GPGSA,A,3,13,,,,,,,,,,,,02.7,01.4,02.3")]
    gsv = _sealed(b"$GPGSV,1,1,03,05,40,100,30,07,50,200,35,13,60,300,40")
    used = _used(decode_all([*first, *second, gsv]))
    assert used["nmea:GPGSV"] == [(5, False), (7, False), (13, True)]


def test_the_old_four_field_vtg_gives_speed_and_track() -> None:
    # NMEA before 2.3: "track true, track magnetic, knots, km/h" without unit letters
    rmc = _sealed(b"$GPRMC,000345.03,A,4808.9993,N,01135.0798,E,,,070419,003.0,E,A")
    vtg = _sealed(b"$GPVTG,054.7,034.4,005.5,010.2")
    fix = next(r for r in decode_all([rmc, vtg, GGA]) if isinstance(r, GpsFix))
    assert fix.track_rad == math.radians(54.7)
    assert fix.speed_mps == 5.5 * 1852.0 / 3600.0


def test_a_dop_of_zero_is_none() -> None:
    # receivers without a fix fill the DOPs with 0.0 (gp-320fw cold boot); a DOP is >= 1
    gga = _sealed(b"$GPGGA,000430.00,,,,,0,00,0.0,,M,,M,,")
    gsa = _sealed(b"$GPGSA,A,1,,,,,,,,,,,,,0.0,0.0,0.0")
    fix = next(r for r in decode_all([gga, gsa]) if isinstance(r, GpsFix))
    assert fix.hdop is None and fix.pdop is None


def test_invalid_fields_are_none_not_zero_or_strings() -> None:
    fields = ["999999", "48x8.99", "N", "01135.0798", "E", "1", "", "", "", "M", "", "", "", ""]
    bad = sentence("GPGGA", fields).strip()
    decoder = nmea.make_decoder()
    records = [r for f in nmea.make_framer().feed(bad + b"\r\n") for r in decoder.decode(f)]
    records += decoder.flush()
    fix = next(r for r in records if isinstance(r, GpsFix))
    assert fix.time_utc_ns is None and fix.lat_rad is None and fix.num_sats is None
    assert decoder.stats["invalid-field:GGA.position"] == 1


def test_commands_are_exact() -> None:
    assert commands.switch_to_sirf(9600) == b"$PSRF100,0,9600,8,1,0*0C\r\n"
    assert commands.switch_to_sirf(4800) == b"$PSRF100,0,4800,8,1,0*0F\r\n"
    assert commands.switch_to_sirf(38400) == b"$PSRF100,0,38400,8,1,0*3C\r\n"
    assert commands.switch_to_sirf(115200) == b"$PSRF100,0,115200,8,1,0*04\r\n"
    assert commands.set_serial_port(commands.PROTOCOL_NMEA, 4800) == b"$PSRF100,1,4800,8,1,0*0E\r\n"
    query = commands.query("GGA")
    assert query.startswith(b"$PSRF103,00,01,00,01*")
    assert pynmea2.parse(query.decode().strip(), check=True).sentence_type == "SRF103"
    assert commands.set_rate("ZDA", 1).startswith(b"$PSRF103,08,00,01,01*")


def test_rmc_dates_are_moved_by_week_rollovers_to_near_the_reference() -> None:
    # A TripNav TN-204 (gpsd corpus) sends 2002-10-26 in 2022: the 10-bit week bug.
    rmc = b"$GPRMC,230148,A,3348.605,N,11821.126,W,000.0,209.4,261002,013.8,E*6B\r\n"

    def first_time(options: dict[str, object] | None) -> str:
        decoder = nmea.make_decoder(options)
        records = [r for f in nmea.make_framer().feed(rmc) for r in decoder.decode(f)]
        fix = next(r for r in records + decoder.flush() if isinstance(r, GpsFix))
        return dt.datetime.fromtimestamp((fix.time_utc_ns or 0) / 1e9, dt.UTC).isoformat()

    assert first_time(None) == "2022-06-11T23:01:48+00:00"  # as gpsd reports it
    assert first_time({"reference_date": "2005-03-18"}) == "2002-10-26T23:01:48+00:00"


def test_a_valid_cycle_without_dimension_keeps_the_last_mode() -> None:
    fields = "000002.00,A,4808.9993,N,01135.0798,E,0.0,0.0,070419,,,A"
    rmc_only = sentence("GPRMC", fields.split(","))
    records = decode_all([*_cycle("000001.00", "070419"), GSA, rmc_only.strip()])
    modes = [r.fix_mode for r in records if isinstance(r, GpsFix)]
    assert modes == [FixMode.FIX_3D, FixMode.FIX_3D]
    alone = [r.fix_mode for r in decode_all([rmc_only.strip()]) if isinstance(r, GpsFix)]
    assert alone == [FixMode.FIX_2D]
