"""RGA300CA driver: known packets, checksums, resync, replies, timer, options, commands."""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers import registry, rga300ca
from drivers.records import DeviceReply, ImuSample, ImuVariant, Stamp
from drivers.rga300ca import commands, spec
from drivers.rga300ca.framer import not_version_like
from drivers.tables import ConfigError
from tests.drivers.rga300ca_strategies import reply_records


def aa55_packet(words: tuple[int, ...]) -> bytes:
    body = struct.pack(">hhhhhhHHHH", *words)
    return b"\xaa\x55" + body + struct.pack(">H", sum(body) & 0xFFFF)


def dmu_packet(words: tuple[int, ...]) -> bytes:
    body = struct.pack(">hhhhhhHH", *words)
    return b"\xff" + body + bytes([sum(body) & 0xFF])


def decode_all(data: bytes, options: Mapping[str, object] | None = None) -> list[object]:
    framer = rga300ca.make_framer(options)
    decoder = rga300ca.make_decoder(options)
    frames = framer.feed(data, 77) + framer.flush()
    return [r for f in frames for r in decoder.decode(f)]


def test_spec_tables_add_up() -> None:
    assert spec.AA55.body.size == 20
    assert spec.DMU_SCALED.body.size == 16
    assert [f.offset for f in spec.AA55.fields] == list(range(2, 22, 2))


def test_aa55_known_packet_in_si_units() -> None:
    # roll 4096 -> 22.5 deg; yaw 8192 -> 37.5 deg/s (AR 100); accel 16384 -> 1.5 g (GR 2)
    packet = aa55_packet((4096, -4096, 8192, 16384, -16384, 0, 1234, 1200, 300, 5))
    (sample,) = decode_all(packet)
    assert isinstance(sample, ImuSample)
    assert sample.variant is ImuVariant.AA55
    assert sample.stamp == Stamp(arrival_ns=77)
    assert sample.roll == pytest.approx(math.radians(22.5))
    assert sample.pitch == pytest.approx(math.radians(-22.5))
    assert sample.gyro_z == pytest.approx(math.radians(37.5))
    assert sample.gyro_x is None and sample.gyro_y is None  # a yaw-rate gyro only
    assert sample.accel_x == pytest.approx(1.5 * 9.80665)
    assert sample.accel_y == pytest.approx(-1.5 * 9.80665)
    assert sample.accel_z == 0.0
    assert sample.temperature_c == pytest.approx((1200 * 5 / 4096 - 1.375) * 44.44)
    assert (sample.timer_raw, sample.timer_ticks) == (1234, 0)
    assert (sample.part_number, sample.status) == (300, 5)


def test_dmu_known_packet_and_configured_ranges() -> None:
    packet = dmu_packet((8192, -8192, 32767, 16384, 0, -32768, 1126, 65535))
    options = {"variant": "dmu-scaled", "rate_range_dps": 200, "g_range": 4, "divisor": 32767}
    (sample,) = decode_all(packet, options)
    assert isinstance(sample, ImuSample)
    assert sample.variant is ImuVariant.DMU_SCALED
    assert sample.gyro_x == pytest.approx(math.radians(8192 * 300 / 32767))
    assert sample.gyro_z == pytest.approx(math.radians(300.0))
    assert sample.accel_x == pytest.approx(16384 * 6 / 32767 * 9.80665)
    assert sample.accel_z == pytest.approx(-32768 * 6 / 32767 * 9.80665)
    assert sample.roll is None and sample.pitch is None
    assert sample.timer_raw == 65535


def test_configurable_gravity() -> None:
    packet = aa55_packet((0, 0, 0, 16384, 0, 0, 0, 0, 0, 0))
    (sample,) = decode_all(packet, {"gravity_mps2": 9.808})  # the paper's lab g
    assert isinstance(sample, ImuSample)
    assert sample.accel_x == pytest.approx(1.5 * 9.808)


def test_checksum_failure_is_rejected_and_next_packet_recovered() -> None:
    good = aa55_packet((1, 2, 3, 4, 5, 6, 7, 8, 9, 10))
    bad = bytearray(good)
    bad[5] ^= 0x01
    framer = rga300ca.make_framer()
    frames = framer.feed(bytes(bad) + good) + framer.flush()
    assert [f.data for f in frames] == [good]
    assert framer.stats.rejected["checksum"] == 1
    assert framer.stats.bytes_dropped["checksum"] == 1  # advanced one byte
    assert framer.stats.bytes_dropped["garbage"] == 23
    assert framer.stats.bytes_in == 48


def test_header_inside_garbage_costs_one_byte() -> None:
    good = dmu_packet((1, 2, 3, 4, 5, 6, 7, 8))
    framer = rga300ca.make_framer({"variant": "dmu-scaled"})
    stream = b"\x00\xff\x10\x20" + good + good
    frames = framer.feed(stream) + framer.flush()
    assert [f.data for f in frames] == [good, good]
    stats = framer.stats
    assert sum(stats.bytes_dropped.values()) + 2 * len(good) == len(stream)


def test_truncated_packet_at_flush_is_counted() -> None:
    good = aa55_packet((1, 2, 3, 4, 5, 6, 7, 8, 9, 10))
    framer = rga300ca.make_framer()
    assert framer.feed(good + good[:10]) == [rga300ca.make_framer().feed(good)[0]]
    assert framer.flush() == []
    assert framer.stats.rejected["truncated"] == 1
    assert framer.stats.bytes_dropped["truncated"] == 10


def test_partial_header_across_chunks() -> None:
    good = aa55_packet((1, 2, 3, 4, 5, 6, 7, 8, 9, 10))
    framer = rga300ca.make_framer()
    assert framer.feed(b"\x13\x37" + good[:1]) == []  # garbage, then a lone 0xAA
    frames = framer.feed(good[1:])
    assert [f.data for f in frames] == [good]


def test_timer_unwraps_counting_down_by_default() -> None:
    timers = [100, 50, 65500, 65000]  # down-counter wrapping through zero
    stream = b"".join(aa55_packet((0, 0, 0, 0, 0, 0, t, 0, 0, 0)) for t in timers)
    samples = decode_all(stream)
    assert [s.timer_raw for s in samples] == timers  # type: ignore[attr-defined]
    assert [s.timer_ticks for s in samples] == [0, 50, 136, 636]  # type: ignore[attr-defined]


def test_timer_unwraps_counting_up_when_configured() -> None:
    timers = [65000, 65500, 50, 100]
    stream = b"".join(aa55_packet((0, 0, 0, 0, 0, 0, t, 0, 0, 0)) for t in timers)
    samples = decode_all(stream, {"timer_direction": "up"})
    assert [s.timer_ticks for s in samples] == [0, 500, 586, 636]  # type: ignore[attr-defined]


def test_replies_in_the_byte_stream() -> None:
    serial = b"\xff" + struct.pack(">I", 0x01020304) + bytes([10])
    packet = aa55_packet((1, 2, 3, 4, 5, 6, 7, 8, 9, 10))
    # VRPN's identify exchange: 'H', serial packet, version up to '$'; then data, then 'Z'
    stream = b"H" + serial + b"\xffRGA300CA v1.2$" + b"C" + packet + b"Z"
    records = decode_all(stream)
    replies = [r for r in records if isinstance(r, DeviceReply)]
    assert [(r.kind, r.text, r.value) for r in replies] == [
        ("ping", "H", None),
        ("serial", str(0x01020304), 0x01020304),
        ("version", "RGA300CA v1.2", None),
        ("scaled-mode", "C", None),
        ("bias-zeroed", "Z", None),
    ]
    assert all(r.device == "rga300ca" for r in replies)
    assert sum(isinstance(r, ImuSample) for r in records) == 1


def test_replies_in_the_dmu_variant_and_version_without_prefix() -> None:
    serial = b"\xff" + struct.pack(">I", 42) + bytes([42])
    packet = dmu_packet((1, 2, 3, 4, 5, 6, 7, 8))
    records = decode_all(packet + serial + b"DMU 2.0$" + packet, {"variant": "dmu-scaled"})
    kinds = [r.kind if isinstance(r, DeviceReply) else "sample" for r in records]
    assert kinds == ["sample", "serial", "version", "sample"]


def test_reply_bytes_after_garbage_are_not_believed() -> None:
    framer = rga300ca.make_framer()
    frames = framer.feed(b"\x01\x02H") + framer.flush()
    assert frames == []
    framer.resync()  # the session flushed the port: the next byte starts a frame
    assert [f.kind for f in framer.feed(b"H")] == ["ping"]


def test_resync_drops_the_buffer() -> None:
    framer = rga300ca.make_framer()
    framer.feed(b"\xaa\x55\x00")
    framer.resync()
    assert framer.stats.bytes_dropped["resync"] == 3
    assert [f.kind for f in framer.feed(b"H")] == ["ping"]


def test_version_reply_waits_for_its_terminator_across_chunks() -> None:
    framer = rga300ca.make_framer()
    assert framer.feed(b"\xffRGA3") == []
    assert [f.kind for f in framer.feed(b"00CA$")] == ["version"]


def test_overlong_text_is_not_a_version() -> None:
    framer = rga300ca.make_framer({"version_max_length": 8})
    frames = framer.feed(b"ABCDEFGHIJKL$") + framer.flush()
    assert frames == []


@settings(max_examples=80, deadline=None)
@given(replies=st.lists(reply_records, min_size=1, max_size=6), data=st.data())
def test_reply_round_trip_and_chunking(replies: list[DeviceReply], data: st.DataObject) -> None:
    stream = b"".join(rga300ca.encode(r) for r in replies)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=6)))
    framer = rga300ca.make_framer()
    decoder = rga300ca.make_decoder()
    frames = []
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        frames += framer.feed(stream[a:b], 5)
    frames += framer.flush()
    got = [r for f in frames for r in decoder.decode(f)]
    assert [(r.kind, r.text, r.value) for r in got] == [  # type: ignore[union-attr]
        (r.kind, r.text, r.value) for r in replies
    ]


@settings(max_examples=100, deadline=None)
@given(
    words=st.tuples(*[st.integers(-32768, 32767)] * 6, *[st.integers(0, 65535)] * 4),
    variant=st.sampled_from(["aa55", "dmu-scaled"]),
    divisor=st.sampled_from([32768, 32767]),
)
def test_encode_of_decode_is_byte_exact(words: tuple[int, ...], variant: str, divisor: int) -> None:
    packet = aa55_packet(words) if variant == "aa55" else dmu_packet(words[:8])
    options = {"variant": variant, "divisor": divisor, "rate_range_dps": 150, "g_range": 4}
    (sample,) = decode_all(packet, options)
    assert isinstance(sample, ImuSample)
    assert rga300ca.encode(sample, options) == packet


def test_encoder_quantises_and_clips() -> None:
    sample = ImuSample(Stamp(0), ImuVariant.SIMULATED, gyro_z=100.0, accel_x=-1e9)
    packet = rga300ca.encode(sample)
    _, _, yaw, ax, *_ = struct.unpack(">hhhhhhHHHH", packet[2:22])
    assert (yaw, ax) == (32767, -32768)  # clipped to the word
    assert packet[:2] == b"\xaa\x55"


def test_encoder_refuses_what_it_cannot_speak() -> None:
    with pytest.raises(TypeError):
        rga300ca.encode(object())  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        rga300ca.encode(DeviceReply(Stamp(0), "rga300ca", "serial"))
    with pytest.raises(ValueError):
        rga300ca.encode(DeviceReply(Stamp(0), "rga300ca", "version", "a$b"))
    with pytest.raises(ValueError):
        rga300ca.encode(DeviceReply(Stamp(0), "rga300ca", "banner", "x"))


def test_options_are_strict() -> None:
    with pytest.raises(ConfigError, match=r"rga300ca\.colour"):
        rga300ca.make_framer({"colour": "red"})
    with pytest.raises(ConfigError, match=r"rga300ca\.divisor"):
        rga300ca.make_decoder({"divisor": 1000})
    with pytest.raises(ConfigError, match=r"rga300ca\.variant"):
        rga300ca.make_decoder({"variant": "angle"})
    with pytest.raises(ConfigError, match=r"rga300ca\.g_range"):
        rga300ca.make_decoder({"g_range": 0})


def test_registered() -> None:
    packet = aa55_packet((1, 2, 3, 4, 5, 6, 7, 8, 9, 10))
    framer = registry.make_framer("rga300ca")
    (frame,) = framer.feed(packet)
    (sample,) = registry.make_decoder("rga300ca").decode(frame)
    assert registry.encode("rga300ca", sample) == packet


def test_commands() -> None:
    assert commands.POLL == b"G"
    assert commands.CONTINUOUS == b"C"
    assert commands.POLLED_MODE == b"P"
    assert commands.PING == b"R"
    assert commands.SCALED_MODE == b"c"
    assert commands.SERIAL_NUMBER == b"S"
    assert commands.VERSION == b"v"
    assert commands.IDENTIFY == b"RSv"
    assert commands.zero_bias(1000) == b"z\x0a"
    assert commands.zero_bias(25500) == b"z\xff"
    with pytest.raises(ValueError):
        commands.zero_bias(50)  # x = 0 would erase the biases on a VG700M
    with pytest.raises(ValueError):
        commands.zero_bias(30000)
    assert commands.REPLY_TO[commands.PING] == "ping"


def test_timer_wraps_from_arrival_times_when_configured() -> None:
    # 1000 ticks of 1 us per packet, but the middle packet comes 2 wraps + 1000 ticks later
    # (e.g. packets lost): the host clock supplies the wraps the 16-bit word cannot show
    tick_ns = 1000
    timers = [60000, 59000, 58000]
    arrivals = [10**9, 10**9 + 1000 * tick_ns, 10**9 + (2 * 65536 + 2000) * tick_ns]
    packets = [aa55_packet((0, 0, 0, 0, 0, 0, t, 0, 0, 0)) for t in timers]

    def ticks(options: dict[str, object]) -> list[int | None]:
        framer, decoder = rga300ca.make_framer(options), rga300ca.make_decoder(options)
        out: list[int | None] = []
        for packet, arrival in zip(packets, arrivals, strict=True):
            (frame,) = framer.feed(packet, arrival)
            (sample,) = decoder.decode(frame)
            assert isinstance(sample, ImuSample)
            out.append(sample.timer_ticks)
        return out

    assert ticks({}) == [0, 1000, 2000]  # default: modulo 2^16 only
    resolved = ticks({"timer_tick_ns": tick_ns, "timer_wraps_from_arrival": True})
    assert resolved == [0, 1000, 2 * 65536 + 2000]


def test_four_character_version_wins_over_a_look_alike_serial_reply() -> None:
    # FF '?' 'H' '-' 'p' '$': the four bytes also sum to '$' (a valid serial checksum)
    (reply,) = decode_all(b"\xff?H-p$")
    assert isinstance(reply, DeviceReply)
    assert (reply.kind, reply.text) == ("version", "?H-p")
    assert not not_version_like(int.from_bytes(b"?H-p", "big"))
    assert not_version_like(123456)


def test_dmu_packet_look_alike_made_of_replies_is_read_as_replies() -> None:
    # found by hypothesis: these 20 bytes of replies also pass the 18-byte packet checksum
    options = {"variant": "dmu-scaled"}
    packet = dmu_packet((0, 0, 0, 0, 0, 0, 1126, 0))
    replies = b"\xff0;-^lm||$" + b"H" + b"\xff;^m||00$"
    assert sum(replies[1:17]) & 0xFF == replies[17]  # the look-alike
    records = decode_all(packet + replies, options)
    kinds = [r.kind if isinstance(r, DeviceReply) else "sample" for r in records]
    assert kinds == ["sample", "version", "ping", "version"]


def test_replies_after_a_quiet_line_are_believed_even_after_garbage() -> None:
    ms = 1_000_000
    framer = rga300ca.make_framer()  # idle_gap_ms = 20 by default
    assert framer.feed(b"\x01\x02", 100 * ms) == []  # garbage: out of sync
    assert framer.feed(b"H", 105 * ms) == []  # 5 ms later: still not believed
    assert [f.kind for f in framer.feed(b"H", 130 * ms)] == ["ping"]  # after 25 ms of quiet
    off = rga300ca.make_framer({"idle_gap_ms": 0})
    off.feed(b"\x01", 100 * ms)
    assert off.feed(b"H", 900 * ms) == []


def test_back_to_back_serial_replies_are_not_read_as_a_packet() -> None:
    # found by hypothesis: serial(0), serial(1), serial(0) also pass the 18-byte checksum
    options = {"variant": "dmu-scaled"}
    packet = dmu_packet((0, 0, 0, 0, 0, 0, 1126, 0))
    serials = b"".join(b"\xff" + struct.pack(">I", v) + bytes([v]) for v in (0, 1, 0))
    assert sum(serials[1:17]) & 0xFF == serials[17]  # the look-alike
    records = decode_all(packet + serials, options)
    kinds = [r.kind if isinstance(r, DeviceReply) else "sample" for r in records]
    assert kinds == ["sample", "serial", "serial", "serial"]


def test_a_packet_that_begins_like_a_version_reply_stays_a_packet() -> None:
    # found by hypothesis: FF 'n' '$' reads as a version reply and the 'C' after it as
    # the scaled-mode reply, but then comes garbage; the 18 bytes check out as a packet
    options = {"variant": "dmu-scaled"}
    packet = bytes.fromhex("ff6e24433a0000000000000000046600 0079".replace(" ", ""))
    assert packet[:4] == b"\xffn$C"
    for stream in (packet, packet + b"C", packet + b"R", packet + packet):
        for cut in range(len(stream) + 1):
            framer = rga300ca.make_framer(options)
            frames = framer.feed(stream[:cut]) + framer.feed(stream[cut:]) + framer.flush()
            assert frames[0].data == packet, (stream, cut)


def test_chance_match_after_garbage_does_not_eat_the_next_packet() -> None:
    # found by hypothesis: after a byte of garbage inside the first packet, an FF in it
    # starts a false 18-byte match (8-bit sum) overlapping the second, intact packet
    options = {"variant": "dmu-scaled"}
    first = bytes.fromhex("ff000080218f8eeb290000ac1205d700ff6b")
    second = bytes.fromhex("ff000080218f8eeb290000ac120303000096")
    framer = rga300ca.make_framer(options)
    frames = framer.feed(first[:1] + b"\x00" + first[1:] + second) + framer.flush()
    assert [f.data for f in frames] == [second]
