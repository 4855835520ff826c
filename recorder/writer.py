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
import errno
import functools
import importlib.metadata
import io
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

    @property
    def written_counts(self) -> Counter[str]:
        """Messages per topic in the chunks written to the stream (the open chunk's not)."""
        topics_by_id = self._topics
        return Counter({topics_by_id[c]: n for c, n in self._writer.written_counts().items()})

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
        lt = self.to_utc(time.monotonic_ns()) if log_time_ns is None else log_time_ns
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

# Backoff of the attempts to open a file while the recorder cannot write: doubling from
# the first delay, capped, so a fault that has ended is noticed within RETRY_MAX_S
# (plus one batch interval) however long it lasted.
RETRY_FIRST_S = 0.1
RETRY_MAX_S = 1.0
PRIMARY_PROBE_S = 1.0  # recording on the fallback: how often the main directory is tried
MAX_ERRORS_KEPT = 20  # the newest error messages kept in the stats (error_count counts all)

# the Recorder's queued operations -> the channel of the one message each writes
_OP_TOPICS = {
    "write_pps": topics.PPS,
    "write_clock": topics.CLOCK,
    "write_pose": topics.POSE,
    "write_truth": topics.TRUTH,
    "write_status": topics.STATUS,
    "write_log": topics.LOG,
}
_VIEW_TOPICS = frozenset(
    {topics.POSE_LOCATION, topics.POSE_LOCAL, topics.TF, topics.TRUTH_LOCATION}
)


def _own_channel(topic: str) -> bool:
    """A queued item's own message (a view beside it, like /gps/location, is not)."""
    return topic not in _VIEW_TOPICS and not topic.endswith(f"/{topics.LOCATION}")


def _item_topic(item: tuple[Any, ...]) -> str:
    """The channel of a queued item's own message; "" for metadata and rotations."""
    op = item[0]
    try:
        if op == "write_raw":
            return topics.raw(item[1].port)
        if op == "write_record":
            return topics.record(item[1], type(item[2]))
    except (AttributeError, KeyError, TypeError):
        return "?"  # a malformed item: it would have been rejected
    return _OP_TOPICS.get(op, "")


@dataclass(slots=True)
class RecorderStats:
    """Live counters (read from any thread; written by the recorder thread, except the
    drops at the queue, which the callers of write_* count).

    Every item handed to write_* ends in exactly one of: ``items_written``,
    ``dropped_queue_full``, ``dropped_not_recording``, ``lost_at_write_error``,
    ``rejected``, or the queue (``queue_depth``); ``dropped_by_topic`` splits the three
    drops by the channel of each item's own message (a view beside it not counted).
    """

    state: str = "starting"  # starting, recording, retrying (cannot write), stopped, closed
    directory: str = ""
    current_file: str | None = None
    on_fallback: bool = False
    files: list[str] = field(default_factory=list)
    items_written: int = 0  # write_* calls that reached a file
    messages_by_topic: Counter[str] = field(default_factory=Counter)  # of finished files
    bytes_written: int = 0  # in finished files plus the current file at its last flush
    dropped_queue_full: int = 0  # the writer fell behind while recording
    dropped_not_recording: int = 0  # no file could be written (queue full meanwhile), the
    # recorder disabled, or still queued at the stop
    lost_at_write_error: int = 0  # in the open chunk when a write failed, or in a file
    # deleted under the recorder: not on disk
    dropped_by_topic: Counter[str] = field(default_factory=Counter)
    rejected: int = 0  # items that could not be encoded (a caller's bug), skipped
    queue_high_water: int = 0
    flushes: int = 0
    open_attempts_failed: int = 0  # while retrying (and the main directory's probes)
    resumed: int = 0  # times recording came back by itself after not recording
    not_recording_s: float = 0.0  # total time without a file since the first one opened
    not_recording_since_mono: float | None = None  # set while not recording
    internal_errors: int = 0  # the recorder thread's own failures (restarted)
    last_error: str | None = None
    error_count: int = 0
    errors: list[str] = field(default_factory=list)  # the newest MAX_ERRORS_KEPT
    recovered: list[str] = field(default_factory=list)

    @property
    def recording(self) -> bool:
        return self.state == "recording"

    @property
    def dropped(self) -> int:
        return self.dropped_queue_full + self.dropped_not_recording + self.lost_at_write_error

    def as_dict(self) -> dict[str, Any]:
        since = self.not_recording_since_mono
        for_s = None if since is None else round(time.monotonic() - since, 3)
        return {
            "recording": self.recording,
            "state": self.state,
            "not_recording_for_s": for_s,
            "directory": self.directory,
            "current_file": self.current_file,
            "on_fallback": self.on_fallback,
            "files": list(self.files),
            "items_written": self.items_written,
            "messages_by_topic": dict(sorted(self.messages_by_topic.items())),
            "bytes_written": self.bytes_written,
            "dropped": self.dropped,
            "dropped_queue_full": self.dropped_queue_full,
            "dropped_not_recording": self.dropped_not_recording,
            "lost_at_write_error": self.lost_at_write_error,
            "dropped_by_topic": dict(sorted(self.dropped_by_topic.items())),
            "rejected": self.rejected,
            "queue_high_water": self.queue_high_water,
            "flushes": self.flushes,
            "open_attempts_failed": self.open_attempts_failed,
            "resumed": self.resumed,
            "not_recording_s": round(self.not_recording_s + (for_s or 0.0), 3),
            "internal_errors": self.internal_errors,
            "last_error": self.last_error,
            "error_count": self.error_count,
            "errors": list(self.errors),
            "recovered": list(self.recovered),
        }


_ROTATE = "rotate"
RECOVERY_GRACE_S = 1.0  # at the stop, start-up recovery may finish the file in hand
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


class _WholeWrites(io.FileIO):
    """A file whose writes go straight to the OS, whole or raising (no buffer between):
    what the MCAP writer has written is in the OS, so the messages of its finished
    chunks are on disk and a write error loses exactly those of the open chunk."""

    def write(self, data: Any) -> int:
        view = memoryview(data).cast("B")
        total = len(view)
        while view:
            written = super().write(view)
            if not written:  # a full disk reports itself on the next call: make it
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), self.name)
            view = view[written:]
        return total


def _os_error(exc: OSError) -> str:
    return f"[Errno {exc.errno}] {exc.strerror}" if exc.strerror else str(exc)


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
    """The daemon's recorder: thread, bounded queue, timed flush, rotation, healing.

    When it cannot write (full disk, read-only or vanished directory, I/O error) it
    keeps what is queued (bounded: beyond ``queue_size`` items are dropped and counted),
    tries the fallback directory, retries on a capped backoff and resumes by itself
    once a file can be written; on the fallback it tries the main directory again
    every PRIMARY_PROBE_S.  A SIGHUP (:meth:`rotate`) while not recording retries at
    once.

    ``to_utc`` maps host monotonic ns to UTC ns (default: the realtime-monotonic
    offset at start); it is called by write_* in the caller's thread.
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
        self._queue: queue.Queue[tuple[Any, ...]] = queue.Queue(maxsize=config.queue_size)
        self._file: FileWriter | None = None
        self._file_path: Path | None = None
        self._file_directory = Path(config.directory)
        self._file_opened_mono = 0.0
        self._finished_bytes = 0
        self._sequence = 0
        self._closed = False
        self._drop_lock = threading.Lock()
        self._stopping = threading.Event()
        self._retry_now = threading.Event()
        self._retry_at = 0.0
        self._retry_delay = RETRY_FIRST_S
        self._reopen_reason = "start"
        self._in_hand: tuple[Any, ...] | None = None  # the item being written (a bug's)
        self._recovery_done = False
        self._next_primary_probe = 0.0
        self._reported_drops = 0
        self._next_space_check = 0.0
        self._fallback_to_utc = realtime_offset_to_utc()
        self._recovery: recovery.BackgroundRecovery | None = None
        self._leftover_files: list[Path] = []  # for start-up recovery, once a file is open
        self._session_utc = self._utc(time.monotonic_ns())
        self._thread = threading.Thread(target=self._run, name="memsnav-recorder", daemon=True)
        if config.enabled:
            self._thread.start()
        else:
            self.stats.state = "stopped"

    # -- the write_* API: cheap, never blocks, never raises ---------------------------

    def _put(self, item: tuple[Any, ...]) -> None:
        if self._closed or not self.config.enabled:
            self._drop(item, not_recording=True)
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self._drop(item, not_recording=self._file is None)

    def _drop(self, item: tuple[Any, ...], not_recording: bool) -> None:
        topic = _item_topic(item)
        if not topic:
            return  # metadata, a rotation: no message
        with self._drop_lock:  # the event loop and the recorder's own log lines both drop
            if not_recording:
                self.stats.dropped_not_recording += 1
            else:
                self.stats.dropped_queue_full += 1
            self.stats.dropped_by_topic[topic] += 1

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
        """``time_ns``: UTC ns on the recording's log-time scale (``to_utc`` of a
        monotonic time; see LogHandler)."""
        self._put(("write_log", level, name, message, time_ns))

    def set_metadata(self, name: str, table: Mapping[str, str]) -> None:
        """Add or replace a metadata table (device identity once the device has
        answered, ...): written into the current file now and at the start of every
        later file."""
        self._put(("set_metadata", name, dict(table)))

    def rotate(self) -> None:
        """Finish the current file and start the next one (not recording: retry now)."""
        self._put((_ROTATE,))
        self._retry_now.set()

    def close(self, timeout_s: float = 30.0) -> dict[str, Any]:
        """Drain the queue, finish the file, stop the thread; returns the summary.

        Whatever is still queued at the end (the recorder could not write, or its thread
        did not finish within ``timeout_s``) is counted as dropped, not recording."""
        if not self._closed:
            if self._recovery is not None:  # what it has not finished waits for the next start
                self._recovery.stop()
            self._closed = True
            self._stopping.set()
            if self._thread.is_alive():
                self._thread.join(timeout_s)
            if self._thread.is_alive():
                log.error("recorder: did not stop within %.1f s", timeout_s)
            self._drop_queued()
        self.stats.state = "closed"
        return self.stats.as_dict()

    @property
    def queue_depth(self) -> int:
        return self._queue.qsize()

    # -- the recorder thread ----------------------------------------------------------

    def _run(self) -> None:
        """Supervised: a bug in the loop is counted, reported, and the loop restarted
        (recording must not end over it)."""
        delay = RETRY_FIRST_S
        while True:
            try:
                self._loop()
                return
            except Exception as exc:
                log.exception("recorder thread failed")
                file = self._file
                if file is not None:  # its open chunk is not on disk
                    self._lose(file.counts - file.written_counts)
                self._abandon_file()
                if self._in_hand is not None:  # the item it was writing: skipped, counted
                    self.stats.rejected += 1
                    self._in_hand = None
                self.stats.internal_errors += 1
                self._fault(f"internal: {exc!r}")
                self._not_recording()
                if self._stopping.wait(delay):
                    self._drop_queued()
                    return
                delay = min(RETRY_MAX_S, delay * 2)

    def _loop(self) -> None:
        if self.config.recover_on_start and not self._recovery_done:
            self._recovery_done = True  # once, even if the loop is restarted
            # listed before the first file is opened, so it is never among them
            self._leftover_files = self._leftovers()
        interval = self.config.flush_interval_s
        next_flush = time.monotonic() + interval
        last_try = False
        while True:
            stopping = self._stopping.is_set()  # what close() found queued is queued now
            if stopping and self._file is None and self._queue.empty():
                break  # nothing to write (close() may have counted it already)
            if self._file is None:
                now = time.monotonic()
                if self._retry_now.is_set() or now >= self._retry_at or stopping:
                    if stopping:
                        if last_try:
                            break
                        last_try = True  # one more attempt at the stop, then what is left
                    self._retry_now.clear()
                    self._open_anywhere(self._reopen_reason)
            if self._file is not None:
                if self._leftover_files:  # beside the recording, which must not wait for it
                    self._recovery = recovery.BackgroundRecovery(
                        self._leftover_files, self._recovery_event
                    )
                    self._leftover_files = []
                self._drain()
                if stopping and self._queue.empty():
                    break
            if stopping:
                continue  # drained again (or, not recording, the last attempt)
            now = time.monotonic()
            if now >= next_flush:
                self._tick(now)
                next_flush = now + interval
            if self._file is not None:
                self._retry_now.clear()  # only means something while not recording
                wake = next_flush
            else:
                wake = min(next_flush, self._retry_at)
            self._stopping.wait(max(0.0, min(BATCH_INTERVAL_S, wake - time.monotonic())))
        if self._recovery is not None:  # what it has not finished waits for the next start
            self._recovery.wait(RECOVERY_GRACE_S)  # a small file in hand is done in that
            self._recovery.stop()
        self._report_drops()
        self._drain()  # what came meanwhile, and the reports above
        self._drop_queued()
        self._finish_file()
        self._end_outage()
        self.stats.state = "closed"
        self._report("closed")

    def _drain(self) -> None:
        """Write what is queued while a file is open (after a write error the rest waits
        in the queue for the next file)."""
        get = self._queue.get_nowait
        while self._file is not None:
            try:
                item = get()
            except queue.Empty:
                return
            self._in_hand = item
            self._handle(item)
        self._in_hand = None

    def _drop_queued(self) -> None:
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return
            if item[0] == "recovery":  # an event, not a message: reported, not dropped
                self._recovered(item[1], item[2])
                continue
            self._drop(item, not_recording=True)

    def _handle(self, item: tuple[Any, ...]) -> None:
        assert self._file is not None
        depth = self._queue.qsize() + 1
        self.stats.queue_high_water = max(self.stats.queue_high_water, depth)
        op = item[0]
        if op == _ROTATE:
            self._retry_now.clear()
            self._rotate_now("rotate")
            return
        if op == "recovery":
            self._recovered(item[1], item[2])
            return
        if op == "set_metadata":
            self._metadata[item[1]] = item[2]
            op = "write_metadata"
        try:
            getattr(self._file, op)(*item[1:])
        except OSError as exc:
            self._write_failed(exc)  # the item's message, if added, is counted with it
            return
        except (TypeError, ValueError, AttributeError) as exc:
            # a malformed item (bad port name, wrong type): skip it, keep recording
            self.stats.rejected += 1
            if self.stats.rejected <= 10:
                log.error("recorder: %s rejected: %r", op, exc)
            return
        if op != "write_metadata":
            self.stats.items_written += 1

    def _tick(self, now: float) -> None:
        self._report_drops()
        if self._file is None:
            return
        try:
            self._file.flush(fsync=self.config.fsync)
        except OSError as exc:
            self._write_failed(exc)
            return
        self.stats.flushes += 1
        if self._file_deleted():  # an fstat per flush
            return
        self.stats.bytes_written = self._finished_bytes + self._file.size
        cfg = self.config
        if cfg.rotate_size_mb and self._file.size >= cfg.rotate_size_mb * _MB:
            self._rotate_now("size")
        elif cfg.rotate_duration_s and now - self._file_opened_mono >= cfg.rotate_duration_s:
            self._rotate_now("duration")
        if self._file is not None and now >= self._next_space_check:
            self._next_space_check = now + cfg.free_space_check_s
            # cleanly, before the disk is actually full
            if not self._enough_space(self._file_directory):
                self._rotate_now("low disk space")
        if self.stats.on_fallback and self._file is not None and now >= self._next_primary_probe:
            self._next_primary_probe = now + PRIMARY_PROBE_S
            self._back_to_primary()

    def _rotate_now(self, reason: str) -> None:
        if self._finish_file():  # one that failed left no file: the loop reopens
            self._open_anywhere(reason)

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
        path, file = self._file_path, self._file
        lost = self._lose(file.counts)
        message = f"{path} was deleted while recording: {lost} messages lost"
        self._fault(message, path=str(path))
        self._abandon_file(counted=False)
        self._reopen_reason = "file deleted"
        self._retry_at = 0.0  # at once: the directory is made again
        return True

    def _report_drops(self) -> None:
        """Report queue overflows as they happen."""
        dropped = self.stats.dropped_queue_full + self.stats.dropped_not_recording
        if dropped != self._reported_drops:
            self._reported_drops = dropped
            log.warning("recorder queue full: %d messages dropped so far", dropped)
            self._report(
                "dropped",
                dropped_queue_full=self.stats.dropped_queue_full,
                dropped_not_recording=self.stats.dropped_not_recording,
            )

    def _enough_space(self, directory: Path) -> bool:
        try:
            free = shutil.disk_usage(directory).free
        except OSError:
            return True  # the write itself will tell
        if free >= self.config.min_free_mb * _MB:
            return True
        # the same words however the free space moves while retrying (repeats not retold)
        message = f"{directory}: free space below min_free_mb={self.config.min_free_mb:g}"
        free_mb = round(free / _MB, 1)
        self._fault(message, event="low_disk_space", directory=str(directory), free_mb=free_mb)
        return False

    def _directories(self) -> list[Path]:
        fallback = self.config.fallback_directory
        return [Path(self.config.directory), *([Path(fallback)] if fallback else [])]

    def _open_anywhere(self, reason: str) -> bool:
        """A new file in the main directory, else in the fallback; else not recording
        (retried on the backoff)."""
        for directory in self._directories():
            primary = directory == Path(self.config.directory)
            if not primary and not self.stats.on_fallback and self.stats.state != "retrying":
                log.warning("recorder: switching to fallback directory %s", directory)
                self._report("fallback", directory=str(directory))
            opened = self._create(directory, reason if primary else "fallback")
            if opened is not None:
                self._adopt(*opened, directory, reason if primary else "fallback")
                return True
        self._reopen_reason = reason
        self._not_recording()
        return False

    def _back_to_primary(self) -> None:
        """On the fallback: a file in the main directory as soon as it can be written."""
        primary = Path(self.config.directory)
        opened = self._create(primary, "main directory writable again", quiet=True)
        if opened is None:
            return
        self._finish_file()  # the fallback's file (a failure there is counted by it)
        self._adopt(*opened, primary, "main directory writable again")

    def _create(
        self, directory: Path, reason: str, quiet: bool = False
    ) -> tuple[FileWriter, Path] | None:
        """A started file in ``directory`` (header, metadata, attachments on disk), or
        None (the error counted and, unless ``quiet`` or already said, reported)."""
        path: Path | None = None
        stream: _WholeWrites | None = None
        sequence = self._sequence  # a failed attempt does not use up a number
        try:
            directory.mkdir(parents=True, exist_ok=True)
            enough = self._space_ok(directory) if quiet else self._enough_space(directory)
            if not enough:
                self.stats.open_attempts_failed += 1
                return None
            while True:
                path = directory / file_name(self.config.prefix, self._session_utc, self._sequence)
                self._sequence += 1
                if not path.exists():
                    break
            stream = _WholeWrites(path, "xb")
            writer = FileWriter(
                stream,
                to_utc=self.to_utc,
                metadata=self._metadata,
                attachments=self._attachments,
                chunk_size=self.config.chunk_size_kb * 1024,
                compression=self.config.compression,
                file_info={
                    "file_sequence": str(self._sequence - 1),
                    "session_start_utc_ns": str(self._session_utc),
                    "file_start_utc_ns": str(self.now_utc()),
                    "opened_because": reason,
                    "previous_file": self.stats.files[-1] if self.stats.files else "",
                },
            )
            writer.flush()
            if self.config.fsync:
                _fsync_directory(directory)  # so the new name survives a power cut
        except OSError as exc:
            self.stats.open_attempts_failed += 1
            self._sequence = sequence
            if stream is not None:  # nothing of the session's data in it: not kept
                with contextlib.suppress(OSError):
                    stream.close()
                if path is not None:
                    with contextlib.suppress(OSError):
                        path.unlink()
            if not quiet:
                # the same words for every attempt (no file name): repeats are not retold
                message = f"cannot open a file in {directory}: {_os_error(exc)}"
                self._fault(message, directory=str(directory), errno=exc.errno)
            return None
        return writer, path

    def _space_ok(self, directory: Path) -> bool:
        try:
            return shutil.disk_usage(directory).free >= self.config.min_free_mb * _MB
        except OSError:
            return True

    def _adopt(self, writer: FileWriter, path: Path, directory: Path, reason: str) -> None:
        self._file, self._file_path, self._file_directory = writer, path, directory
        self._file_opened_mono = time.monotonic()
        self._retry_delay = RETRY_FIRST_S
        self._next_space_check = 0.0
        fallback = directory != Path(self.config.directory)
        if fallback and not self.stats.on_fallback:
            self._next_primary_probe = time.monotonic() + PRIMARY_PROBE_S
        self.stats.on_fallback = fallback
        self.stats.files.append(str(path))
        self.stats.current_file = str(path)
        self.stats.directory = str(directory)
        was = self.stats.state
        self.stats.state = "recording"
        log.info("recording to %s", path)
        self._report("file_opened", path=str(path), reason=reason)
        if was == "retrying":
            away = self._end_outage()
            self.stats.resumed += 1
            log.warning("recorder: recording again after %.1f s, to %s", away, path)
            self._report("resumed", path=str(path), not_recording_s=round(away, 3))

    def _end_outage(self) -> float:
        since = self.stats.not_recording_since_mono
        if since is None:
            return 0.0
        away = time.monotonic() - since
        self.stats.not_recording_s += away
        self.stats.not_recording_since_mono = None
        return away

    def _not_recording(self) -> None:
        """No file could be opened: retry on the backoff; what comes meanwhile waits in
        the queue (beyond its size it is dropped, counted as not recording)."""
        if self.stats.state != "retrying":
            self.stats.state = "retrying"
            if self.stats.not_recording_since_mono is None:
                self.stats.not_recording_since_mono = time.monotonic()
            self._retry_delay = RETRY_FIRST_S
            log.error("recorder: not recording; retrying every %g s at most", RETRY_MAX_S)
            self._report("retrying", retry_s=RETRY_MAX_S)
        else:
            self._retry_delay = min(RETRY_MAX_S, self._retry_delay * 2)
        self._retry_at = time.monotonic() + self._retry_delay

    def _fault(self, message: str, event: str = "error", **details: Any) -> None:
        """Count an error; log and report it unless it repeats the last one while not
        recording (a retry every second would flood the log and the status)."""
        self.stats.error_count += 1
        repeated = self.stats.state == "retrying" and message == self.stats.last_error
        self.stats.last_error = message
        if repeated:
            return
        self.stats.errors.append(message)
        del self.stats.errors[:-MAX_ERRORS_KEPT]
        log.error("recorder: %s", message)
        self._report(event, error=message, **details)

    def _finish_file(self) -> bool:
        """Finish the current file; False when that failed (then _write_failed has
        counted what was lost and abandoned it)."""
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
        self._finished_bytes += size
        self.stats.bytes_written = self._finished_bytes
        self.stats.messages_by_topic.update(file.counts)
        self._file = None
        self._file_path = None
        self.stats.current_file = None
        self._report("file_closed", path=str(path), messages=sum(file.counts.values()), bytes=size)
        return True

    def _abandon_file(self, counted: bool = True) -> None:
        """Drop the current file after an error; what was written stays recoverable."""
        if self._file is None:
            return
        if counted:
            self.stats.messages_by_topic.update(self._file.written_counts)
        with contextlib.suppress(OSError, ValueError):
            self._finished_bytes += self._file.size
        with contextlib.suppress(OSError, ValueError):
            self._file.stream.close()
        self._file = None
        self._file_path = None
        self.stats.current_file = None

    def _lose(self, counts: Counter[str]) -> int:
        """Messages counted as written that are not on disk: lost, not written."""
        own = Counter({t: n for t, n in counts.items() if n > 0 and _own_channel(t)})
        lost = sum(own.values())
        with self._drop_lock:
            self.stats.dropped_by_topic.update(own)
        self.stats.lost_at_write_error += lost
        self.stats.items_written -= lost
        return lost

    def _write_failed(self, exc: OSError) -> None:
        path, file = self._file_path, self._file
        assert file is not None
        # the open chunk's messages are not on disk; the finished chunks are
        self._lose(file.counts - file.written_counts)
        self._abandon_file()
        self._fault(f"write to {path} failed: {_os_error(exc)}", path=str(path), errno=exc.errno)
        self._reopen_reason = "after a write error"
        self._retry_at = 0.0  # a new file at once (another directory if need be)

    def _report(self, event: str, **details: Any) -> None:
        status = {
            "component": "recorder",
            "event": event,
            "state": self.stats.state,
            "recording": self.stats.recording,
            "file": self.stats.current_file,
            "items_written": self.stats.items_written,
            "dropped": self.stats.dropped,
            **details,
        }
        # recorded like any other item: in this file, or the next one if none is open
        if not self._closed or self._file is not None:
            try:
                self._queue.put_nowait(("write_status", status, self.now_utc()))
            except queue.Full:
                self._drop(("write_status",), not_recording=self._file is None)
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

    def now_utc(self) -> int:
        """Now on the recording's log-time scale (``to_utc`` of the monotonic clock)."""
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
            # the recording's log time (monotonic now, as every channel), not the
            # record's wall-clock `created`, which steps with the host clock
            self.recorder.write_log(record.levelno, record.name, message, self.recorder.now_utc())
        except Exception:
            self.handleError(record)
