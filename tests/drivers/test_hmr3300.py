"""HMR3300 driver: datasheet lines, field order, replies, garbage, partial lines, encoder."""

from __future__ import annotations

import math

import pytest

from drivers import hmr3300, registry
from drivers.hmr3300 import commands
from drivers.records import CompassReading, DeviceReply, MagneticField, Record, Stamp
from drivers.tables import ConfigError


def decode_all(
    chunks: list[bytes], options: dict[str, object] | None = None
) -> tuple[list[Record], hmr3300.Hmr3300Framer]:
    framer = hmr3300.make_framer(options)
    decoder = hmr3300.make_decoder(options)
    frames = [f for c in chunks for f in framer.feed(c, 99)] + framer.flush()
    return [r for f in frames for r in decoder.decode(f)], framer


def test_datasheet_heading_line() -> None:
    (reading,), _ = decode_all([b"123.4, 18.6, -0.5\r\n"])
    assert isinstance(reading, CompassReading)
    assert reading.stamp == Stamp(arrival_ns=99)
    assert reading.heading_rad == pytest.approx(math.radians(123.4))  # magnetic: no declination
    assert reading.pitch_rad == pytest.approx(math.radians(18.6))
    assert reading.roll_rad == pytest.approx(math.radians(-0.5))


def test_field_order_is_configurable() -> None:
    (reading,), _ = decode_all(
        [b"123.4, 18.6, -0.5\r\n"], {"field_order": ["heading", "roll", "pitch"]}
    )
    assert isinstance(reading, CompassReading)
    assert reading.roll_rad == pytest.approx(math.radians(18.6))
    assert reading.pitch_rad == pytest.approx(math.radians(-0.5))


def test_datasheet_magnetometer_line() -> None:
    (field,), _ = decode_all([b"1256, -234, -1894\r\n"])
    assert field == MagneticField(Stamp(99), 1256, -234, -1894)


def test_replies_and_banner() -> None:
    records, _ = decode_all([b"HMR3300 Rev 1.6\r\n#I\r\n1.0, 2.0, 3.0\r\n"])
    assert records[0] == DeviceReply(Stamp(99), "hmr3300", "banner", "HMR3300 Rev 1.6")
    assert records[1] == DeviceReply(Stamp(99), "hmr3300", "invalid-command", "#I")
    assert isinstance(records[2], CompassReading)


def test_out_of_range_values_are_none() -> None:
    (reading,), _ = decode_all([b"361.0, 95.0, -10.0\r\n"])
    assert isinstance(reading, CompassReading)
    assert reading.heading_rad is None
    assert reading.pitch_rad is None
    assert reading.roll_rad == pytest.approx(math.radians(-10.0))
    (full,), _ = decode_all([b"360.0, 0.0, 0.0\r\n"])
    assert isinstance(full, CompassReading) and full.heading_rad == 0.0


def test_garbage_before_a_sentence_costs_only_the_garbage() -> None:
    records, framer = decode_all([b"\x00\xfe\x13junk 45.0, 1.0, 2.0\r\n", b"\xff\xff\r\n"])
    assert len(records) == 1
    assert isinstance(records[0], CompassReading)
    assert records[0].heading_rad == pytest.approx(math.radians(45.0))
    stats = framer.stats
    assert stats.bytes_dropped["garbage"] == 8
    assert stats.rejected["malformed"] == 1
    assert stats.frames["heading"] == 1


def test_junk_ending_in_a_digit_is_indistinguishable() -> None:
    # documented limit: no start marker, so "12" + "4.0, ..." reads as heading 124.0
    (reading,), _ = decode_all([b"12" + b"4.0, 5.0, 6.0\r\n"])
    assert isinstance(reading, CompassReading)
    assert reading.heading_rad == pytest.approx(math.radians(124.0))


def test_partial_lines_across_chunks_and_at_flush() -> None:
    line = b"200.5, -3.2, 4.4\r\n"
    chunks = [line[:3], line[3:9], line[9:] + b"10.0, 1"]
    records, framer = decode_all(chunks)
    assert len(records) == 1
    assert framer.stats.rejected["truncated"] == 1
    assert framer.stats.bytes_dropped["truncated"] == 7


def test_overlong_line_keeps_its_tail() -> None:
    records, framer = decode_all([b"x" * 300, b"9.9, 1.0, 2.0\r\n"])
    assert len(records) == 1
    assert framer.stats.bytes_dropped["overlong"] > 0


def test_blank_and_lf_only_lines() -> None:
    records, framer = decode_all([b"\r\n\n1.0, 2.0, 3.0\n"])
    assert len(records) == 1
    assert framer.stats.bytes_dropped["empty"] == 3


def test_mixed_lines_are_malformed() -> None:
    records, framer = decode_all([b"1.0, 2, 3.0\r\n1, 2\r\n"])
    assert records == []
    assert framer.stats.rejected["malformed"] == 2


def test_encoder_prints_like_the_device() -> None:
    r = CompassReading(Stamp(0), math.radians(123.44), math.radians(18.6), math.radians(-0.5))
    assert hmr3300.encode(r) == b"123.4, 18.6, -0.5\r\n"
    wrap = CompassReading(Stamp(0), math.radians(359.97), math.radians(-0.01), 0.0)
    assert hmr3300.encode(wrap) == b"0.0, 0.0, 0.0\r\n"
    negative = CompassReading(Stamp(0), math.radians(-90.0), 0.0, 0.0)
    assert hmr3300.encode(negative) == b"270.0, 0.0, 0.0\r\n"
    hrp = {"field_order": ["heading", "roll", "pitch"]}
    assert hmr3300.encode(r, hrp) == b"123.4, -0.5, 18.6\r\n"
    assert hmr3300.encode(r, {"separator": ","}) == b"123.4,18.6,-0.5\r\n"
    assert hmr3300.encode(MagneticField(Stamp(0), 1256, -234, -1894)) == b"1256, -234, -1894\r\n"
    assert hmr3300.encode(DeviceReply(Stamp(0), "hmr3300", "invalid-command")) == b"#I\r\n"


def test_encoder_refuses_missing_fields_and_foreign_records() -> None:
    with pytest.raises(ValueError, match="heading"):
        hmr3300.encode(CompassReading(Stamp(0), None, 0.0, 0.0))
    with pytest.raises(ValueError):
        hmr3300.encode(DeviceReply(Stamp(0), "hmr3300", "banner", "not a model line"))
    with pytest.raises(ValueError):
        hmr3300.encode(DeviceReply(Stamp(0), "hmr3300", "ping"))
    with pytest.raises(TypeError):
        hmr3300.encode(object())  # type: ignore[arg-type]


def test_options_are_strict() -> None:
    with pytest.raises(ConfigError, match=r"hmr3300\.field_order"):
        hmr3300.make_decoder({"field_order": ["heading", "pitch"]})
    with pytest.raises(ConfigError, match=r"hmr3300\.baud"):
        hmr3300.make_framer({"baud": 19200})
    with pytest.raises(ConfigError, match=r"hmr3300\.separator"):
        hmr3300.make_decoder({"separator": ";"})


def test_registered() -> None:
    line = b"10.0, 1.0, -1.0\r\n"
    (frame,) = registry.make_framer("hmr3300").feed(line)
    (reading,) = registry.make_decoder("hmr3300").decode(frame)
    assert registry.encode("hmr3300", reading) == line


def test_commands() -> None:
    assert commands.HEADING_MODE == b"*H\r\n"
    assert commands.MAGNETOMETER_MODE == b"*M\r\n"
    assert commands.START_STOP == b"*S\r\n"
    assert commands.QUERY == b"*Q\r\n"


def test_leading_blanks_are_not_garbage() -> None:
    records, framer = decode_all([b"  12.5,  -1.0,   2.0 \r\n"])
    assert len(records) == 1
    assert sum(framer.stats.bytes_dropped.values()) == 0
