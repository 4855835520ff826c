"""Writing recordings: one MCAP file (:class:`FileWriter`), or a whole session (:class:`Recorder`).

Time conventions (docs/recording.md): ``log_time`` is the arrival time and
``publish_time`` the measurement time, both UTC ns since the Unix epoch.
Arrival times are host ``CLOCK_MONOTONIC``; ``to_utc`` maps them to UTC.  Raw
chunks and records keep their monotonic ``arrival_ns`` in the payload too, so
a replay sees exactly the arrival times the daemon saw.

:class:`Recorder` is what the daemon uses: the ``write_*`` methods only put
the item on a bounded queue (never block, never raise); a thread of its own
encodes and writes, closes a chunk every ``flush_interval_s`` (the crash-loss
window), rotates files by size and duration, watches free space, and on a
write error stops cleanly or moves to the fallback directory.  Every event is
reported through ``on_status`` (called from the recorder thread), on the
``/status`` channel and through :mod:`logging`.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import functools
import importlib.metadata
import json
import logging
import os
import platform
import queue
import re
import shutil
import socket
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from google.protobuf.message import Message
from mcap.well_known import MessageEncoding, SchemaEncoding

from drivers.records import ClockState, GpsFix, PpsEdge, RawChunk, Record, TruthState
from fusion.pose import Pose
from recorder import recovery, schemas, topics, views
from recorder.config import RecorderConfig
from recorder.mcapwrite import McapWriter
from recorder.partial import written_when_finished

log = logging.getLogger("memsnav.recorder")

StatusCallback = Callable[[dict[str, Any]], None]
ToUtc = Callable[[int], int]

_COMPRESSION = {"zstd": "zstd", "lz4": "lz4", "none": ""}  # config name -> MCAP chunk name
_STATUS_SCHEMA = schemas.Schema(
    "memsnav.Status",
    SchemaEncoding.JSONSchema,
    json.dumps(
        {"type": "object", "title": "memsnav status", "additionalProperties": True}
    ).encode(),
)


@functools.cache  # what is installed: looked up once per process, not twice per file
def software_version() -> str:
    try:
        return importlib.metadata.version("memsnav")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


@functools.cache
def _mcap_version() -> str:
    return importlib.metadata.version("mcap")


def realtime_offset_to_utc() -> ToUtc:
    """Monotonic ns -> UTC ns by the realtime-monotonic offset of now (the default)."""
    offset = time.time_ns() - time.monotonic_ns()
    return lambda mono_ns: mono_ns + offset


def clock_state_utc(state: ClockState, host_ns: int) -> int:
    """UTC of ``host_ns`` by the clock model ``state`` (see ClockState)."""
    elapsed = host_ns - state.epoch_host_ns
    return state.epoch_utc_ns + elapsed + round(elapsed * state.rate_ppb * 1e-9)


def _media_type(name: str) -> str:
    suffix = Path(name).suffix.lower()
    return {
        ".toml": "application/toml",
        ".json": "application/json",
        ".txt": "text/plain",
        ".yaml": "application/yaml",
    }.get(suffix, "application/octet-stream")


class FileWriter:
    """One MCAP file, written synchronously (tools, and the Recorder's thread).

    Metadata records (software version, host, and whatever ``metadata`` holds:
    configuration, device identity, sensor models) and ``attachments`` (the
    config file) are written first, so every file stands on its own.
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        to_utc: ToUtc | None = None,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        attachments: Mapping[str, bytes] | None = None,
        chunk_size: int = 1024 * 1024,
        compression: str = "zstd",
        file_info: Mapping[str, str] | None = None,
    ) -> None:
        self.stream = stream
        self.to_utc = to_utc or realtime_offset_to_utc()
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}  # by topic
        self._topics: dict[int, str] = {}  # by channel id
        # the per-message paths find their channel without building the topic string
        self._raw_channel_ids: dict[str, int] = {}  # by port (checked)
        self._record_channel_ids: dict[tuple[str, type], int] = {}  # by (port, record type)
        # chunked, with message indexes (the TS indexed reader needs them): mcap's layout
        self._writer = McapWriter(stream, chunk_size, _COMPRESSION[compression])
        # numbers the messages of each channel (their sequence) and counts them
        self._add_message = self._writer.add_message
        self._writer.start(profile="", library=f"memsnav {software_version()}")
        now_utc = time.time_ns()
        info = {
            "software": "memsnav",
            "software_version": software_version(),
            "python": platform.python_version(),
            "mcap": _mcap_version(),
            "host": socket.gethostname(),
            "created_utc_ns": str(now_utc),
            **(file_info or {}),
        }
        tables = {
            name: {str(k): str(v) for k, v in t.items()} for name, t in (metadata or {}).items()
        }
        # one "memsnav" record: the caller's keys (vehicle, ...) added to the file facts
        self._writer.add_metadata("memsnav", {**info, **tables.pop("memsnav", {})})
        for name, table in tables.items():
            self._writer.add_metadata(name, table)
        for name, data in (attachments or {}).items():
            self._writer.add_attachment(now_utc, now_utc, name, _media_type(name), data)

    # -- channels --------------------------------------------------------------------

    def _channel(self, topic: str, schema: schemas.Schema, metadata: Mapping[str, str]) -> int:
        channel_id = self._channel_ids.get(topic)
        if channel_id is None:
            schema_id = self._schema_ids.get(schema.name)
            if schema_id is None:
                schema_id = self._writer.register_schema(schema.name, schema.encoding, schema.data)
                self._schema_ids[schema.name] = schema_id
            encoding = (
                MessageEncoding.JSON
                if schema.encoding == SchemaEncoding.JSONSchema
                else MessageEncoding.Protobuf
            )
            channel_id = self._writer.register_channel(topic, encoding, schema_id, dict(metadata))
            self._channel_ids[topic] = channel_id
            self._topics[channel_id] = topic
        return channel_id

    def _own(self, topic: str, obj: Any, log_time_ns: int, publish_time_ns: int) -> None:
        channel_id = self._channel_ids.get(topic)
        if channel_id is None:  # the schema is looked up only for a new channel
            channel_id = self._channel(topic, schemas.own_schema(type(obj)), {})
        self._add_message(channel_id, log_time_ns, schemas.encode_record(obj), publish_time_ns)

    def _view(
        self,
        topic: str,
        message_class: type[Message],
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int,
    ) -> None:
        """A Foxglove message already serialized (see views.*_bytes)."""
        channel_id = self._channel_ids.get(topic)
        if channel_id is None:
            channel_id = self._channel(topic, schemas.foxglove_schema(message_class), {})
        self._add_message(channel_id, log_time_ns, data, publish_time_ns)

    @property
    def counts(self) -> Counter[str]:
        """Messages written per topic (topics in the order of their first message)."""
        topics_by_id = self._topics
        return Counter({topics_by_id[c]: n for c, n in self._writer.message_counts().items()})

    # -- the write_* API (same names as Recorder) ------------------------------------

    def write_raw(
        self, chunk: RawChunk, log_time_ns: int | None = None, payload: bytes | None = None
    ) -> None:
        """``payload``: the chunk's encoding as another file holds it with this schema
        (a replay copies raw chunks through instead of encoding them again)."""
        port = chunk.port
        channel_id = self._raw_channel_ids.get(port)
        if channel_id is None:  # a new port: checked before to_utc, registered after it
            topics.check_port(port)
        lt = self.to_utc(chunk.arrival_ns) if log_time_ns is None else log_time_ns
        if channel_id is None:
            schema = schemas.own_schema(type(chunk))
            channel_id = self._channel(topics.raw(port), schema, {"port": port})
            self._raw_channel_ids[port] = channel_id
        data = schemas.encode_record(chunk) if payload is None else payload
        self._add_message(channel_id, lt, data, lt)

    def write_record(self, port: str, record: Record, log_time_ns: int | None = None) -> None:
        record_type = type(record)
        channel_id = self._record_channel_ids.get((port, record_type))
        if channel_id is None:  # a new port: checked before to_utc, registered after it
            topics.check_port(port)
        stamp = record.stamp
        lt = self.to_utc(stamp.arrival_ns) if log_time_ns is None else log_time_ns
        pt = stamp.time_ns if stamp.time_ns is not None else lt
        if channel_id is None:
            topic = topics.record(port, record_type)
            channel_id = self._channel(topic, schemas.own_schema(record_type), {"port": port})
            self._record_channel_ids[port, record_type] = channel_id
        self._add_message(channel_id, lt, schemas.encode_record(record), pt)
        if isinstance(record, GpsFix):
            fix_time = record.time_utc_ns if record.time_utc_ns is not None else pt
            loc = views.gps_location_bytes(record, fix_time, port)
            if loc is not None:
                self._view(topics.location(port), LocationFix, loc, lt, pt)

    def write_pps(self, edge: PpsEdge, log_time_ns: int | None = None) -> None:
        lt = self.to_utc(edge.host_ns) if log_time_ns is None else log_time_ns
        self._own(topics.PPS, edge, lt, lt)

    def write_clock(self, state: ClockState, log_time_ns: int | None = None) -> None:
        lt = self.to_utc(state.host_ns) if log_time_ns is None else log_time_ns
        self._own(topics.CLOCK, state, lt, clock_state_utc(state, state.host_ns))

    def write_pose(self, pose: Pose, log_time_ns: int | None = None) -> None:
        pt = pose.time_ns
        lt = pt if log_time_ns is None else log_time_ns
        self._own(topics.POSE, pose, lt, pt)
        self._view(topics.POSE_LOCATION, LocationFix, views.pose_location_bytes(pose), lt, pt)
        in_frame, transform = views.pose_frame_bytes(pose)
        self._view(topics.POSE_LOCAL, PoseInFrame, in_frame, lt, pt)
        self._view(topics.TF, FrameTransform, transform, lt, pt)

    def write_truth(self, truth: TruthState, log_time_ns: int | None = None) -> None:
        pt = truth.time_ns
        lt = pt if log_time_ns is None else log_time_ns
        self._own(topics.TRUTH, truth, lt, pt)
        self._view(topics.TRUTH_LOCATION, LocationFix, views.truth_location_bytes(truth), lt, pt)

    def write_status(self, status: Mapping[str, Any], log_time_ns: int | None = None) -> None:
        lt = time.time_ns() if log_time_ns is None else log_time_ns
        data = json.dumps(status, default=str, separators=(",", ":")).encode()
        self._add_message(self._channel(topics.STATUS, _STATUS_SCHEMA, {}), lt, data, lt)

    def write_log(self, level: int, name: str, message: str, time_ns: int) -> None:
        """``level``: a logging level number; ``time_ns``: UTC ns (as LogRecord.created)."""
        msg = views.log_message(level, name, message, time_ns)
        self._view(topics.LOG, Log, msg.SerializeToString(), time_ns, time_ns)

    def write_metadata(self, name: str, table: Mapping[str, str]) -> None:
        """A metadata record now (e.g. device identity learned after the file began)."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in table.items()})

    # -- file ------------------------------------------------------------------------

    def flush(self, fsync: bool = False) -> None:
        """Close the open chunk and hand it to the OS (and to the disk, with fsync)."""
        self._writer.flush()
        if fsync:
            os.fsync(self.stream.fileno())

    def finish(self) -> None:
        """Write the summary, indexes and footer. Does not close the stream."""
        self._writer.finish()
        self.stream.flush()

    @property
    def size(self) -> int:
        return self.stream.tell()


Item = RawChunk | PpsEdge | ClockState | Pose | TruthState | tuple[str, Record]
"""What write_file and write_item take: a ``(port, record)`` pair is a decoded record."""


def write_item(target: FileWriter | Recorder, item: Item) -> None:
    """Hand ``item`` to the matching write_* method of a FileWriter or a Recorder."""
    if isinstance(item, RawChunk):
        target.write_raw(item)
    elif isinstance(item, PpsEdge):
        target.write_pps(item)
    elif isinstance(item, ClockState):
        target.write_clock(item)
    elif isinstance(item, Pose):
        target.write_pose(item)
    elif isinstance(item, TruthState):
        target.write_truth(item)
    else:
        port, record = item
        target.write_record(port, record)


def write_file(
    path: str | os.PathLike[str],
    items: Iterable[Item],
    *,
    to_utc: ToUtc | None = None,
    metadata: Mapping[str, Mapping[str, str]] | None = None,
    attachments: Mapping[str, bytes] | None = None,
    keep_if: Callable[[Counter[str]], bool] | None = None,
) -> Counter[str]:
    """Write one finished MCAP file from ``items`` in the given order (for tools:
    simulate, import).  Returns the message count per topic.

    The file is written as ``path.partial`` and renamed to ``path`` once finished, so a
    run that fails or is interrupted leaves whatever ``path`` held before; so does one
    whose counts ``keep_if`` refuses (an import that found nothing usable)."""
    with written_when_finished(Path(path)) as out:
        w = FileWriter(out.file, to_utc=to_utc, metadata=metadata, attachments=attachments)
        for item in items:
            write_item(w, item)
        w.finish()
        out.keep = keep_if is None or keep_if(w.counts)
    return w.counts


# -- the session recorder -------------------------------------------------------------


@dataclass(slots=True)
class RecorderStats:
    """Live counters (read from any thread; written by the recorder thread, except
    ``dropped_queue_full``, which the callers of write_* increment)."""

    state: str = "starting"  # starting, recording, stopped, closed
    directory: str = ""
    current_file: str | None = None
    files: list[str] = field(default_factory=list)
    items_written: int = 0  # write_* calls that reached a file
    messages_by_topic: Counter[str] = field(default_factory=Counter)  # of finished files
    bytes_written: int = 0  # in finished files plus the current file at its last flush
    dropped_queue_full: int = 0
    dropped_not_recording: int = 0
    lost_at_write_error: int = 0  # written since the last good flush when a write failed,
    # or into a file deleted under the recorder: not on disk
    rejected: int = 0  # items that could not be encoded (a caller's bug), skipped
    queue_high_water: int = 0
    flushes: int = 0
    errors: list[str] = field(default_factory=list)
    recovered: list[str] = field(default_factory=list)

    @property
    def dropped(self) -> int:
        return self.dropped_queue_full + self.dropped_not_recording + self.lost_at_write_error

    def as_dict(self) -> dict[str, Any]:
        return {
            "state": self.state,
            "directory": self.directory,
            "current_file": self.current_file,
            "files": list(self.files),
            "items_written": self.items_written,
            "messages_by_topic": dict(sorted(self.messages_by_topic.items())),
            "bytes_written": self.bytes_written,
            "dropped": self.dropped,
            "dropped_queue_full": self.dropped_queue_full,
            "dropped_not_recording": self.dropped_not_recording,
            "lost_at_write_error": self.lost_at_write_error,
            "rejected": self.rejected,
            "queue_high_water": self.queue_high_water,
            "flushes": self.flushes,
            "errors": list(self.errors),
            "recovered": list(self.recovered),
        }


class _Stop:
    pass


_STOP = _Stop()
_ROTATE = "rotate"
# The writer thread takes what is queued in batches this far apart instead of waking
# for every message: each wake-up is a thread switch and a GIL hand-over that the
# event loop pays for (at 20 Hz IMU rates they were most of the daemon's CPU).
# Small against the flush interval, so the crash-loss window stays as configured.
BATCH_INTERVAL_S = 0.05
_MB = 1024 * 1024


def _fsync_directory(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def file_name(prefix: str, session_utc_ns: int, sequence: int) -> str:
    """``<prefix>-YYYYmmddTHHMMSS.mmmZ-<seq>.mcap``, the time being the session's start:
    the files of a session sort in order even when the clock steps (GPS lock on a host
    without a battery clock).  Each file's own start time is in its metadata."""
    t = dt.datetime.fromtimestamp(session_utc_ns / 1e9, tz=dt.UTC)
    return f"{prefix}-{t:%Y%m%dT%H%M%S}.{t.microsecond // 1000:03d}Z-{sequence:04d}.mcap"


def is_own_file_name(prefix: str, name: str) -> bool:
    """``name`` is one file_name makes with ``prefix`` (start-up recovery touches no
    other file: not another tool's, whatever the prefix, "*" included)."""
    pattern = re.escape(prefix) + r"-\d{8}T\d{6}\.\d{3}Z-\d{4,}\.mcap"
    return re.fullmatch(pattern, name) is not None


class Recorder:
    """The daemon's recorder: thread, bounded queue, timed flush, rotation, failover.

    ``to_utc`` maps host monotonic ns to UTC ns (default: the realtime-monotonic
    offset at start); it is called by write_* in the caller's thread, so the
    mapping in force when a message arrived is the one recorded.
    """

    def __init__(
        self,
        config: RecorderConfig,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        attachments: Mapping[str, bytes] | None = None,
        on_status: StatusCallback | None = None,
        to_utc: ToUtc | None = None,
    ) -> None:
        self.config = config
        self._metadata = dict(metadata or {})
        self._attachments = dict(attachments or {})
        self._on_status = on_status
        self.to_utc = to_utc or realtime_offset_to_utc()
        self.stats = RecorderStats(directory=config.directory)
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=config.queue_size)
        self._file: FileWriter | None = None
        self._file_path: Path | None = None
        self._file_opened_mono = 0.0
        self._finished_bytes = 0
        self._sequence = 0
        self._directory = Path(config.directory)
        self._on_fallback = False
        self._since_flush = 0  # items written since the last good flush (at risk on an error)
        self._closed = False
        self._reported_drops = 0
        self._next_space_check = 0.0
        self._fallback_to_utc = realtime_offset_to_utc()
        self._recovery: recovery.BackgroundRecovery | None = None
        self._session_utc = self._utc(time.monotonic_ns())
        self._thread = threading.Thread(target=self._run, name="memsnav-recorder", daemon=True)
        if config.enabled:
            self._thread.start()
        else:
            self.stats.state = "stopped"

    # -- the write_* API: cheap, never blocks, never raises ---------------------------

    def _put(self, item: tuple[Any, ...]) -> None:
        if self._closed or not self.config.enabled:
            self.stats.dropped_not_recording += 1
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.stats.dropped_queue_full += 1

    def write_raw(self, chunk: RawChunk) -> None:
        self._put(("write_raw", chunk, self._utc(chunk.arrival_ns)))

    def write_record(self, port: str, record: Record) -> None:
        self._put(("write_record", port, record, self._utc(record.stamp.arrival_ns)))

    def write_pps(self, edge: PpsEdge) -> None:
        self._put(("write_pps", edge, self._utc(edge.host_ns)))

    def write_clock(self, state: ClockState) -> None:
        self._put(("write_clock", state, self._utc(state.host_ns)))

    def write_pose(self, pose: Pose, arrival_ns: int | None = None) -> None:
        """``arrival_ns``: monotonic time the pose was computed (default: now)."""
        mono = time.monotonic_ns() if arrival_ns is None else arrival_ns
        self._put(("write_pose", pose, self._utc(mono)))

    def write_truth(self, truth: TruthState) -> None:
        self._put(("write_truth", truth, truth.time_ns))

    def write_status(self, status: Mapping[str, Any]) -> None:
        self._put(("write_status", dict(status), self._utc(time.monotonic_ns())))

    def write_log(self, level: int, name: str, message: str, time_ns: int) -> None:
        self._put(("write_log", level, name, message, time_ns))

    def set_metadata(self, name: str, table: Mapping[str, str]) -> None:
        """Add or replace a metadata table (device identity once the device has
        answered, ...): written into the current file now and at the start of every
        later file."""
        self._put(("set_metadata", name, dict(table)))

    def rotate(self) -> None:
        """Finish the current file and start the next one."""
        self._put((_ROTATE,))

    def close(self, timeout_s: float = 30.0) -> dict[str, Any]:
        """Drain the queue, finish the file, stop the thread; returns the summary."""
        if not self._closed:
            if self._recovery is not None:  # what it has not finished waits for the next start
                self._recovery.stop()
            self._closed = True
            if self._thread.is_alive():
                self._queue.put(_STOP)
                self._thread.join(timeout_s)
        self.stats.state = "closed"
        return self.stats.as_dict()

    @property
    def queue_depth(self) -> int:
        return self._queue.qsize()

    # -- the recorder thread ----------------------------------------------------------

    def _run(self) -> None:
        try:
            self._loop()
        except Exception as exc:  # supervised: a bug must not kill recording silently
            log.exception("recorder thread failed")
            self._closed = True  # later writes are counted as not recorded
            self._abandon_file()
            self.stats.errors.append(f"internal: {exc!r}")
            self.stats.state = "stopped"
            self._report("error", error=f"internal: {exc!r}")

    def _loop(self) -> None:
        # listed before the first file is opened, so it is never among them
        leftovers = self._leftovers() if self.config.recover_on_start else []
        self._open_file()
        if leftovers:  # beside the recording, which must not wait for it
            self._recovery = recovery.BackgroundRecovery(leftovers, self._recovery_event)
        interval = self.config.flush_interval_s
        next_flush = time.monotonic() + interval
        stopping = False
        while not stopping:
            time.sleep(max(0.0, min(BATCH_INTERVAL_S, next_flush - time.monotonic())))
            while True:
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if item is _STOP:
                    stopping = True
                    break
                self._handle(item)
            now = time.monotonic()
            if now >= next_flush and not stopping:
                self._tick(now)
                next_flush = now + interval
        if self._recovery is not None:  # close() may have come before it started
            self._recovery.stop()
            self._late_recovery_events()
        self._report_drops()
        self._finish_file()
        self.stats.state = "closed"
        self._report("closed")

    def _handle(self, item: tuple[Any, ...]) -> None:
        depth = self._queue.qsize() + 1
        self.stats.queue_high_water = max(self.stats.queue_high_water, depth)
        op = item[0]
        if op == "recovery":
            self._recovered(item[1], item[2])
            return
        if op == "set_metadata":
            self._metadata[item[1]] = item[2]
            op = "write_metadata"
        if op == _ROTATE:
            if self._file is not None and self._finish_file():
                self._open_file()
            return
        if self._file is None:
            self.stats.dropped_not_recording += 1
            return
        try:
            getattr(self._file, op)(*item[1:])
        except OSError as exc:
            self._write_failed(exc)
            return
        except (TypeError, ValueError, AttributeError) as exc:
            # a malformed item (bad port name, wrong type): skip it, keep recording
            self.stats.rejected += 1
            if self.stats.rejected <= 10:
                log.error("recorder: %s rejected: %r", op, exc)
            return
        self.stats.items_written += 1
        self._since_flush += 1

    def _tick(self, now: float) -> None:
        self._report_drops()
        if self._file is None:
            return
        try:
            self._file.flush(fsync=self.config.fsync)
        except OSError as exc:
            self._write_failed(exc)
            return
        self._since_flush = 0
        self.stats.flushes += 1
        if self._file_deleted():  # an fstat per flush
            return
        self.stats.bytes_written = self._finished_bytes + self._file.size
        cfg = self.config
        if cfg.rotate_size_mb and self._file.size >= cfg.rotate_size_mb * _MB:
            self._rotate_now("size")
        elif cfg.rotate_duration_s and now - self._file_opened_mono >= cfg.rotate_duration_s:
            self._rotate_now("duration")
        if now >= self._next_space_check:
            self._next_space_check = now + cfg.free_space_check_s
            # cleanly, before the disk is actually full (a finish that fails has failed
            # over already)
            if not self._enough_space(self._directory) and self._finish_file():
                self._failover()

    def _rotate_now(self, reason: str) -> None:
        if self._finish_file():  # one that fails has failed over, with a file open
            self._open_file(reason)

    def _file_deleted(self) -> bool:
        """The recording file (or its directory) deleted under the recorder: its writes go
        on succeeding into an unlinked file that no one will ever read.  Counted as lost,
        reported, and recording goes on in a new file (the directory made again)."""
        assert self._file is not None
        try:
            linked = os.fstat(self._file.stream.fileno()).st_nlink > 0
        except (OSError, ValueError):
            return False  # the next write tells
        if linked:
            return False
        path, lost = self._file_path, sum(self._file.counts.values())
        self._lost(lost)
        message = f"{path} was deleted while recording: {lost} messages lost"
        log.error("recorder: %s", message)
        self.stats.errors.append(message)
        self._abandon_file(counted=False)
        self._report("error", error=message, path=str(path))
        self._open_file("file deleted")
        return True

    def _report_drops(self) -> None:
        """Report queue overflows as they happen (drops while stopped were reported
        by the stop itself and are only counted)."""
        dropped = self.stats.dropped_queue_full
        if dropped != self._reported_drops:
            self._reported_drops = dropped
            log.warning("recorder queue full: %d messages dropped so far", dropped)
            self._report("dropped", dropped_queue_full=dropped)

    def _enough_space(self, directory: Path) -> bool:
        try:
            free = shutil.disk_usage(directory).free
        except OSError:
            return True  # the write itself will tell
        if free >= self.config.min_free_mb * _MB:
            return True
        message = f"free space {free / _MB:.1f} MB below min_free_mb={self.config.min_free_mb:g}"
        log.error("recorder: %s in %s", message, directory)
        self.stats.errors.append(f"{directory}: {message}")
        self._report("low_disk_space", error=message, directory=str(directory))
        return False

    def _open_file(self, reason: str = "start") -> None:
        directory = self._directory
        try:
            directory.mkdir(parents=True, exist_ok=True)
            if not self._enough_space(directory):
                self._failover()
                return
            while True:
                path = directory / file_name(self.config.prefix, self._session_utc, self._sequence)
                self._sequence += 1
                if not path.exists():
                    break
            stream = open(path, "xb")  # noqa: SIM115 (lives until _finish_file)
            if self.config.fsync:
                _fsync_directory(directory)  # so the new name survives a power cut
        except OSError as exc:
            self._open_failed(directory, exc)
            return
        try:
            self._file = FileWriter(
                stream,
                to_utc=self.to_utc,
                metadata=self._metadata,
                attachments=self._attachments,
                chunk_size=self.config.chunk_size_kb * 1024,
                compression=self.config.compression,
                file_info={
                    "file_sequence": str(self._sequence - 1),
                    "session_start_utc_ns": str(self._session_utc),
                    "file_start_utc_ns": str(self._now_utc()),
                    "opened_because": reason,
                    "previous_file": self.stats.files[-1] if self.stats.files else "",
                },
            )
            self._file.flush()
        except OSError as exc:
            self._file = None
            with contextlib.suppress(OSError):
                stream.close()
            self._open_failed(directory, exc)
            return
        self._file_path = path
        self._file_opened_mono = time.monotonic()
        self.stats.files.append(str(path))
        self.stats.current_file = str(path)
        self.stats.directory = str(directory)
        self.stats.state = "recording"
        log.info("recording to %s", path)
        self._report("file_opened", path=str(path), reason=reason)

    def _open_failed(self, directory: Path, exc: OSError) -> None:
        log.error("recorder: cannot open a file in %s: %s", directory, exc)
        self.stats.errors.append(f"{directory}: {exc}")
        self._report("error", error=str(exc), directory=str(directory))
        self._failover()

    def _finish_file(self) -> bool:
        """Finish the current file; False when that failed (then _write_failed has
        abandoned it and failed over)."""
        if self._file is None:
            return True
        file, path = self._file, self._file_path
        try:
            file.finish()
            if self.config.fsync:
                os.fsync(file.stream.fileno())
            size = file.size
            file.stream.close()
        except OSError as exc:
            self._write_failed(exc)
            return False
        self._since_flush = 0
        self._finished_bytes += size
        self.stats.bytes_written = self._finished_bytes
        self.stats.messages_by_topic.update(file.counts)
        self._file = None
        self._file_path = None
        self.stats.current_file = None
        self._report("file_closed", path=str(path), messages=sum(file.counts.values()), bytes=size)
        return True

    def _abandon_file(self, counted: bool = True) -> None:
        """Drop the current file after an error; what was flushed stays recoverable."""
        if self._file is None:
            return
        if counted:
            self.stats.messages_by_topic.update(self._file.counts)
        with contextlib.suppress(OSError, ValueError):
            self._finished_bytes += self._file.size
        with contextlib.suppress(OSError, ValueError):
            self._file.stream.close()  # its buffered tail may fail again; the fd is closed
        self._file = None
        self._file_path = None
        self.stats.current_file = None

    def _lost(self, items: int) -> None:
        """Items counted as written that are not on disk: lost, not written."""
        self.stats.lost_at_write_error += items
        self.stats.items_written -= items
        self._since_flush = 0

    def _write_failed(self, exc: OSError) -> None:
        path = self._file_path
        log.error("recorder: write to %s failed: %s", path, exc)
        self.stats.errors.append(f"{path}: {exc}")
        # what came since the last good flush sat in the open chunk or the stream's
        # buffer: not on disk (an upper bound: part of it may have reached the OS)
        self._lost(self._since_flush)
        self._abandon_file()
        self._report("error", error=str(exc), path=str(path), errno=exc.errno)
        self._failover()

    def _failover(self) -> None:
        fallback = self.config.fallback_directory
        if fallback is not None and not self._on_fallback:
            self._on_fallback = True
            self._directory = Path(fallback)
            log.warning("recorder: switching to fallback directory %s", fallback)
            self._report("fallback", directory=fallback)
            self._open_file("fallback")
            return
        self.stats.state = "stopped"
        log.error("recorder: recording stopped; the daemon keeps running")
        self._report("stopped")

    def _report(self, event: str, **details: Any) -> None:
        status = {
            "component": "recorder",
            "event": event,
            "state": self.stats.state,
            "file": self.stats.current_file,
            "items_written": self.stats.items_written,
            "dropped": self.stats.dropped,
            **details,
        }
        if self._file is not None:
            with contextlib.suppress(OSError):  # the next write or flush reports it
                self._file.write_status(status, self._now_utc())
        if self._on_status is not None:
            try:
                self._on_status(status)
            except Exception:
                log.exception("recorder on_status callback failed")

    def _utc(self, mono_ns: int) -> int:
        """to_utc, which belongs to the caller: if it fails, the host realtime offset
        (recording must not stop over a timebase bug)."""
        try:
            return self.to_utc(mono_ns)
        except Exception:
            return self._fallback_to_utc(mono_ns)

    def _now_utc(self) -> int:
        return self._utc(time.monotonic_ns())

    def _leftovers(self) -> list[Path]:
        """Unfinished files a previous run left (crash, power cut), of this recorder's own
        naming only, for start-up recovery (recovery.BackgroundRecovery)."""
        found = []
        for directory in (self.config.directory, self.config.fallback_directory):
            if directory is None or not Path(directory).is_dir():
                continue
            try:
                entries = sorted(os.scandir(directory), key=lambda e: e.name)
            except OSError as exc:
                self.stats.errors.append(f"{directory}: recovery: {exc}")
                continue
            for entry in entries:
                if not is_own_file_name(self.config.prefix, entry.name):
                    continue
                path = Path(entry.path)
                # not a symlink's target, not a directory: nothing but the file itself
                if entry.is_file(follow_symlinks=False) and not recovery.is_finished(path):
                    found.append(path)
        return found

    def _recovery_event(self, event: str, details: dict[str, Any]) -> None:
        """From the recovery thread: handled in this one, in turn with the writes (that
        thread may wait for room: it is in no one's way)."""
        try:
            self._queue.put(("recovery", event, details), timeout=5.0)
        except queue.Full:  # recording is stuck: the log still has it
            log.warning("recorder: start-up recovery %s not recorded: %s", event, details)

    def _late_recovery_events(self) -> None:
        """The recovery's events queued after the stop (and a write that raced with
        close(): not recorded, counted)."""
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return
            if item is _STOP:
                continue
            if item[0] == "recovery":
                self._recovered(item[1], item[2])
            elif item[0] != _ROTATE:
                self.stats.dropped_not_recording += 1

    def _recovered(self, event: str, details: dict[str, Any]) -> None:
        if event == "recovered":
            self.stats.recovered.append(str(details["path"]))
        else:
            self.stats.errors.append(f"{details.get('path', '')}: {details.get('error')}")
        self._report(event, **details)


class LogHandler(logging.Handler):
    """A logging handler that records log records on ``/log`` (foxglove.Log).

    ``logging.getLogger("memsnav").addHandler(LogHandler(recorder))``; cheap (it only
    enqueues), so it can stay on for INFO.
    """

    def __init__(self, recorder: Recorder, level: int = logging.INFO) -> None:
        super().__init__(level)
        self.recorder = recorder

    def emit(self, record: logging.LogRecord) -> None:
        try:
            message = record.getMessage()
            if record.exc_info:
                message += "\n" + logging.Formatter().formatException(record.exc_info)
            self.recorder.write_log(
                record.levelno, record.name, message, round(record.created * 1e9)
            )
        except Exception:
            self.handleError(record)
