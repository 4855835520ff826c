"""An MCAP writer with a cheap per-message path; its files are byte-identical to mcap's.

``mcap.writer.Writer`` builds a ``Message`` dataclass, a ``MessageIndex`` entry
and six ``struct.pack`` calls through a stream object for every message, which
made it the largest cost of a replay (tens of microseconds per message).
This writer keeps the open chunk as a ``bytearray``, packs a message record
with one ``struct.pack`` and keeps the chunk's message index as flat lists;
the rare records (header, schemas, channels, metadata, attachments, chunk,
summary, footer) are still written by mcap's own record classes.  The layout
is exactly mcap's ``Writer`` with its defaults (chunked, all indexes, schemas
and channels repeated in the summary, statistics, summary offsets, summary
CRC, no data-section CRC), which ``tests/recorder/test_mcapwrite.py`` checks
byte for byte.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Mapping
from typing import IO

import lz4.frame  # type: ignore[import-untyped]
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
# opcode, record length, channel id, sequence, log time, publish time (then the payload)
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_HEAD_LENGTH = 2 + 4 + 8 + 8
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel id, entries length
_FOOTER_CRC_HEAD = struct.Struct("<BQQQ")
_OP_MESSAGE, _OP_MESSAGE_INDEX = int(Opcode.MESSAGE), int(Opcode.MESSAGE_INDEX)

COMPRESSORS: dict[str, Callable[[bytearray], bytes]] = {
    "zstd": zstandard.compress,
    "lz4": lz4.frame.compress,
    "": bytes,
}


def _record(record: McapRecord) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()  # type: ignore[no-any-return,no-untyped-call]


class McapWriter:
    """``start()``, ``register_schema/channel``, ``add_message``, ``add_metadata``,
    ``add_attachment``, ``flush()``, ``finish()``: the subset of mcap's ``Writer`` we use.

    ``compression``: ``"zstd"``, ``"lz4"`` or ``""`` (none).
    """

    def __init__(self, stream: IO[bytes], chunk_size: int = 1024 * 1024, compression: str = "zstd"):
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._compress = COMPRESSORS[compression]
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk = bytearray()  # the open chunk's records
        self._index: dict[int, list[int]] = {}  # channel id -> [log time, offset, ...] in chunk
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._message_counts: dict[int, int] = {}  # per channel, of finished chunks
        self._messages = [0]  # messages added, by channel id (ids start at 1)
        self._message_start = 0
        self._message_end = 0
        self._chunk_count = 0
        self._attachment_count = 0
        self._metadata_count = 0

    def start(self, profile: str = "", library: str = "") -> None:
        self._stream.write(MAGIC)
        self._stream.write(_record(Header(profile, library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._chunk += _record(schema)
        self._maybe_finish_chunk()
        return schema.id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: Mapping[str, str]
    ) -> int:
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata),
        )
        self._channels.append(channel)
        self._messages.append(0)
        self._chunk += _record(channel)
        self._maybe_finish_chunk()
        return channel.id

    def add_message(
        self,
        channel_id: int,
        log_time: int,
        data: bytes,
        publish_time: int,
        sequence: int | None = None,
    ) -> None:
        """A message on a registered channel; ``sequence`` defaults to the message's
        number on its channel (1, 2, ... modulo 2**32)."""
        messages = self._messages
        number = messages[channel_id] + 1
        messages[channel_id] = number
        chunk = self._chunk
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = []
        index += (log_time, len(chunk))
        chunk += _MESSAGE_HEAD.pack(
            _OP_MESSAGE,
            _MESSAGE_HEAD_LENGTH + len(data),
            channel_id,
            number & 0xFFFFFFFF if sequence is None else sequence,
            log_time,
            publish_time,
        )
        chunk += data
        if len(chunk) > self._chunk_size:
            self._finish_chunk()

    def message_counts(self) -> dict[int, int]:
        """Messages added per channel id, in the order of the channels' first messages."""
        messages = self._messages
        # a channel's first message is in the first chunk it appears in
        first_seen = {**self._message_counts, **self._index}
        return {channel_id: messages[channel_id] for channel_id in first_seen}

    def written_counts(self) -> dict[int, int]:
        """Messages per channel id in the chunks written to the stream so far."""
        return dict(self._message_counts)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Written at once, ahead of the open chunk (as mcap's Writer does)."""
        offset = self._stream.tell()
        record = _record(Metadata(name=name, metadata=dict(data)))
        self._stream.write(record)
        self._metadata_count += 1
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        offset = self._stream.tell()
        record = _record(
            Attachment(
                create_time=create_time,
                log_time=log_time,
                name=name,
                media_type=media_type,
                data=data,
            )
        )
        self._stream.write(record)
        self._attachment_count += 1
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=len(record),
                create_time=create_time,
                log_time=log_time,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )

    def flush(self) -> None:
        """Close the open chunk (if it has messages) and flush the stream."""
        self._finish_chunk()
        self._stream.flush()

    def _maybe_finish_chunk(self) -> None:
        if len(self._chunk) > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        if not self._index:
            return  # schemas and channels alone stay for the next chunk
        times = [min(entries[0::2]) for entries in self._index.values()]
        ends = [max(entries[0::2]) for entries in self._index.values()]
        start, end = min(times), max(0, *ends)
        if self._chunk_count == 0:
            self._message_start = start
        else:
            self._message_start = min(self._message_start, start)
        self._message_end = max(self._message_end, end)
        self._chunk_count += 1
        data = self._chunk  # compressors and crc32 take the bytearray as it is
        compressed = self._compress(data)
        chunk = Chunk(
            compression=self._compression,
            data=compressed,
            message_start_time=start,
            message_end_time=end,
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        stream = self._stream
        chunk_offset = stream.tell()
        chunk_record = _record(chunk)
        stream.write(chunk_record)
        index_offset = chunk_offset + len(chunk_record)
        indexes = bytearray()
        offsets: dict[int, int] = {}
        counts = self._message_counts
        for channel_id, entries in self._index.items():
            offsets[channel_id] = index_offset + len(indexes)
            body = 8 * len(entries)
            indexes += _INDEX_HEAD.pack(_OP_MESSAGE_INDEX, 2 + 4 + body, channel_id, body)
            indexes += struct.pack(f"<{len(entries)}Q", *entries)
            counts[channel_id] = counts.get(channel_id, 0) + len(entries) // 2
        stream.write(indexes)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_offset,
                chunk_length=len(chunk_record),
                message_index_offsets=offsets,
                message_index_length=len(indexes),
                compression=self._compression,
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )
        self._chunk = bytearray()
        self._index = {}

    def finish(self) -> None:
        """Close the open chunk, write the summary and the footer (the stream stays open)."""
        self._finish_chunk()
        stream = self._stream
        stream.write(_record(DataEnd(0)))
        summary_start = stream.tell()
        summary = bytearray()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records: list[McapRecord]) -> None:
            start = len(summary)
            for record in records:
                summary.extend(_record(record))
            offsets.append(SummaryOffset(opcode, summary_start + start, len(summary) - start))

        statistics = Statistics(
            attachment_count=self._attachment_count,
            channel_count=len(self._channels),
            channel_message_counts=self._message_counts,
            chunk_count=self._chunk_count,
            message_count=sum(self._message_counts.values()),
            metadata_count=self._metadata_count,
            message_start_time=self._message_start,
            message_end_time=self._message_end,
            schema_count=len(self._schemas),
        )
        group(Opcode.SCHEMA, list(self._schemas))
        group(Opcode.CHANNEL, list(self._channels))
        group(Opcode.STATISTICS, [statistics])
        group(Opcode.CHUNK_INDEX, list(self._chunk_indexes))
        group(Opcode.ATTACHMENT_INDEX, list(self._attachment_indexes))
        group(Opcode.METADATA_INDEX, list(self._metadata_indexes))
        summary_offset_start = summary_start + len(summary)
        for offset in offsets:
            summary.extend(_record(offset))
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            _FOOTER_CRC_HEAD.pack(
                Opcode.FOOTER,
                8 + 8 + 4,
                summary_start if summary else 0,
                summary_offset_start,
            ),
            crc,
        )
        stream.write(summary)
        footer = Footer(
            summary_start=summary_start if summary else 0,
            summary_offset_start=summary_offset_start,
            summary_crc=crc,
        )
        stream.write(_record(footer))
        stream.write(MAGIC)
