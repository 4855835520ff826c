"""Rebuild a truncated or damaged recording into a valid MCAP file.

Every complete message is copied, with its schema, channel, times, sequence
and payload unchanged, together with metadata and attachments; chunks that
fail their CRC are skipped and counted, and so are messages whose channel
record is nowhere to be read (it was in a skipped chunk of an unfinished
file).  The copy ends with a full summary, so indexed readers (the Foxglove
app, ``@mcap/core``) open it.

In place, a copy that is not complete (see ``RecoveryReport.complete``) never
replaces the source alone: the source is kept beside it as ``NAME.damaged``,
for a better reader or a second look.

The daemon's start-up recovery (:class:`BackgroundRecovery`) runs beside the
recording, never before it, with a time limit per file; a file it cannot read at
all (not MCAP, over the limits) is moved aside as ``NAME.damaged`` whole.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, IndexType, Writer

from recorder.mcapscan import (
    DEFAULT_LIMITS,
    McapScan,
    NotMcapError,
    ReadLimits,
    ScanTimeoutError,
    is_finished,
)
from recorder.partial import written_when_finished
from recorder.redact import redact_recorded_config

__all__ = [
    "BackgroundRecovery",
    "RecoveryReport",
    "damaged_name",
    "is_finished",
    "recover",
    "recover_in_place",
]

# start-up recovery: a file of the daemon's own (256 MB by default) takes well under this
STARTUP_LIMITS = dataclasses.replace(DEFAULT_LIMITS, seconds=300.0)

log = logging.getLogger("memsnav.recorder")


@dataclass(frozen=True, slots=True)
class RecoveryReport:
    messages: int
    channels: int
    attachments: int
    metadata: int
    skipped_chunks: int
    was_finished: bool
    stopped_at: str | None  # why reading the source ended early (None: it ended cleanly)
    dropped_messages: int = 0  # read, but their channel record was nowhere to be read
    skipped_records: int = 0  # metadata, attachments, ... that could not be read
    skipped_bytes: int = 0  # passed over after damage, looking for the next chunk
    source_messages: int | None = None  # the count in the source's summary, if it has one
    damage: tuple[str, ...] = ()  # what was skipped, and where (the first 100)
    kept_original: str | None = None  # in place, not complete: where the source was kept

    @property
    def complete(self) -> bool:
        """The copy holds everything readable in the source, as far as can be told:
        nothing was skipped or dropped (a tail cut off by a crash is not damage: those
        bytes never made a whole record), and not fewer messages than the source's
        own statistics count."""
        counted = self.source_messages is None or self.messages >= self.source_messages
        skipped = self.skipped_chunks or self.skipped_records or self.skipped_bytes
        return counted and not skipped and not self.dropped_messages and not self.damage

    def shortfall(self) -> str:
        """What the copy may lack, in words (for the log); "" when it is complete."""
        if self.complete:
            return ""
        counts = [
            (self.skipped_chunks, "bad chunks skipped"),
            (self.skipped_records, "other records skipped"),
            (self.skipped_bytes, "bytes passed over"),
            (self.dropped_messages, "messages dropped (no channel record)"),
        ]
        parts = [f"{n} {what}" for n, what in counts if n]
        if self.source_messages is not None and self.messages < self.source_messages:
            parts.append(f"{self.messages} of the {self.source_messages} messages it counts")
        if self.damage:
            more = f" (and {len(self.damage) - 1} more)" if len(self.damage) > 1 else ""
            parts.append(f"{self.damage[0]}{more}")
        text = "the recovered copy may not hold everything: " + "; ".join(parts)
        if self.kept_original:
            text += f"; the original is kept as {self.kept_original}"
        return text

    def as_dict(self) -> dict[str, object]:
        return {**dataclasses.asdict(self), "damage": list(self.damage), "complete": self.complete}


class RecoveryStoppedError(Exception):
    """``stop`` was set: the copy is abandoned, the source left as it was."""


def recover(
    source: str | Path,
    target: str | Path,
    limits: ReadLimits = DEFAULT_LIMITS,
    stop: threading.Event | None = None,
) -> RecoveryReport:
    """Copy every readable message of ``source`` into a new, finished ``target`` (which
    appears when finished: ``target`` may be ``source`` itself).

    In place (``target`` is ``source``), a copy that is not ``complete`` takes the
    name only after the source has been renamed to ``damaged_name(source)``: the
    source is never lost, only moved aside.  Reading is bounded by ``limits`` (over
    ``limits.seconds``: ScanTimeoutError, and nothing is written); ``stop`` set
    abandons the copy (RecoveryStoppedError).
    """
    source, target = Path(source), Path(target)
    in_place = target.exists() and os.path.samefile(source, target)
    with open(source, "rb") as src, written_when_finished(target) as out:
        report = _copy(src, out.file, limits, stop)
        if in_place and not report.complete:
            kept = damaged_name(source)
            os.rename(source, kept)  # then written_when_finished renames the copy to source
            report = dataclasses.replace(report, kept_original=str(kept))
    if not report.complete:
        log.warning("%s: %s", source, report.shortfall())
    return report


def recover_in_place(
    path: str | Path, limits: ReadLimits = DEFAULT_LIMITS, stop: threading.Event | None = None
) -> RecoveryReport:
    """Recover ``path`` into a file beside it that then replaces it atomically; when the
    copy is not complete, the original is kept as ``damaged_name(path)``."""
    return recover(path, path, limits, stop)


def damaged_name(path: Path) -> Path:
    """``NAME.damaged`` beside ``path``, or ``NAME.damaged.1``, ... if that is taken (an
    earlier original is never overwritten).  Not ``*.mcap``: the recorder's start-up
    recovery does not pick it up again."""
    candidate = path.with_name(path.name + ".damaged")
    number = 0
    while candidate.exists():
        number += 1
        candidate = path.with_name(f"{path.name}.damaged.{number}")
    return candidate


def _copy(
    src: IO[bytes], dst: IO[bytes], limits: ReadLimits, stop: threading.Event | None
) -> RecoveryReport:
    scan = McapScan(src, limits)
    writer = Writer(dst, compression=CompressionType.ZSTD, index_types=IndexType.ALL)
    started = False
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    copied_attachments = copied_metadata = 0

    def start() -> None:
        nonlocal started
        if not started:
            h = scan.header
            writer.start(profile=h.profile if h else "", library=h.library if h else "")
            started = True

    def copy_side_records() -> None:
        nonlocal copied_attachments, copied_metadata
        for a in scan.attachments[copied_attachments:]:
            data = _redacted_attachment(a.name, a.data)  # credentials of older recordings
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, data)
        for m in scan.metadata[copied_metadata:]:
            writer.add_metadata(m.name, _redacted_metadata(m.name, m.metadata))
        copied_attachments, copied_metadata = len(scan.attachments), len(scan.metadata)

    count = dropped = 0
    for message in scan.messages():
        if stop is not None and stop.is_set():
            raise RecoveryStoppedError
        start()
        copy_side_records()
        channel_id = channel_ids.get(message.channel_id)
        if channel_id is None:
            channel = scan.channels.get(message.channel_id)
            if channel is None:  # declared only in a skipped chunk (and no summary has it)
                dropped += 1
                continue
            schema_id = 0
            if channel.schema_id:
                schema_id = schema_ids.get(channel.schema_id, 0)
                schema = scan.schemas.get(channel.schema_id)
                if not schema_id and schema is not None:
                    schema_id = writer.register_schema(schema.name, schema.encoding, schema.data)
                    schema_ids[channel.schema_id] = schema_id
            channel_id = writer.register_channel(
                channel.topic, channel.message_encoding, schema_id, channel.metadata
            )
            channel_ids[message.channel_id] = channel_id
        writer.add_message(
            channel_id,
            log_time=message.log_time,
            data=message.data,
            publish_time=message.publish_time,
            sequence=message.sequence,
        )
        count += 1
    start()
    copy_side_records()
    writer.finish()  # type: ignore[no-untyped-call]
    dst.flush()
    os.fsync(dst.fileno())
    return RecoveryReport(
        messages=count,
        channels=len(channel_ids),
        attachments=copied_attachments,
        metadata=copied_metadata,
        skipped_chunks=scan.skipped_chunks,
        was_finished=scan.footer,
        stopped_at=scan.error,
        dropped_messages=dropped,
        skipped_records=scan.skipped_records,
        skipped_bytes=scan.skipped_bytes,
        source_messages=scan.statistics.message_count if scan.statistics else None,
        damage=tuple(scan.damage),
    )


def _redacted_attachment(name: str, data: bytes) -> bytes:
    if not name.endswith(".toml"):
        return data
    try:
        return redact_recorded_config(data.decode("utf-8")).encode("utf-8")
    except UnicodeDecodeError:
        return data


def _redacted_metadata(name: str, metadata: dict[str, str]) -> dict[str, str]:
    if name != "config" or "text" not in metadata:
        return metadata
    return {**metadata, "text": redact_recorded_config(metadata["text"])}


EventCallback = Callable[[str, dict[str, Any]], None]


class BackgroundRecovery:
    """The daemon's start-up recovery: rebuilds a previous run's unfinished files
    (``paths``, listed before the first new file was opened) in a supervised thread of
    its own while recording goes on.  Each file is bounded by ``limits``; one that is
    no MCAP file, or over the limits, is moved aside whole as ``NAME.damaged`` (so no
    later start tries it again).  ``on_event(event, details)`` gets "recovered" or
    "error" per file, from this thread."""

    def __init__(
        self,
        paths: Sequence[Path],
        on_event: EventCallback,
        limits: ReadLimits = STARTUP_LIMITS,
    ) -> None:
        self.paths = list(paths)
        self._on_event = on_event
        self._limits = limits
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="memsnav-recovery", daemon=True)
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def wait(self, timeout_s: float) -> bool:
        """Let the work in hand finish for up to ``timeout_s``; True when all is done."""
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Abandon the file in hand (it stays as it was, for the next start) and end."""
        self._stop.set()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        try:
            for path in self.paths:
                if self._stop.is_set():
                    return
                self._recover(path)
        except Exception as exc:  # supervised: a bug here must not pass unsaid
            log.exception("start-up recovery failed")
            self._on_event("error", {"error": f"recovery failed: internal: {exc!r}"})

    def _recover(self, path: Path) -> None:
        try:
            report = recover_in_place(path, self._limits, self._stop)
        except RecoveryStoppedError:
            return
        except (NotMcapError, ScanTimeoutError) as exc:  # cannot be read: out of the way
            self._move_aside(path, str(exc))
            return
        except OSError as exc:  # left as it is, and said
            self._on_event("error", {"error": f"recovery failed: {exc}", "path": str(path)})
            return
        log.warning("recovered %s: %d messages", path, report.messages)
        self._on_event("recovered", {"path": str(path), **report.as_dict()})

    def _move_aside(self, path: Path, why: str) -> None:
        kept = damaged_name(path)
        try:
            os.rename(path, kept)
        except OSError as exc:
            why += f"; it could not be moved aside: {exc}"
            self._on_event("error", {"error": f"recovery failed: {why}", "path": str(path)})
            return
        message = f"recovery failed: {why}; moved aside as {kept.name}"
        log.error("%s: %s", path, message)
        self._on_event("error", {"error": message, "path": str(path), "kept_original": str(kept)})
