"""The shared framer contract (tests/drivers/contract.py) for both RGA300CA packet variants."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers import registry
from drivers.base import Frame
from drivers.records import DeviceReply, ImuSample, ImuVariant, Stamp
from drivers.rga300ca.framer import Rga300caFramer
from drivers.rga300ca.options import load_options
from tests.drivers.contract import FramerContract, ProtocolCase
from tests.drivers.rga300ca_strategies import reply_records

G = 9.80665
RATE_FS = math.radians(1.5 * 100.0)  # rad/s at the default AR = 100 deg/s
ACCEL_FS = 1.5 * 2.0 * G  # m/s^2 at the default GR = 2 g
ANGLE_FS = math.pi


def _scaled(full_scale: float) -> st.SearchStrategy[float]:
    return st.floats(-0.999 * full_scale, 0.999 * full_scale, allow_nan=False)


def aa55_samples() -> st.SearchStrategy[ImuSample]:
    return st.builds(
        ImuSample,
        stamp=st.just(Stamp(0)),
        variant=st.just(ImuVariant.AA55),
        gyro_z=_scaled(RATE_FS),
        accel_x=_scaled(ACCEL_FS),
        accel_y=_scaled(ACCEL_FS),
        accel_z=_scaled(ACCEL_FS),
        roll=_scaled(ANGLE_FS),
        pitch=_scaled(ANGLE_FS),
        temperature_c=st.floats(-40.0, 85.0),
        timer_raw=st.integers(0, 65535),
        status=st.integers(0, 65535),
        part_number=st.integers(0, 65535),
    )


def dmu_samples() -> st.SearchStrategy[ImuSample]:
    return st.builds(
        ImuSample,
        stamp=st.just(Stamp(0)),
        variant=st.just(ImuVariant.DMU_SCALED),
        gyro_x=_scaled(RATE_FS),
        gyro_y=_scaled(RATE_FS),
        gyro_z=_scaled(RATE_FS),
        accel_x=_scaled(ACCEL_FS),
        accel_y=_scaled(ACCEL_FS),
        accel_z=_scaled(ACCEL_FS),
        temperature_c=st.floats(-40.0, 85.0),
        timer_raw=st.integers(0, 65535),
    )


# half a count of each quantity (divisor 2^15), plus float slack
_TOL = {
    "gyro": RATE_FS / 32768 / 2 * 1.0001,
    "accel": ACCEL_FS / 32768 / 2 * 1.0001,
    "angle": ANGLE_FS / 32768 / 2 * 1.0001,
    "temperature_c": 5 / 4096 * 44.44 / 2 * 1.0001,
}


def _close(a: float | None, b: float | None, tol: float) -> bool:
    if a is None or b is None:
        return a is b
    return abs(a - b) <= tol


def same_sample(got: ImuSample, want: ImuSample) -> bool:
    return (
        got.variant == want.variant
        and all(_close(getattr(got, n), getattr(want, n), _TOL["gyro"]) for n in _GYROS)
        and all(_close(getattr(got, n), getattr(want, n), _TOL["accel"]) for n in _ACCELS)
        and _close(got.roll, want.roll, _TOL["angle"])
        and _close(got.pitch, want.pitch, _TOL["angle"])
        and _close(got.temperature_c, want.temperature_c, _TOL["temperature_c"])
        and got.timer_raw == want.timer_raw
        and got.timer_ticks == 0  # the first packet of a stream
        and got.status == want.status
        and got.part_number == want.part_number
    )


_GYROS = ("gyro_x", "gyro_y", "gyro_z")
_ACCELS = ("accel_x", "accel_y", "accel_z")


class TestRga300caAa55Contract(FramerContract):
    case = ProtocolCase("rga300ca", records=aa55_samples(), same=same_sample)


class TestRga300caDmuScaledContract(FramerContract):
    case = ProtocolCase(
        "rga300ca", records=dmu_samples(), same=same_sample, options={"variant": "dmu-scaled"}
    )


def _ff_replies_back_to_back(records: list[object]) -> bool:
    """In the DMU variant packets and the serial/version replies all start with FF, so a
    run of such replies can be a valid packet too (an ambiguity of the wire format,
    docs/devices/rga300ca.md); a unit answers one S or v at a time."""
    ff = [isinstance(r, DeviceReply) and r.kind in ("serial", "version") for r in records]
    return any(a and b for a, b in itertools.pairwise(ff))


@pytest.mark.parametrize("variant", ["aa55", "dmu-scaled"])
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_packets_and_replies_mixed_any_chunking(variant: str, data: st.DataObject) -> None:
    options = {"variant": variant}
    samples = aa55_samples() if variant == "aa55" else dmu_samples()
    records = data.draw(
        st.lists(st.one_of(samples, reply_records), min_size=1, max_size=8).filter(
            lambda rs: variant == "aa55" or not _ff_replies_back_to_back(rs)  # type: ignore[arg-type]
        )
    )
    stream = b"".join(registry.encode("rga300ca", r, options) for r in records)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=8)))
    framer = registry.make_framer("rga300ca", options)
    frames = []
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        frames += framer.feed(stream[a:b])
    frames += framer.flush()
    assert b"".join(f.data for f in frames) == stream  # nothing lost, nothing invented
    decoder = registry.make_decoder("rga300ca", options)
    got = [r for f in frames for r in decoder.decode(f)]
    assert len(got) == len(records)
    for g, want in zip(got, records, strict=True):
        if isinstance(want, DeviceReply):
            assert isinstance(g, DeviceReply)
            assert (g.kind, g.text, g.value) == (want.kind, want.text, want.value)
        else:
            assert isinstance(g, ImuSample)
            assert same_sample(dataclasses.replace(g, timer_ticks=0), want)


class _ScanEveryChunk(Rga300caFramer):
    """The framer before it buffered a packet's first part without a scan (the oracle)."""

    def feed(self, data: bytes, arrival_ns: int = 0) -> list[Frame]:
        buf = self._take(data, arrival_ns)
        frames: list[Frame] = []
        pos = self._scan(buf, arrival_ns, frames, final=False)
        self._buf = buf[pos:]
        return frames


@pytest.mark.parametrize("variant", ["aa55", "dmu-scaled"])
@settings(max_examples=80, deadline=None)
@given(data=st.data())
def test_framer_state_is_what_scanning_every_chunk_gives(variant: str, data: st.DataObject) -> None:
    """Frames, counters and buffered bytes after every chunk, for packets, replies and
    garbage in any chunking, with and without idle gaps between the chunks."""
    options = load_options({"variant": variant, "idle_gap_ms": data.draw(st.sampled_from([0, 5]))})
    samples = aa55_samples() if variant == "aa55" else dmu_samples()
    pieces = data.draw(
        st.lists(
            st.one_of(
                samples.map(lambda r: registry.encode("rga300ca", r, {"variant": variant})),
                reply_records.map(lambda r: registry.encode("rga300ca", r, {"variant": variant})),
                st.binary(max_size=30),
                st.sampled_from([b"\xaa", b"\xaa\x55", b"\xff", b"\x55"]),
            ),
            max_size=10,
        )
    )
    stream = b"".join(pieces)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=14)))
    fast, oracle = Rga300caFramer(options), _ScanEveryChunk(options)
    arrival = 1_000_000_000
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        arrival += data.draw(st.sampled_from([1, 1_000_000, 10_000_000]))
        assert fast.feed(stream[a:b], arrival) == oracle.feed(stream[a:b], arrival)
        assert (fast._buf, fast._synced) == (oracle._buf, oracle._synced)
        assert fast.stats == oracle.stats
    assert fast.flush() == oracle.flush()
    assert fast.stats == oracle.stats
