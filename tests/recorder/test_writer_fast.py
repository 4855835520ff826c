"""FileWriter's per-message path writes the bytes (and raises the errors) of the plain
implementation it replaced, kept here as the reference."""

from __future__ import annotations

import dataclasses
import io
import json
import random
from collections import Counter
from collections.abc import Mapping
from math import inf, nan
from typing import Any

import pytest
from mcap.well_known import MessageEncoding, SchemaEncoding

from drivers.records import ClockState, GpsFix, PpsEdge, RawChunk, Record, TruthState
from fusion.pose import Pose
from recorder import schemas, topics, views
from recorder.writer import _STATUS_SCHEMA, FileWriter, clock_state_utc, write_item
from tests.recorder import samples, views_reference


class _ReferenceWriter(FileWriter):
    """The write_* methods as they were: channels by topic string, a Counter per
    message, protobuf view objects (the file preamble is FileWriter's own)."""

    def __init__(self, stream: io.BytesIO, **kwargs: Any) -> None:
        super().__init__(stream, **kwargs)
        self.ref_counts: Counter[str] = Counter()
        self.ref_schema_ids: dict[str, int] = {}
        self.ref_channel_ids: dict[str, int] = {}

    def _ref_channel(self, topic: str, schema: schemas.Schema, metadata: Mapping[str, str]) -> int:
        channel_id = self.ref_channel_ids.get(topic)
        if channel_id is None:
            schema_id = self.ref_schema_ids.get(schema.name)
            if schema_id is None:
                schema_id = self._writer.register_schema(schema.name, schema.encoding, schema.data)
                self.ref_schema_ids[schema.name] = schema_id
            encoding = (
                MessageEncoding.JSON
                if schema.encoding == SchemaEncoding.JSONSchema
                else MessageEncoding.Protobuf
            )
            channel_id = self._writer.register_channel(topic, encoding, schema_id, dict(metadata))
            self.ref_channel_ids[topic] = channel_id
        return channel_id

    def _ref_put(self, channel_id: int, topic: str, data: bytes, lt: int, pt: int) -> None:
        sequence = self.ref_counts[topic] + 1
        self.ref_counts[topic] = sequence
        self._writer.add_message(channel_id, lt, data, pt, sequence & 0xFFFFFFFF)

    def _ref_own(self, topic: str, obj: Any, lt: int, pt: int, meta: Mapping[str, str]) -> None:
        channel_id = self.ref_channel_ids.get(topic)
        if channel_id is None:
            channel_id = self._ref_channel(topic, schemas.own_schema(type(obj)), meta)
        self._ref_put(channel_id, topic, schemas.encode_record(obj), lt, pt)

    def _ref_fox(self, topic: str, msg: Any, lt: int, pt: int) -> None:
        channel_id = self.ref_channel_ids.get(topic)
        if channel_id is None:
            channel_id = self._ref_channel(topic, schemas.foxglove_schema(type(msg)), {})
        self._ref_put(channel_id, topic, msg.SerializeToString(), lt, pt)

    def write_raw(self, chunk: RawChunk, log_time_ns: int | None = None) -> None:
        topics.check_port(chunk.port)
        lt = self.to_utc(chunk.arrival_ns) if log_time_ns is None else log_time_ns
        self._ref_own(topics.raw(chunk.port), chunk, lt, lt, {"port": chunk.port})

    def write_record(self, port: str, record: Record, log_time_ns: int | None = None) -> None:
        topics.check_port(port)
        stamp = record.stamp
        lt = self.to_utc(stamp.arrival_ns) if log_time_ns is None else log_time_ns
        pt = stamp.time_ns if stamp.time_ns is not None else lt
        self._ref_own(topics.record(port, type(record)), record, lt, pt, {"port": port})
        if isinstance(record, GpsFix):
            fix_time = record.time_utc_ns if record.time_utc_ns is not None else pt
            loc = views_reference.gps_location(record, fix_time, port)
            if loc is not None:
                self._ref_fox(topics.location(port), loc, lt, pt)

    def write_pps(self, edge: PpsEdge, log_time_ns: int | None = None) -> None:
        lt = self.to_utc(edge.host_ns) if log_time_ns is None else log_time_ns
        self._ref_own(topics.PPS, edge, lt, lt, {})

    def write_clock(self, state: ClockState, log_time_ns: int | None = None) -> None:
        lt = self.to_utc(state.host_ns) if log_time_ns is None else log_time_ns
        self._ref_own(topics.CLOCK, state, lt, clock_state_utc(state, state.host_ns), {})

    def write_pose(self, pose: Pose, log_time_ns: int | None = None) -> None:
        lt = pose.time_ns if log_time_ns is None else log_time_ns
        self._ref_own(topics.POSE, pose, lt, pose.time_ns, {})
        self._ref_fox(topics.POSE_LOCATION, views_reference.pose_location(pose), lt, pose.time_ns)
        self._ref_fox(topics.POSE_LOCAL, views_reference.pose_in_frame(pose), lt, pose.time_ns)
        self._ref_fox(topics.TF, views_reference.frame_transform(pose), lt, pose.time_ns)

    def write_truth(self, truth: TruthState, log_time_ns: int | None = None) -> None:
        lt = truth.time_ns if log_time_ns is None else log_time_ns
        self._ref_own(topics.TRUTH, truth, lt, truth.time_ns, {})
        self._ref_fox(
            topics.TRUTH_LOCATION, views_reference.truth_location(truth), lt, truth.time_ns
        )

    def write_status(self, status: Mapping[str, Any], log_time_ns: int | None = None) -> None:
        lt = 0 if log_time_ns is None else log_time_ns
        data = json.dumps(status, default=str, separators=(",", ":")).encode()
        channel_id = self._ref_channel(topics.STATUS, _STATUS_SCHEMA, {})
        self._ref_put(channel_id, topics.STATUS, data, lt, lt)

    def write_log(self, level: int, name: str, message: str, time_ns: int) -> None:
        msg = views.log_message(level, name, message, time_ns)
        self._ref_fox(topics.LOG, msg, time_ns, time_ns)


def _to_utc(mono_ns: int) -> int:
    if mono_ns < 0:
        raise RuntimeError("before the epoch")  # a failing timebase
    return mono_ns + 1_700_000_000 * 10**9


def _writer(cls: type[FileWriter]) -> tuple[FileWriter, io.BytesIO]:
    stream = io.BytesIO()
    writer = cls(stream, to_utc=_to_utc, chunk_size=4096, file_info={"created_utc_ns": "1"})
    return writer, stream


def _calls(seed: int) -> list[tuple[str, tuple[Any, ...]]]:
    """Every kind of item many times, with bad ones mixed in (bad port, failing
    to_utc, a heading with no yaw)."""
    rng = random.Random(seed)
    calls: list[tuple[str, tuple[Any, ...]]] = []
    t = 1_000_000_000
    for i in range(60):
        t += rng.randrange(1, 50_000_000)
        for item in samples.every_kind(t, seed=seed * 1000 + i):
            calls.append(("item", (item,)))
        r = rng.random()
        if r < 0.1:
            calls.append(("write_raw", (RawChunk("pose", t, b"x"),)))  # reserved port
        elif r < 0.2:
            calls.append(("write_raw", (RawChunk(f"new{i}", -t, b"x"),)))  # to_utc fails
        elif r < 0.3:
            calls.append(("write_record", (f"dev{i}", samples.imu(-t, rng))))  # to_utc fails
        elif r < 0.4:
            calls.append(("write_record", ("a/b", samples.imu(t, rng))))
        elif r < 0.5:
            calls.append(("write_status", ({"i": i, "t": t}, t)))
        elif r < 0.6:
            calls.append(("write_log", (rng.choice([5, 10, 20, 35, 50]), "memsnav", f"m{i}", t)))
        elif r < 0.7:
            calls.append(("write_pose", (samples.pose(t, rng), t + 5)))
        elif r < 0.75:
            calls.append(("flush", ()))
        elif r < 0.8:  # no yaw of an infinite heading: the views after /pose/location fail
            odd = dataclasses.replace(samples.pose(t, rng), heading_rad=rng.choice([inf, nan]))
            calls.append(("write_pose", (odd,)))
    return calls


def _run(writer: FileWriter, calls: list[tuple[str, tuple[Any, ...]]]) -> list[Any]:
    outcomes: list[Any] = []
    for name, args in calls:
        try:
            if name == "item":
                write_item(writer, args[0])
            else:
                getattr(writer, name)(*args)
            outcomes.append(None)
        except Exception as exc:
            outcomes.append((type(exc), str(exc)))
    writer.finish()
    return outcomes


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_same_bytes_errors_and_counts_as_the_reference(seed: int) -> None:
    calls = _calls(seed)
    ours, ours_stream = _writer(FileWriter)
    reference, reference_stream = _writer(_ReferenceWriter)
    ours_outcomes = _run(ours, calls)
    assert ours_outcomes == _run(reference, calls)
    assert any(outcome is not None for outcome in ours_outcomes)  # the bad ones failed
    assert ours_stream.getvalue() == reference_stream.getvalue()
    assert isinstance(reference, _ReferenceWriter)
    assert list(ours.counts.items()) == list(reference.ref_counts.items())  # same order too


def test_a_channel_stays_when_its_first_message_cannot_be_encoded() -> None:
    """Registered, then the encoding fails: the channel is in the file, not in counts."""
    bad = RawChunk("imu", 5, "not bytes")  # type: ignore[arg-type]
    ours, ours_stream = _writer(FileWriter)
    reference, reference_stream = _writer(_ReferenceWriter)
    for writer in (ours, reference):
        with pytest.raises(TypeError):
            writer.write_raw(bad)
        writer.write_raw(RawChunk("gps", 7, b"ok"))
        writer.write_raw(RawChunk("imu", 6, b"ok"))
        writer.finish()
    assert ours_stream.getvalue() == reference_stream.getvalue()
    assert list(ours.counts.items()) == [("/gps/raw", 1), ("/imu/raw", 1)]
