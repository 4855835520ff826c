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
from collections.abc import Callable, Iterator, Mapping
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
    Header,
    Message,
    Metadata,
    Schema,
)

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQI")  # start time, end time, uncompressed size, CRC
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END = 0x06, 0x09, 0x0C, 0x0F
_NOTED: dict[int, type[Header | Schema | Channel | Attachment | Metadata]] = {
    _OP_HEADER: Header,
    _OP_SCHEMA: Schema,
    _OP_CHANNEL: Channel,
    _OP_ATTACHMENT: Attachment,
    _OP_METADATA: Metadata,
}
_RECORD_SIZE_LIMIT = 4 * 2**30  # as mcap's StreamReader: a damaged length must not allocate


def _chunk(body: bytes) -> Chunk:
    start, end, size, crc = _CHUNK_HEAD.unpack_from(body)
    pos = _CHUNK_HEAD.size
    (name_length,) = struct.unpack_from("<I", body, pos)
    pos += 4
    compression = body[pos : pos + name_length].decode()
    pos += name_length
    (data_length,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    if pos + data_length > len(body):
        raise ValueError("chunk data runs past its record")
    return Chunk(
        compression=compression,
        data=body[pos : pos + data_length],
        message_start_time=start,
        message_end_time=end,
        uncompressed_crc=crc,
        uncompressed_size=size,
    )


def chunk_data(chunk: Chunk) -> bytes:
    """The chunk's records, decompressed and CRC checked; raises on any damage."""
    if chunk.compression == "zstd":
        data: bytes = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unknown chunk compression {chunk.compression!r}")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


def chunk_records(
    chunk: Chunk,
    keep: Callable[[Channel], bool] | None = None,
    channels: Mapping[int, Channel] | None = None,
) -> tuple[list[Schema | Channel], list[Message]]:
    """The schemas and channels a chunk declares, and its messages; CRC checked
    (faster than mcap's breakup_chunk, which reads every field through a stream
    object).  Pure: raises on any damage, and registers nothing anywhere.

    ``keep(channel)``: only the messages of channels it accepts (asked once per
    channel and chunk; their payloads are never copied otherwise); a channel is
    the first declaration of its id, in ``channels`` (those seen before) or in the
    chunk itself.  Messages of channels not declared by then are left out.
    """
    known = channels if channels is not None else {}
    data = chunk_data(chunk)
    declared: list[Schema | Channel] = []
    messages: list[Message] = []
    in_chunk: dict[int, Channel] = {}
    decided: dict[int, bool] = {}
    pos, end = 0, len(data)
    head_size, message_head_size = _RECORD_HEAD.size, _MESSAGE_HEAD.size
    unpack_head, unpack_message = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    while pos < end:
        opcode, length = unpack_head(data, pos)
        pos += head_size
        body_end = pos + length
        if body_end > end:
            raise ValueError("record runs past the end of its chunk")
        if opcode == _OP_MESSAGE:
            channel_id, sequence, log_time, publish_time = unpack_message(data, pos)
            if keep is not None:
                ok = decided.get(channel_id)
                if ok is None:
                    ok = _decide(keep, decided, channel_id, known, in_chunk)
                if not ok:
                    pos = body_end
                    continue
            body = data[pos + message_head_size : body_end]
            messages.append(Message(channel_id, log_time, body, publish_time, sequence))
        elif opcode in (_OP_SCHEMA, _OP_CHANNEL):
            stream = ReadDataStream(io.BytesIO(data[pos:body_end]))
            record = Schema.read(stream) if opcode == _OP_SCHEMA else Channel.read(stream)
            declared.append(record)
            if isinstance(record, Channel):
                in_chunk.setdefault(record.id, record)
        pos = body_end
    return declared, messages


def _decide(
    keep: Callable[[Channel], bool],
    decided: dict[int, bool],
    channel_id: int,
    *declared: Mapping[int, Channel],
) -> bool:
    """``keep``'s answer for a channel, in ``decided`` from then on; the first of
    ``declared`` that has the id declares it.  An id not declared yet is refused
    without a note: its declaration may still come."""
    for channels in declared:
        channel = channels.get(channel_id)
        if channel is not None:
            ok = decided[channel_id] = keep(channel)
            return ok
    return False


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


class NotMcapError(ValueError):
    """The file is no MCAP recording at all (not one cut short: that is read as far as it
    goes)."""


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

    def messages(self, keep: Callable[[Channel], bool] | None = None) -> Iterator[Message]:
        """Messages in file order, each with its channel registered before it.

        ``keep(channel)``: only the messages of channels it accepts; the others are
        skipped before their payloads are copied.  It must be a cheap, pure test (it
        runs inside the chunk walk, where an exception counts as a damaged chunk).

        Records are walked here rather than by mcap's StreamReader, which parses
        every message index (a Python call per indexed message): index and summary
        records are skipped, chunk and message headers are unpacked in one call.
        """
        f = self.stream
        decided: dict[int, bool] = {}  # keep's answers, for messages outside chunks
        magic = f.read(len(MAGIC))
        if magic != MAGIC:
            if not MAGIC.startswith(magic):  # a cut-off magic is a recording cut at its start
                name = getattr(f, "name", "the input")
                raise NotMcapError(f"{name}: not an MCAP recording (it starts {magic!r})")
            self.error = "EOFError: file ends inside the magic"
            return
        crc = zlib.crc32(magic)  # of the data section so far, for DataEnd's CRC (if set)
        try:
            while True:
                head = f.read(_RECORD_HEAD.size)
                if len(head) < _RECORD_HEAD.size:
                    raise EOFError("file ends inside a record header")
                opcode, length = _RECORD_HEAD.unpack(head)
                if length > _RECORD_SIZE_LIMIT:
                    raise ValueError(f"record {opcode:#x} claims {length} bytes")
                body = f.read(length)
                if len(body) < length:
                    raise EOFError(f"file ends inside record {opcode:#x}")
                if opcode == _OP_DATA_END:
                    self.data_end = True
                    (expected,) = struct.unpack_from("<I", body)
                    if expected and expected != crc:
                        raise ValueError("data section CRC mismatch")
                    continue
                if not self.data_end:
                    crc = zlib.crc32(body, zlib.crc32(head, crc))
                if opcode == _OP_CHUNK:
                    try:
                        declared, inner = chunk_records(_chunk(body), keep, self.channels)
                    except Exception:
                        self.skipped_chunks += 1
                        continue
                    for record in declared:
                        self._note(record)
                    self.chunks += 1
                    yield from inner
                elif opcode == _OP_MESSAGE:
                    channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(body)
                    if keep is not None:
                        ok = decided.get(channel_id)
                        if ok is None:
                            ok = _decide(keep, decided, channel_id, self.channels)
                        if not ok:
                            continue
                    yield Message(
                        channel_id, log_time, body[_MESSAGE_HEAD.size :], publish_time, sequence
                    )
                elif opcode == _OP_FOOTER:
                    self.footer = True
                    if f.read(len(MAGIC)) != MAGIC:
                        raise EOFError("no closing magic after the footer")
                    return
                elif opcode in _NOTED and not self.data_end:  # the summary repeats them
                    self._note(_NOTED[opcode].read(ReadDataStream(io.BytesIO(body))))
        except Exception as exc:  # truncation: EOFError, struct.error, ...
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
