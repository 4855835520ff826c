"""Replaying a recording made by the daemon's pipeline gives back its poses exactly.

The recording is made here as the daemon makes it: simulated device bytes
(through the drivers' encoders, with serial timing and a drifting host clock)
and PPS edges fed into ``daemon.pipeline.Pipeline`` with a recorder output.
"""

from __future__ import annotations

import heapq
import json
from pathlib import Path

import pytest
from google.protobuf import descriptor_pb2
from mcap.reader import make_reader
from mcap.writer import Writer

from daemon.config import parse_config
from daemon.pipeline import NullOutput, Pipeline
from drivers.records import PpsEdge, RawChunk, TruthState
from fusion.pose import Pose
from memsnav.cli import main
from recorder.mcapscan import is_finished
from recorder.reader import read_messages
from recorder.writer import FileWriter
from replay import source
from replay.pacer import ManualClock, parse_speed
from replay.runner import CONFIG_METADATA, RecordingOutput, recording_config, replay
from replay.sim.devices import DEFAULT_PORTS, device_streams
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import build_trajectory, paper_route

PORTS = ("imu", "gps")  # the compass joins when its driver is in

CONFIG = "\n".join(
    [
        "[daemon]",
        'vehicle = "test"',
        "pose_rate_hz = 10.0",
        "[pps]",
        'source = "sim"',
        "[filter]",
        'model_set = "paper-ar"',
    ]
    + [
        f'[devices.{name}]\nprotocol = "{DEFAULT_PORTS[name].protocol}"\n'
        f'port = "/dev/{name}"\nbaud = {DEFAULT_PORTS[name].baud}'
        for name in PORTS
    ]
)


def make_daemon_recording(path: Path, seed: int = 3, duration_s: float = 40.0) -> None:
    """A short simulated drive through the pipeline into an MCAP, as the daemon records."""
    route = paper_route(seed, duration_s=duration_s, static_start_s=10.0, static_end_s=2.0)
    drive = simulate_drive(build_trajectory(route, seed=seed), seed=seed)
    streams = device_streams(drive, {n: DEFAULT_PORTS[n] for n in PORTS})
    config = parse_config(CONFIG, "test.toml")
    first = next(streams.chunks())
    offset = drive.clock.utc_ns(first.arrival_ns) - first.arrival_ns
    with open(path, "wb") as f:
        writer = FileWriter(
            f,
            to_utc=lambda ns: ns + offset,
            metadata={CONFIG_METADATA: {"text": config.text, "source": config.source}},
        )
        pipeline = Pipeline(config, [RecordingOutput(writer)], free_running_offset_ns=offset)
        items: list[tuple[int, int, RawChunk | PpsEdge]] = [
            (c.arrival_ns, 1, c) for c in streams.chunks()
        ] + [(e.host_ns, 0, e) for e in drive.pps]
        truth = iter(drive.truth)
        next_truth = next(truth, None)
        for host, _, item in heapq.merge(*[sorted(items, key=lambda x: (x[0], x[1]))]):
            while next_truth is not None and next_truth.time_ns <= host + offset:
                writer.write_truth(next_truth)
                next_truth = next(truth, None)
            if isinstance(item, RawChunk):
                pipeline.feed(item.port, item.arrival_ns, item.data)
            else:
                pipeline.pps(item)
        pipeline.close()
        writer.finish()


def poses_of(path: Path) -> list[Pose]:
    return [m.record for m in read_messages(path, topics=["/pose"]) if isinstance(m.record, Pose)]


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("daemon") / "drive.mcap"
    make_daemon_recording(path)
    return path


def test_replay_reproduces_the_daemons_poses_exactly(recording: Path, tmp_path: Path) -> None:
    original = poses_of(recording)
    assert len(original) > 200  # ~30 s of filtering at 10 poses/s
    out = tmp_path / "replayed.mcap"
    assert main(["replay", str(recording), "-o", str(out)]) == 0
    replayed = poses_of(out)
    assert replayed == original  # every field of every pose, bit for bit
    # and every decoded record with its stamp (free-running ones before the lock included)
    for kind in ("/imu/imu", "/gps/fix"):
        a = [m.record for m in read_messages(recording, topics=[kind])]
        b = [m.record for m in read_messages(out, topics=[kind])]
        assert a == b and len(a) > 10
    # the truth comes along, and the raw bytes are the same bytes
    truth = [m.record for m in read_messages(out, topics=["/truth"])]
    assert truth and all(isinstance(t, TruthState) for t in truth)
    for port in PORTS:
        a = [(m.log_time_ns, m.record) for m in read_messages(recording, topics=[f"/{port}/raw"])]
        b = [(m.log_time_ns, m.record) for m in read_messages(out, topics=[f"/{port}/raw"])]
        assert a == b and len(a) > 100  # same chunks, same arrival and log times


def test_replay_is_deterministic_at_any_speed(recording: Path, tmp_path: Path) -> None:
    config = recording_config(recording)
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    replay(recording, a, config)
    clock = ManualClock()
    summary = replay(recording, b, config, speed=parse_speed("x2"), clock=clock)
    assert a.read_bytes() == b.read_bytes()  # same input + config -> identical output
    # paced at twice real time on the injected clock: the recording's span, halved
    times = [
        m.log_time_ns
        for m in read_messages(recording, topics=["/imu/raw", "/gps/raw", "/pps", "/truth"])
    ]
    assert clock.now_ns() == pytest.approx((times[-1] - times[0]) / 2, abs=1e6)
    assert summary.events > 1000 and summary.poses > 200


def test_replay_with_another_config_changes_the_poses(recording: Path, tmp_path: Path) -> None:
    other = tmp_path / "gm.toml"
    other.write_text(CONFIG.replace('model_set = "paper-ar"', 'model_set = "paper-gm"'))
    out = tmp_path / "gm.mcap"
    assert main(["replay", str(recording), "-o", str(out), "--config", str(other)]) == 0
    poses = poses_of(out)
    assert poses and {p.model_set for p in poses} == {"paper-gm"}
    assert [p.time_ns for p in poses] == [p.time_ns for p in poses_of(recording)]


def test_replay_decoded_channels(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "decoded.mcap"
    assert main(["replay", str(recording), "-o", str(out), "--decoded"]) == 0
    poses = poses_of(out)
    original = poses_of(recording)
    # the same stamped records reach the same filter: the same poses
    assert poses == original


def test_replay_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bare = tmp_path / "bare.mcap"
    with open(bare, "wb") as f:
        w = FileWriter(f)
        w.write_raw(RawChunk("imu", 1, b"\x00"))
        w.finish()
    assert main(["replay", str(bare), "-o", str(tmp_path / "o.mcap")]) == 2
    assert "no recorded config" in capsys.readouterr().err
    assert main(["replay", str(bare), "-o", str(tmp_path / "o.mcap"), "--speed", "fast"]) == 2


def test_evaluate_from_raw_bytes_equals_from_decoded_channels(
    recording: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The recorded decoded channels are what the pipeline makes of the raw bytes."""
    args = [
        "evaluate",
        str(recording),
        "--intervals",
        "1,10",
        "--models",
        "paper-ar",
        "--json",
        "--quiet",
        "--workers",
        "1",
    ]
    assert main(args) == 0
    decoded = capsys.readouterr().out
    assert main([*args, "--raw"]) == 0
    raw = capsys.readouterr().out
    assert raw == decoded
    rows = json.loads(raw)["results"]
    assert [r["interval_s"] for r in rows] == [1, 10] and all(r["runs"] == 1 for r in rows)


def _with_other_raw_schema(src: Path, dst: Path) -> None:
    """``src`` rewritten with a RawChunk schema that has one more (appended) field."""
    with open(src, "rb") as f_in, open(dst, "wb") as f_out:
        reader = make_reader(f_in)
        writer = Writer(f_out)
        writer.start()
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in channel_ids:
                assert schema is not None
                if schema.id not in schema_ids:
                    data = schema.data
                    if schema.name == "memsnav.RawChunk":
                        files = descriptor_pb2.FileDescriptorSet.FromString(data)
                        for file in files.file:
                            for msg in file.message_type:
                                if msg.name == "RawChunk":
                                    extra = msg.field.add()
                                    extra.name, extra.number = "note", 99
                                    extra.type = extra.TYPE_STRING
                                    extra.label = extra.LABEL_OPTIONAL
                        data = files.SerializeToString()
                    schema_ids[schema.id] = writer.register_schema(
                        schema.name, schema.encoding, data
                    )
                channel_ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schema_ids[schema.id],
                    dict(channel.metadata),
                )  # fmt: skip
            writer.add_message(
                channel_ids[channel.id], message.log_time, message.data, message.publish_time
            )
        for metadata in reader.iter_metadata():
            writer.add_metadata(metadata.name, dict(metadata.metadata))
        writer.finish()


def test_raw_chunks_are_copied_through_only_under_the_same_schema(
    recording: Path, tmp_path: Path
) -> None:
    stored = [m.payload for m in read_messages(recording, topics=[f"/{p}/raw" for p in PORTS])]
    raw = [e for e in source.events(recording, ports=PORTS) if isinstance(e.item, RawChunk)]
    assert len(raw) == len(stored) > 100
    assert [e.payload for e in raw] == stored  # handed on as recorded, to be copied
    # another schema for the same record: nothing is copied, the chunks are encoded anew
    other = tmp_path / "other-schema.mcap"
    _with_other_raw_schema(recording, other)
    raw_other = [e for e in source.events(other, ports=PORTS) if isinstance(e.item, RawChunk)]
    assert [e.item for e in raw_other] == [e.item for e in raw]
    assert all(e.payload is None for e in raw_other)
    out_a, out_b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    config = recording_config(recording)
    replay(recording, out_a, config)
    replay(other, out_b, config)
    topics = [f"/{p}/raw" for p in PORTS] + ["/pose"]
    a = [(m.topic, m.log_time_ns, m.payload) for m in read_messages(out_a, topics=topics)]
    b = [(m.topic, m.log_time_ns, m.payload) for m in read_messages(out_b, topics=topics)]
    assert a == b  # the same bytes either way: the copy is what encoding gives


def test_replay_never_writes_over_its_input(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "drive.mcap"
    copy.write_bytes(recording.read_bytes())
    assert main(["replay", str(copy), "-o", str(tmp_path / "." / "drive.mcap")]) == 2
    assert "is an input" in capsys.readouterr().err
    assert copy.read_bytes() == recording.read_bytes()  # it used to be truncated


class _InterruptAfter(ManualClock):
    """Ctrl-C once the paced replay has slept ``after_ns`` of recording time."""

    def __init__(self, after_ns: int) -> None:
        super().__init__()
        self.after_ns = after_ns

    def sleep_ns(self, duration_ns: int) -> None:
        super().sleep_ns(duration_ns)
        if self.now_ns() > self.after_ns:
            raise KeyboardInterrupt


class _FailingOutput(NullOutput):
    def on_pose(self, pose: Pose) -> None:
        raise RuntimeError("an output bug")


def test_an_interrupted_replay_keeps_what_came_before_and_a_failed_one_the_old_file(
    recording: Path, tmp_path: Path
) -> None:
    config = recording_config(recording)
    out = tmp_path / "out.mcap"
    summary = replay(recording, out, config, speed=parse_speed("realtime"),
                     clock=_InterruptAfter(20 * 10**9))  # fmt: skip
    assert summary.interrupted
    assert is_finished(out)  # a whole file: summary, indexes
    poses = poses_of(out)
    assert 50 < len(poses) < len(poses_of(recording))  # the poses of the first 20 s
    assert poses == poses_of(recording)[: len(poses)]
    before = out.read_bytes()
    with pytest.raises(RuntimeError, match="output bug"):
        replay(recording, out, config, outputs=[_FailingOutput()])
    assert out.read_bytes() == before  # the earlier output stays; no partial file left
    assert [p.name for p in tmp_path.iterdir()] == ["out.mcap"]
