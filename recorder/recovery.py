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
"""

from __future__ import annotations

import dataclasses
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mcap.writer import CompressionType, IndexType, Writer

from recorder.mcapscan import McapScan, is_finished
from recorder.partial import written_when_finished
from recorder.redact import redact_recorded_config

__all__ = ["RecoveryReport", "damaged_name", "is_finished", "recover", "recover_in_place"]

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


def recover(source: str | Path, target: str | Path) -> RecoveryReport:
    """Copy every readable message of ``source`` into a new, finished ``target`` (which
    appears when finished: ``target`` may be ``source`` itself).

    In place (``target`` is ``source``), a copy that is not ``complete`` takes the
    name only after the source has been renamed to ``damaged_name(source)``: the
    source is never lost, only moved aside.
    """
    source, target = Path(source), Path(target)
    in_place = target.exists() and os.path.samefile(source, target)
    with open(source, "rb") as src, written_when_finished(target) as out:
        report = _copy(src, out.file)
        if in_place and not report.complete:
            kept = damaged_name(source)
            os.rename(source, kept)  # then written_when_finished renames the copy to source
            report = dataclasses.replace(report, kept_original=str(kept))
    if not report.complete:
        log.warning("%s: %s", source, report.shortfall())
    return report


def recover_in_place(path: str | Path) -> RecoveryReport:
    """Recover ``path`` into a file beside it that then replaces it atomically; when the
    copy is not complete, the original is kept as ``damaged_name(path)``."""
    return recover(path, path)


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


def _copy(src: IO[bytes], dst: IO[bytes]) -> RecoveryReport:
    scan = McapScan(src)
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
