"""Rebuild a truncated or damaged recording into a valid MCAP file.

Every complete message is copied, with its schema, channel, times, sequence
and payload unchanged, together with metadata and attachments; chunks that
fail their CRC are skipped and counted; the copy ends with a full summary, so
indexed readers (the Foxglove app, ``@mcap/core``) open it.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path

from mcap.writer import CompressionType, IndexType, Writer

from recorder.mcapscan import McapScan, is_finished
from recorder.partial import written_when_finished

__all__ = ["RecoveryReport", "is_finished", "recover", "recover_in_place"]


@dataclass(frozen=True, slots=True)
class RecoveryReport:
    messages: int
    channels: int
    attachments: int
    metadata: int
    skipped_chunks: int
    was_finished: bool
    stopped_at: str | None  # why reading the source ended early (None: it ended cleanly)

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def recover(source: str | Path, target: str | Path) -> RecoveryReport:
    """Copy every readable message of ``source`` into a new, finished ``target`` (which
    appears when finished: ``target`` may be ``source`` itself)."""
    with open(source, "rb") as src, written_when_finished(Path(target)) as out:
        dst = out.file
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
                writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            for m in scan.metadata[copied_metadata:]:
                writer.add_metadata(m.name, m.metadata)
            copied_attachments, copied_metadata = len(scan.attachments), len(scan.metadata)

        count = 0
        for message in scan.messages():
            start()
            copy_side_records()
            channel_id = channel_ids.get(message.channel_id)
            if channel_id is None:
                channel = scan.channels.get(message.channel_id)
                if channel is None:
                    continue  # its channel record was in a skipped chunk
                schema_id = 0
                if channel.schema_id:
                    schema_id = schema_ids.get(channel.schema_id, 0)
                    schema = scan.schemas.get(channel.schema_id)
                    if not schema_id and schema is not None:
                        schema_id = writer.register_schema(
                            schema.name, schema.encoding, schema.data
                        )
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
    )


def recover_in_place(path: str | Path) -> RecoveryReport:
    """Recover ``path`` into a file beside it that then replaces it atomically."""
    return recover(path, path)
