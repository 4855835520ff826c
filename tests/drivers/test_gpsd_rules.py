"""The rules by which a receiver cycle becomes a fix where receivers and gpsd disagree
with the obvious reading (docs/devices/gps.md, "Where gpsd decides"), on sentences
written for each rule."""

from __future__ import annotations

import datetime as dt
import math
import subprocess
import sys
from pathlib import Path

from drivers import gps, nmea
from drivers.gps.capture import capture_date, capture_date_problem, split_capture
from drivers.gpstime import utc_datetime_to_ns
from drivers.nmea.spec import sentence
from drivers.records import FixMode, GpsFix, Stamp
from drivers.sirf import spec as sirf_spec

POS = ("4807.0380", "N", "01131.3240", "E")
OTHER_POS = ("4807.5000", "N", "01131.9000", "E")


def gga(hhmmss: str, quality: str = "1", sats: str = "07", alt: str = "545.4",
        pos: tuple[str, ...] = POS) -> bytes:  # fmt: skip
    return sentence("GPGGA", [hhmmss, *pos, quality, sats, "0.9", alt, "M", "46.9", "M", "", ""])


def gsa(mode: str, prns: list[str]) -> bytes:
    slots = [*prns, *[""] * (12 - len(prns))]
    return sentence("GPGSA", ["A", mode, *slots, "1.8", "0.9", "1.5"])


def rmc(hhmmss: str, pos: tuple[str, ...] = POS, status: str = "A") -> bytes:
    return sentence("GPRMC", [hhmmss, status, *pos, "010.0", "084.4", "140319", "", ""])


def gll(hhmmss: str, pos: tuple[str, ...] = POS) -> bytes:
    return sentence("GPGLL", [*pos, hhmmss, "A"])


def fixes(sentences: list[bytes]) -> list[GpsFix]:
    framer, decoder = nmea.make_framer(), nmea.make_decoder()
    records = [r for f in framer.feed(b"".join(sentences)) for r in decoder.decode(f)]
    return [r for r in records + decoder.flush() if isinstance(r, GpsFix)]


SEVEN = ["03", "06", "09", "14", "17", "22", "28"]


def test_rmc_after_a_2d_gsa_listing_seven_satellites_is_3d() -> None:
    """SiRF order GGA, GSA, RMC: gpsd's RMC takes 3-D from 4+ satellites used, whatever
    the GSA's mode field said before it."""
    (fix,) = fixes([gga("123519.00"), gsa("2", SEVEN), rmc("123519.00")])
    assert fix.fix_mode == FixMode.FIX_3D and fix.alt_m == 545.4


def test_gga_after_a_2d_gsa_is_3d_with_altitude_from_four_satellites() -> None:
    (fix,) = fixes([gsa("2", SEVEN), gga("123519.00")])
    assert fix.fix_mode == FixMode.FIX_3D


def test_a_2d_gsa_after_the_gga_decides_when_nothing_follows() -> None:
    """The last statement of the cycle wins (gpsd's merge order)."""
    (fix,) = fixes([gga("123519.00"), gsa("2", ["03", "06", "09"])])
    assert fix.fix_mode == FixMode.FIX_2D and fix.alt_m is None


def test_gga_quality_1_with_no_satellite_used_is_no_fix() -> None:
    (fix,) = fixes([gga("123519.00", sats="00")])
    assert fix.fix_mode == FixMode.NO_FIX and fix.lat_rad is None


def test_gga_with_altitude_from_three_satellites_is_2d() -> None:
    (fix,) = fixes([gga("123519.00", sats="03")])
    assert fix.fix_mode == FixMode.FIX_2D and fix.alt_m is None


def test_a_gll_stamped_a_second_late_with_the_same_position_is_the_same_epoch() -> None:
    bursts = []
    for second in range(5):
        t, late = f"1235{10 + second}.00", f"1235{11 + second}.00"
        bursts += [gga(t), rmc(t), gll(late)]
    out = fixes(bursts)
    assert [f.time_utc_ns for f in out] == sorted({f.time_utc_ns for f in out})
    assert len(out) == 5  # one per burst, as gpsd reports


def test_a_gll_a_second_later_with_another_position_is_its_own_epoch() -> None:
    out = fixes([gga("123510.00"), rmc("123510.00"), gll("123511.00", OTHER_POS)])
    assert len(out) == 2


def test_the_last_position_of_a_cycle_wins() -> None:
    """A device relaying two position sources: gpsd keeps the last sentence's."""
    (fix,) = fixes([gga("123519.00"), gll("123519.00", OTHER_POS)])
    lat = 48 + 7.5 / 60
    assert fix.lat_rad is not None and abs(math.degrees(fix.lat_rad) - lat) < 1e-9


def _mid98(when_s: float) -> bytes:
    lat, lon = math.radians(48.1), math.radians(11.5)
    seconds_ms = round(when_s * 1000)
    payload = sirf_spec.MID98.struct.pack(
        98, round(lat * 1e8), round(lon * 1e8), 545_000, 10_000, 0, 0,
        0x40 | 4, 2019, 3, 14, 12, 35, seconds_ms, 10, 8, 6, 5, 4,
    )  # fmt: skip
    return sirf_spec.frame(payload)


def test_mid2_and_mid98_of_one_epoch_give_one_fix() -> None:
    t = utc_datetime_to_ns(dt.datetime(2019, 3, 14, 12, 35, 19))
    mid2 = gps.encode(
        GpsFix(
            stamp=Stamp(arrival_ns=0), source="sirf:2", time_utc_ns=t, fix_mode=FixMode.FIX_3D,
            lat_rad=math.radians(48.1), lon_rad=math.radians(11.5), alt_m=545.0,
        ),
        {"encode_as": "sirf", "leap_seconds": 18},
    )  # fmt: skip
    data = mid2 + _mid98(19.0) + _mid98(20.0)  # the next epoch's MID 98 is a fix of its own
    decoder = gps.make_decoder({"leap_seconds": 18, "reference_date": "2019-03-14"})
    records = [r for f in gps.make_framer().feed(data) for r in decoder.decode(f)]
    out = [r for r in records if isinstance(r, GpsFix)]
    assert [f.source for f in out] == ["sirf:2", "sirf:98"]
    assert out[1].time_utc_ns == t + 1_000_000_000
    assert decoder.stats["same-epoch:98"] == 1


def test_capture_header_dates() -> None:
    def header(date: str) -> dict[str, str]:
        return split_capture(f"# Name: x\n# Date: {date}\n$GPGGA".encode())[0]

    assert capture_date(header("2019-04-07")) == "2019-04-07"
    assert capture_date(header("2019-3-14")) == "2019-03-14"  # no zero padding: still a date
    assert capture_date(header("2025-07-32")) is None
    assert "not a date" in (capture_date_problem(header("2025-07-32")) or "")
    assert capture_date_problem(header("2019-3-14")) is None


def test_decode_ignores_a_malformed_capture_date_with_one_line(tmp_path: Path) -> None:
    capture = tmp_path / "bad-date.log"
    capture.write_bytes(b"# Date: 2025-07-32\n" + gga("123519.00") + rmc("123519.00"))
    result = subprocess.run(
        [sys.executable, "-m", "memsnav", "decode", "--protocol", "nmea", str(capture)],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "GpsFix" in result.stdout
    warnings = [line for line in result.stderr.splitlines() if "not a date" in line]
    assert len(warnings) == 1 and str(capture) in warnings[0]
