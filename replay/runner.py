"""Replay: a recording through the daemon's pipeline into a new recording.

Raw replay feeds every recorded chunk to :meth:`daemon.pipeline.Pipeline.feed`
with its recorded arrival time and every PPS edge to ``Pipeline.pps``: the
same framers, decoders, timebase and filter as in the vehicle, so a replay of
a daemon's recording with the daemon's config gives back its poses exactly.
Decoded replay (``decoded=True``) hands the recorded records, with their
recorded measurement times, straight to the filter (imported datasets have
nothing else).  The truth channel is copied through.

Deterministic: same input + config -> byte-identical output.  Nothing reads
a clock except the pacer, which only delays; the output's log times come
from the input (arrival -> log time by the offset of the input event being
replayed, so raw chunks keep their recorded log times exactly), the
pipeline's status is sampled on the input's own time, and the file's
creation time is the input's first log time.
"""

from __future__ import annotations

import contextlib
import itertools
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from daemon.config import Config, load_config, parse_config
from daemon.pipeline import NullOutput, Pipeline, PipelineOutput
from drivers.records import (
    ClockState,
    ImuSample,
    PpsEdge,
    RawChunk,
    Record,
    TruthState,
)
from fusion.pose import Pose
from recorder.partial import refuse_writing_over_an_input, written_when_finished
from recorder.writer import FileWriter
from replay import source
from replay.pacer import MAX_SPEED, Clock, Pacer, Speed

CONFIG_METADATA = "config"  # metadata record holding the daemon's config: {"text": TOML}


class ArrivalToLog:
    """Host arrival -> log time, by the offset of the input event being replayed."""

    def __init__(self, offset_ns: int) -> None:
        self.offset_ns = offset_ns

    def __call__(self, host_ns: int) -> int:
        return host_ns + self.offset_ns


class RecordingOutput:
    """A :class:`PipelineOutput` writing everything into one MCAP file."""

    def __init__(self, writer: FileWriter) -> None:
        self.writer = writer
        self.status_log_time_ns = 0  # set by the runner before it asks for a status
        self.poses = 0
        # The input's payload of the chunk being fed, set by the runner: the pipeline
        # hands that very chunk to on_raw first, which copies it instead of encoding it.
        self.raw_payload: bytes | None = None

    def on_raw(self, chunk: RawChunk) -> None:
        payload, self.raw_payload = self.raw_payload, None
        self.writer.write_raw(chunk, payload=payload)

    def on_record(self, port: str, record: Record) -> None:
        self.writer.write_record(port, record)

    def on_pps(self, edge: PpsEdge) -> None:
        self.writer.write_pps(edge)

    def on_clock(self, state: ClockState) -> None:
        self.writer.write_clock(state)

    def on_pose(self, pose: Pose) -> None:
        self.poses += 1
        self.writer.write_pose(pose)

    def on_status(self, status: dict[str, object]) -> None:
        self.writer.write_status(status, log_time_ns=self.status_log_time_ns)


class PoseCollector(NullOutput):
    """A :class:`PipelineOutput` keeping the poses (and, on request, the stamped records)."""

    def __init__(self, keep_records: bool = False) -> None:
        self.poses: list[Pose] = []
        self.records: list[tuple[str, Record]] = []
        self.keep_records = keep_records

    def on_record(self, port: str, record: Record) -> None:
        if self.keep_records:
            self.records.append((port, record))

    def on_pose(self, pose: Pose) -> None:
        self.poses.append(pose)


def recording_config(path: Path, config_path: Path | None = None) -> Config:
    """``config_path`` if given, else the config stored in the recording, else defaults."""
    if config_path is not None:
        return load_config(config_path)
    text = source.metadata(path).get(CONFIG_METADATA, {}).get("text")
    if text:
        return parse_config(text, f"{path} (recorded config)")
    return Config()


def host_time(event: source.Event) -> int:
    """The host monotonic time of an input event (what the daemon's clock read)."""
    item = event.item
    if isinstance(item, RawChunk):
        return item.arrival_ns
    if isinstance(item, PpsEdge):
        return item.host_ns
    if isinstance(item, TruthState):
        return item.time_ns
    return item.stamp.arrival_ns


@dataclass(slots=True)
class ReplaySummary:
    input: str
    output: str | None
    mode: str  # "raw" or "decoded"
    speed: str
    events: int = 0
    raw_chunks: int = 0
    pps_edges: int = 0
    records: int = 0
    truth: int = 0
    imu_samples: int = 0
    poses: int = 0
    late: int = 0
    interrupted: bool = False  # stopped by Ctrl-C: the output holds what came before
    wall_s: float = 0.0
    pipeline: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__slots__}


def replay(
    input_path: Path,
    output_path: Path | None,
    config: Config,
    *,
    speed: Speed = MAX_SPEED,
    clock: Clock | None = None,
    decoded: bool = False,
    outputs: Sequence[PipelineOutput] = (),
) -> ReplaySummary:
    """Run ``input_path`` through a pipeline built from ``config``; record into ``output_path``.

    The output appears when finished (recorder.partial.written_when_finished): a replay
    that fails leaves an earlier file of that name as it was; Ctrl-C ends the replay with
    a finished file of what came before.  Writing over the input itself is refused."""
    if output_path is not None:
        refuse_writing_over_an_input(output_path, [input_path])
    summary = ReplaySummary(
        str(input_path), None if output_path is None else str(output_path),
        "decoded" if decoded else "raw", str(speed),
    )  # fmt: skip
    started = time.perf_counter()
    # raw replay reads only the configured ports' bytes (decoded: every port's records)
    ports = None if decoded else list(config.devices)
    stream = source.events(input_path, decoded=decoded, ports=ports)
    leading: list[source.Event] = []  # truth before the first device event
    for event in stream:
        leading.append(event)
        if not isinstance(event.item, TruthState):
            break
    if not leading:
        summary.wall_s = time.perf_counter() - started
        return summary
    first = leading[0]
    # arrival -> log time of the first device event (truth carries no host time)
    to_log = ArrivalToLog(leading[-1].log_time_ns - host_time(leading[-1]))
    destination = (
        contextlib.nullcontext() if output_path is None else written_when_finished(output_path)
    )
    with destination as out:
        writer = None
        recording: RecordingOutput | None = None
        if out is not None:
            writer = FileWriter(
                out.file,
                to_utc=to_log,
                metadata={
                    "replay": {"input": input_path.name, "mode": summary.mode},
                    CONFIG_METADATA: {"text": config.text, "source": config.source},
                },
                file_info={"created_utc_ns": str(first.log_time_ns)},
            )
            recording = RecordingOutput(writer)
        # the daemon's timebase starts free-running on the host's realtime offset; the
        # recording's first log time gives it back, so even unlocked stamps replay the same
        pipeline = Pipeline(
            config,
            [*([recording] if recording else []), *outputs],
            free_running_offset_ns=to_log.offset_ns,
        )
        events = itertools.chain(leading, stream)
        _run(
            pipeline,
            events,
            summary=summary,
            pacer=Pacer(speed, clock),
            recording=recording,
            to_log=to_log,
        )
        summary.pipeline = pipeline.close()
        if writer is not None and recording is not None:
            last_host = max(
                (s.last_arrival_ns for s in pipeline.ports.values() if s.last_arrival_ns),
                default=host_time(first),
            )
            recording.status_log_time_ns = to_log(last_host)
            pipeline.status(last_host)  # the final status, as the daemon writes on stop
            writer.finish()
    summary.wall_s = time.perf_counter() - started
    return summary


def _run(
    pipeline: Pipeline,
    stream: Iterator[source.Event],
    *,
    summary: ReplaySummary,
    pacer: Pacer,
    recording: RecordingOutput | None,
    to_log: ArrivalToLog,
) -> None:
    period = round(pipeline.config.daemon.status_interval_s * 1e9)
    if recording is None:
        period = 0
    next_status: int | None = None
    wait = None if pacer.speed.factor is None else pacer.wait  # max speed: no call per event
    feed, pps, feed_record = pipeline.feed, pipeline.pps, pipeline.feed_record
    write_truth = None if recording is None else recording.writer.write_truth
    raw_chunks = pps_edges = records = imu_samples = truth = 0
    try:
        for log_time_ns, item, port, payload in stream:  # host time of each kind as host_time()
            if wait is not None:
                wait(log_time_ns)
            if isinstance(item, RawChunk):
                host = item.arrival_ns
                to_log.offset_ns = log_time_ns - host
                raw_chunks += 1
                if recording is not None:
                    recording.raw_payload = payload
                feed(item.port, host, item.data)
            elif isinstance(item, TruthState):
                truth += 1
                if write_truth is not None:
                    write_truth(item, log_time_ns=log_time_ns)
                continue
            elif isinstance(item, PpsEdge):
                host = item.host_ns
                to_log.offset_ns = log_time_ns - host
                pps_edges += 1
                pps(item)
            else:
                assert port is not None
                host = item.stamp.arrival_ns
                to_log.offset_ns = log_time_ns - host
                records += 1
                imu_samples += isinstance(item, ImuSample)
                feed_record(port, item)
            # the daemon's status, on the recording's own clock
            if period:
                if next_status is None:
                    next_status = host + period
                elif host >= next_status:
                    assert recording is not None
                    recording.status_log_time_ns = log_time_ns
                    pipeline.status(host)
                    next_status += period * ((host - next_status) // period + 1)
    except KeyboardInterrupt:  # Ctrl-C on a paced replay: stop here, finish the file
        summary.interrupted = True
    summary.events += raw_chunks + pps_edges + records + truth
    summary.raw_chunks += raw_chunks
    summary.pps_edges += pps_edges
    summary.records += records
    summary.truth += truth
    summary.imu_samples += imu_samples
    summary.late = pacer.late
    if summary.mode == "raw":
        summary.imu_samples = sum(p.records["ImuSample"] for p in pipeline.ports.values())
    summary.poses = pipeline.filter.poses
