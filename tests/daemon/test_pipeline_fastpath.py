"""The pipeline's per-chunk and per-record path against the one before its speed-up.

``_OldPipeline`` keeps ``feed``, ``_record``, ``_stamp``, ``_predict`` and the flush of
``close`` as they were (isinstance chains, a restamper cache by type, the port's latency
read per frame, a decoder's records always put in a list); both run the same framers,
decoders, smoothers and timebase, so any difference is the fast path's.  Inputs: the
simulator's device bytes, re-chunked, with garbage; a fake filter that rejects, fails
and withholds poses now and then; decoders that give tuples, lists or generators and
fail now and then.
"""

from __future__ import annotations

import dataclasses
import heapq
import random
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from functools import cache
from types import SimpleNamespace

from hypothesis import given, settings
from hypothesis import strategies as st

from daemon.arrival import PeriodicSmoother, first_byte_host_ns, frame_end_offsets
from daemon.config import Config, parse_config
from daemon.pipeline import (
    MAX_GPS_TIME_DISAGREEMENT_NS,
    NullOutput,
    Pipeline,
    PortState,
    _new_stamp,
    _restamper,
)
from drivers.base import Decoder, Frame, Framer
from drivers.records import (
    ClockState,
    CompassReading,
    GpsFix,
    GpsTimeMark,
    ImuSample,
    ImuVariant,
    PpsEdge,
    RawChunk,
    Record,
    Stamp,
    TimeQuality,
)
from fusion.pose import Pose
from replay.sim.config import daemon_config_text
from replay.sim.devices import DeviceStreams, device_streams
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import paper_drive

_OLD_RESTAMPERS: dict[type, Callable[[Record, Stamp], Record]] = {}


class _OldPipeline(Pipeline):
    def feed(self, port: str, arrival_ns: int, data: bytes) -> None:
        state = self.ports[port]
        state.chunks += 1
        state.bytes_in += len(data)
        state.last_arrival_ns = arrival_ns
        chunk = RawChunk(port, arrival_ns, data)
        for out in self.outputs:
            out.on_raw(chunk)
        frames = state.framer.feed(data, arrival_ns)
        if not frames:
            return
        device = state.device
        for frame, after in zip(frames, frame_end_offsets(data, frames), strict=True):
            first_byte = first_byte_host_ns(
                arrival_ns, after, len(frame.data), device.baud, device.latency_ns
            )
            for record in _old_records(state, frame):
                self._record(state, record, first_byte)

    def close(self) -> dict[str, object]:
        if not self.closed:  # the framers flushed as before; the summary is close's own
            self.closed = True
            for state in self.ports.values():
                for frame in state.framer.flush():
                    arrival = state.last_arrival_ns or 0
                    for record in _old_records(state, frame):
                        self._record(state, record, arrival)
        return super().close()

    def _record(self, state: PortState, record: Record, first_byte_ns: int) -> None:
        stamped = self._old_stamp(state, record, first_byte_ns)
        state.records[type(record).__name__] += 1
        state.last_record_ns = record.stamp.arrival_ns
        for out in self.outputs:
            out.on_record(state.name, stamped)
        if isinstance(stamped, ImuSample):
            self.last_imu_host_ns = record.stamp.arrival_ns
            self._predict(stamped)
        elif isinstance(stamped, GpsFix | CompassReading):
            self._update(stamped)

    def _old_stamp(self, state: PortState, record: Record, first_byte_ns: int) -> Record:
        measured_host = first_byte_ns
        smoothing_sigma: float | None = None
        if isinstance(record, GpsTimeMark):
            self.timebase.time_mark(record, first_byte_ns)
        elif state.device.timing == "periodic" and isinstance(record, ImuSample | CompassReading):
            kind = type(record).__name__
            smoother = state.smoothers.get(kind)
            if smoother is None:
                smoother = state.smoothers[kind] = PeriodicSmoother()
            measured_host, smoothing_sigma = smoother.update(first_byte_ns)
        found = self.timebase.to_utc(measured_host)
        if found is None:
            return record
        time_ns, quality, sigma = found
        if (
            isinstance(record, GpsFix)
            and record.time_utc_ns is not None
            and quality >= TimeQuality.NMEA_ONLY
            and abs(record.time_utc_ns - time_ns) < MAX_GPS_TIME_DISAGREEMENT_NS
        ):
            time_ns = record.time_utc_ns
        if smoothing_sigma is not None and sigma is not None:
            sigma = round((sigma**2 + smoothing_sigma**2) ** 0.5)
        stamp = _new_stamp(record.stamp.arrival_ns, time_ns, quality, sigma)
        restamp = _OLD_RESTAMPERS.get(type(record))
        if restamp is None:
            restamp = _OLD_RESTAMPERS[type(record)] = _restamper(type(record))
        return restamp(record, stamp)

    def _predict(self, imu: ImuSample) -> None:
        time_ns = self._usable(imu)
        if time_ns is None or self.navigator is None:
            return
        if self._filter_time_ns is not None and time_ns <= self._filter_time_ns:
            self.filter.skipped_backwards += 1
            return
        try:
            self.navigator.predict(imu)
        except Exception:
            self.filter.errors += 1
            return
        self._filter_time_ns = time_ns
        self.filter.predicts += 1
        period = self._pose_period_ns
        if period and self._next_pose_ns is not None and time_ns < self._next_pose_ns:
            return
        self._pose(time_ns)


def _old_records(state: PortState, frame: Frame) -> list[Record]:
    """What feed and close did with a frame: its records always put in a list, none
    (and a decode error counted) when the decoder failed."""
    try:
        return list(state.decoder.decode(frame))
    except Exception:
        state.decode_errors += 1
        return []


class _FakeNavigator:
    """Takes what the pipeline gives it; rejects, fails and has no pose, now and then."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)
        self.calls: list[tuple[str, object]] = []
        self.poses = 0
        self.declination_deg: float | None = 13.4  # what the status reports of it
        self.declination_error: str | None = None
        self.imu_gaps = self.ahead_of_imu = 0  # counters the status reports

    def predict(self, imu: ImuSample) -> None:
        self.calls.append(("predict", imu))
        if self.rng.random() < 0.01:
            raise RuntimeError("a filter bug")

    def update(self, record: GpsFix | CompassReading) -> bool:
        self.calls.append(("update", record))
        if self.rng.random() < 0.05:
            raise RuntimeError("a filter bug")
        return self.rng.random() < 0.8

    def pose(self) -> Pose | None:
        if self.rng.random() < 0.2:
            return None
        self.poses += 1
        return SimpleNamespace(number=self.poses, gps_age_s=0.5)  # type: ignore[return-value]


@dataclass
class _Collect(NullOutput):
    seen: list[tuple[str, object]] = field(default_factory=list)

    def on_raw(self, chunk: RawChunk) -> None:
        self.seen.append(("raw", chunk))

    def on_record(self, port: str, record: Record) -> None:
        self.seen.append((port, record))

    def on_pps(self, edge: PpsEdge) -> None:
        self.seen.append(("pps", edge))

    def on_clock(self, state: ClockState) -> None:
        self.seen.append(("clock", state))

    def on_pose(self, pose: Pose) -> None:
        self.seen.append(("pose", pose))


@cache
def _streams() -> DeviceStreams:
    return device_streams(simulate_drive(paper_drive(5, duration_s=4.0), seed=5))


def _config(pps: bool, compass_timing: str, pose_rate_hz: float) -> Config:
    streams = _streams()
    text = daemon_config_text(streams, pps_path="/unused" if pps else None)
    text = text.replace("[devices.compass]\n", f'[devices.compass]\ntiming = "{compass_timing}"\n')
    text = text.replace("[daemon]\n", f"[daemon]\npose_rate_hz = {pose_rate_hz}\n")
    return parse_config(text + "\n[mqtt]\nenabled = false\n")


def _inputs(seed: int, pps: bool) -> list[RawChunk | PpsEdge]:
    """The drive's chunks, some cut in two or merged with the next, some with garbage."""
    rng = random.Random(seed)
    chunks: list[RawChunk] = []
    for chunk in _streams().chunks():
        data = chunk.data
        if rng.random() < 0.05:
            at = rng.randrange(len(data) + 1)
            junk = rng.choice([b"\xaa\x55", b"\xff", b"$GP", b"\r\n", rng.randbytes(5)])
            data = data[:at] + junk + data[at:]
        previous = chunks[-1] if chunks else None
        if previous and previous.port == chunk.port and rng.random() < 0.1:
            chunks[-1] = RawChunk(chunk.port, chunk.arrival_ns, previous.data + data)
        elif len(data) > 1 and rng.random() < 0.2:
            at = rng.randrange(1, len(data))
            chunks.append(RawChunk(chunk.port, chunk.arrival_ns - 1000, data[:at]))
            chunks.append(RawChunk(chunk.port, chunk.arrival_ns, data[at:]))
        else:
            chunks.append(dataclasses.replace(chunk, data=data))
    edges = list(_streams().drive.pps) if pps else []
    merged = heapq.merge(
        ((c.arrival_ns, 1, c) for c in chunks),
        ((e.host_ns, 0, e) for e in edges),
        key=lambda t: (t[0], t[1]),
    )
    return [item for _, _, item in merged]


def _run(cls: type[Pipeline], config: Config, inputs: list[RawChunk | PpsEdge], seed: int):  # type: ignore[no-untyped-def]
    out = _Collect()
    navigator = _FakeNavigator(seed)
    pipe = cls(config, [out], navigator=navigator)  # type: ignore[arg-type]
    for item in inputs:
        if isinstance(item, PpsEdge):
            pipe.pps(item)
        else:
            pipe.feed(item.port, item.arrival_ns, item.data)
    summary = pipe.close()
    host = max(item.arrival_ns for item in inputs if isinstance(item, RawChunk))
    return out.seen, navigator.calls, summary, pipe.status_dict(host)


@settings(max_examples=6, deadline=None)
@given(
    seed=st.integers(0, 2**32),
    pps=st.booleans(),
    compass_timing=st.sampled_from(["periodic", "arrival"]),
    pose_rate_hz=st.sampled_from([0.0, 10.0, 333.0]),
)
def test_the_fast_path_gives_what_the_old_path_gives(
    seed: int, pps: bool, compass_timing: str, pose_rate_hz: float
) -> None:
    config = _config(pps, compass_timing, pose_rate_hz)
    inputs = _inputs(seed, pps)
    new = _run(Pipeline, config, inputs, seed)
    old = _run(_OldPipeline, config, inputs, seed)
    assert new[0] == old[0]  # everything the outputs got, in order
    assert new[1] == old[1]  # everything the filter got
    assert repr(new[:2]) == repr(old[:2])  # to the bit (the sign of a zero, a NaN)
    assert new[2:] == old[2:]  # counters


@settings(max_examples=40, deadline=None)
@given(
    steps=st.lists(st.tuples(st.integers(-2, 8), st.sampled_from([-1, 0, 0, 1])), max_size=60),
    pose_rate_hz=st.sampled_from([0.0, 50.0, 100.0]),
    seed=st.integers(0, 2**32),
)
def test_poses_on_the_grid_lines_as_before(
    steps: list[tuple[int, int]], pose_rate_hz: float, seed: int
) -> None:
    """Measurement times on, just before and just after the pose grid's lines."""
    config = _config(False, "periodic", pose_rate_hz)
    runs = []
    for cls in (Pipeline, _OldPipeline):
        out, navigator = _Collect(), _FakeNavigator(seed)
        pipe = cls(config, [out], navigator=navigator)  # type: ignore[arg-type]
        grid_ns = time_ns = 1_700_000_000 * 10**9
        for step, off in steps:
            grid_ns += step * 5_000_000  # half the 10 ms grid, a whole 20 ms grid, ...
            time_ns = grid_ns + off
            quality = TimeQuality.PPS_LOCKED if step != 7 else TimeQuality.FREE_RUNNING
            stamp = Stamp(time_ns, time_ns, quality, 5)
            pipe._predict(ImuSample(stamp, ImuVariant.AA55, gyro_z=0.0))
        runs.append((out.seen, navigator.calls, pipe.status_dict(time_ns)))
    assert runs[0] == runs[1]


class _FlakyDecoder:
    """A port's decoder whose records come as a tuple, a list or a generator, and which
    now and then fails on a frame, before its first record or after some of them."""

    def __init__(self, decoder: Decoder, rng: random.Random) -> None:
        self.decoder, self.rng = decoder, rng

    def decode(self, frame: Frame) -> Iterable[Record]:
        records = list(self.decoder.decode(frame))
        how = self.rng.choice(["tuple", "list", "generator", "fails", "fails midway"])
        if how == "tuple":
            return tuple(records)
        if how == "list":
            return records
        if how == "fails":
            raise ValueError("a decoder bug")
        return _generate(records, fail_after=len(records) // 2 if how == "fails midway" else None)


def _generate(records: list[Record], fail_after: int | None) -> Iterator[Record]:
    for i, record in enumerate(records):
        if i == fail_after:
            raise ValueError("a decoder bug, records already given")
        yield record
    if fail_after is not None:
        raise ValueError("a decoder bug after the last record")


class _FlushesLastFrames:
    """A port's framer whose flush also gives back the last frames it completed."""

    def __init__(self, framer: Framer) -> None:
        self.framer, self.stats = framer, framer.stats
        self.last: deque[Frame] = deque(maxlen=5)

    def feed(self, data: bytes, arrival_ns: int = 0) -> list[Frame]:
        frames = self.framer.feed(data, arrival_ns)
        self.last.extend(frames)
        return frames

    def flush(self) -> list[Frame]:
        return [*self.framer.flush(), *self.last]


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**32), pps=st.booleans())
def test_decoder_failures_drop_the_frame_and_are_counted_as_before(seed: int, pps: bool) -> None:
    config = _config(pps, "periodic", 10.0)
    inputs = _inputs(seed, pps)
    runs = []
    for cls in (Pipeline, _OldPipeline):
        out, navigator = _Collect(), _FakeNavigator(seed)
        pipe = cls(config, [out], navigator=navigator)  # type: ignore[arg-type]
        for i, state in enumerate(pipe.ports.values()):
            state.decoder = _FlakyDecoder(state.decoder, random.Random(seed + i))
            state.framer = _FlushesLastFrames(state.framer)
        for item in inputs:
            if isinstance(item, PpsEdge):
                pipe.pps(item)
            else:
                pipe.feed(item.port, item.arrival_ns, item.data)
        in_feed = {name: state.decode_errors for name, state in pipe.ports.items()}
        runs.append((out.seen, navigator.calls, pipe.close(), in_feed))
    new, old = runs
    assert repr(new) == repr(old)
    assert new[0] == old[0] and new[1] == old[1] and new[2:] == old[2:]
    errors_in_feed = sum(new[3].values())
    errors = sum(p["decode_errors"] for p in new[2]["ports"].values())  # type: ignore[attr-defined]
    assert 0 < errors_in_feed < errors  # failures in feed and in close's flush
