"""A linear, fault-tolerant pass over an MCAP file: finished, truncated or damaged.

``make_reader`` fails at once on a file without its footer (a killed writer);
this walks the records from the start instead, decompresses each chunk on its
own (a chunk whose CRC or compression is bad is skipped and counted), and
stops quietly at the first record that cannot be read (the truncated tail).
Afterwards ``truncated`` / ``error`` say how it ended.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import lz4.frame  # type: ignore[import-untyped]
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x03, 0x04, 0x05


def chunk_records(chunk: Chunk) -> list[Schema | Channel | Message]:
    """The records of one chunk, CRC checked (faster than mcap's breakup_chunk, which
    reads every field through a stream object); raises on any damage."""
    if chunk.compression == "zstd":
        data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unknown chunk compression {chunk.compression!r}")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    records: list[Schema | Channel | Message] = []
    pos, end = 0, len(data)
    while pos < end:
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        pos += _RECORD_HEAD.size
        body_end = pos + length
        if body_end > end:
            raise ValueError("record runs past the end of its chunk")
        if opcode == _OP_MESSAGE:
            channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, pos)
            body = data[pos + _MESSAGE_HEAD.size : body_end]
            records.append(Message(channel_id, log_time, body, publish_time, sequence))
        elif opcode in (_OP_SCHEMA, _OP_CHANNEL):
            stream = ReadDataStream(io.BytesIO(data[pos:body_end]))
            records.append(Schema.read(stream) if opcode == _OP_SCHEMA else Channel.read(stream))
        pos = body_end
    return records


def is_finished(path: str | Path) -> bool:
    """True when the file ends with the closing magic (the writer called finish())."""
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            if f.tell() < 2 * len(MAGIC):
                return False
            f.seek(-len(MAGIC), 2)
            return f.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


@dataclass
class McapScan:
    """Iterate ``messages()`` once; schemas, channels, attachments, metadata fill in as found."""

    stream: IO[bytes]
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    attachments: list[Attachment] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    chunks: int = 0
    skipped_chunks: int = 0
    data_end: bool = False  # the data section was closed (DataEnd seen)
    footer: bool = False
    error: str | None = None  # why the scan stopped early, if it did

    @property
    def truncated(self) -> bool:
        return self.error is not None or not self.footer

    def messages(self) -> Iterator[Message]:
        """Messages in file order, each with its channel registered before it."""
        reader = StreamReader(self.stream, emit_chunks=True, validate_crcs=True)
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    try:
                        inner = chunk_records(record)
                    except Exception:
                        self.skipped_chunks += 1
                        continue
                    self.chunks += 1
                    for r in inner:
                        if isinstance(r, Message):
                            yield r
                        else:
                            self._note(r)
                elif isinstance(record, Message):
                    yield record
                elif isinstance(record, DataEnd):
                    self.data_end = True
                elif isinstance(record, Footer):
                    self.footer = True
                elif not self.data_end:  # the summary repeats schemas and channels
                    self._note(record)
        except Exception as exc:  # truncation shows up as EndOfFile, struct.error, ...
            self.error = f"{type(exc).__name__}: {exc}"

    def _note(self, record: object) -> None:
        if isinstance(record, Header):
            self.header = record
        elif isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
        elif isinstance(record, Attachment):
            self.attachments.append(record)
        elif isinstance(record, Metadata):
            self.metadata.append(record)
