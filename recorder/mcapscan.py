"""A fault-tolerant pass over an MCAP file: finished, truncated or damaged.

``make_reader`` fails at once on a file without its footer (a killed writer),
and on the first damaged record.  This reads what can be read, in file order:

* A finished file whose summary is whole (footer and closing magic at the end,
  summary CRC good) is read through the summary, as the official readers do:
  schemas and channels come from the summary, the chunks, metadata and
  attachments are read where its indexes say.  Damage between those records (a
  message index, a record length) is never read, and a damaged chunk loses only
  its own messages, never the channels it declared.
* Any other file (a killed writer's, or one whose summary is damaged) is walked
  record by record from the start.  Where a record cannot be read (a damaged
  length, a page of zeros after a power cut) the walk searches forward for the
  next whole Chunk record (opcode, lengths that agree, a good CRC, records that
  parse) and goes on from there; the bytes passed over are counted.  A record
  whose body is a whole chunk with a good CRC is read as one (its opcode byte is
  what was damaged).  The walk ends at the truncated tail.

A chunk whose CRC, compression or records are bad is skipped and counted.
Afterwards ``error`` says why the walk ended early (a cut-off tail, usually) and
``damaged`` whether anything was skipped (``damage`` lists what, where).

The file may be hostile (docs/recording.md, "Reading untrusted files"): what one
scan spends is bounded by :class:`ReadLimits`.  A chunk is decompressed only when
its header's size is under the cap and the file's budget, into a buffer of that
size (a frame that yields more or less is damage); a record is read into memory
only under a cap (a longer one is passed over, counted); the summary's index
entries are taken once each and must not overlap (a chunk indexed twice is read
once); a search past damage, and the whole scan if asked, end on a deadline.
"""

from __future__ import annotations

import errno
import io
import os
import struct
import time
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
    Statistics,
)

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQI")  # start time, end time, uncompressed size, CRC
_TWO_U64 = struct.Struct("<QQ")
_FOUR_U64 = struct.Struct("<QQQQ")
_INDEX_HEAD = struct.Struct("<HI")  # MessageIndex: channel id, entries length
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, CRC
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_ATTACHMENT, _OP_METADATA = 0x06, 0x07, 0x09, 0x0C
_OP_DATA_END, _OP_USER = 0x0F, 0x80  # user opcodes: 0x80 and up
_OP_STATISTICS, _OP_CHUNK_INDEX, _OP_ATTACHMENT_INDEX, _OP_METADATA_INDEX = 0x0B, 0x08, 0x0A, 0x0D
_NOTED: dict[int, type[Header | Schema | Channel | Attachment | Metadata]] = {
    _OP_HEADER: Header,
    _OP_SCHEMA: Schema,
    _OP_CHANNEL: Channel,
    _OP_ATTACHMENT: Attachment,
    _OP_METADATA: Metadata,
}
# the fixed part of a Chunk record: head, times, size, CRC, compression name length
_CHUNK_FIXED = _RECORD_HEAD.size + _CHUNK_HEAD.size + 4
_CHUNK_OPCODE = bytes([_OP_CHUNK])
_COMPRESSIONS = ("zstd", "lz4", "")  # the ones chunk_data can read
_SEARCH_BLOCK = 1 << 20  # bytes read at a time while searching for the next chunk
_MAX_NOTES = 100  # damage notes kept (the counters count everything)


_MIB = 2**20


@dataclass(frozen=True, slots=True)
class ReadLimits:
    """What one reading of one file may cost at most.  The daemon's own chunks are
    1 MiB at most (``chunk_size_kb``) and decompress to 2 to 4 times their size."""

    chunk_bytes: int = 8 * _MIB  # one chunk, decompressed (claimed, and what it yields)
    record_bytes: int = 32 * _MIB  # one record held in memory (a chunk as stored, an
    # attachment, the summary section): a longer one is passed over, not read
    inflation: int = 20  # the chunks of a file decompress to at most this many times
    # its size (plus one chunk of chunk_bytes): a file of zstd bombs cannot cost more
    side_bytes: int = 64 * _MIB  # attachments and metadata kept in memory, in all: past
    # that they are passed over unread, counted (a file of 30 MiB attachments, sparse)
    search_s: float = 10.0  # a search for the next whole chunk past damage gives up then
    seconds: float | None = None  # the whole scan (start-up recovery sets one), else none
    schema_bytes: int = _MIB  # a schema's data (checked by the decoders: recorder.reader)
    schema_depth: int = 32  # message types nested in a schema (payloads: protobuf's own 100)


DEFAULT_LIMITS = ReadLimits()


class ScanTimeoutError(Exception):
    """The scan ran past ``ReadLimits.seconds``: what it read so far is not the file."""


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
    if not data_length and pos < len(body):  # zeroed fields: the bytes after them are lost
        raise ValueError("chunk record longer than its fields, with no data")
    return Chunk(
        compression=compression,
        data=body[pos : pos + data_length],
        message_start_time=start,
        message_end_time=end,
        uncompressed_crc=crc,
        uncompressed_size=size,
    )


def chunk_data(chunk: Chunk, limits: ReadLimits = DEFAULT_LIMITS) -> bytes:
    """The chunk's records, decompressed and CRC checked; raises on any damage.

    Bounded: a chunk claiming more than ``limits.chunk_bytes`` is refused before any
    work, and decompression never yields more than the claim (a zstd frame header that
    says otherwise, an lz4 frame that goes on, are damage)."""
    size = chunk.uncompressed_size
    if size > limits.chunk_bytes:
        raise ValueError(
            f"chunk claims {size} bytes decompressed, over the limit of {limits.chunk_bytes}"
        )
    if chunk.compression not in _COMPRESSIONS:
        raise ValueError(f"unknown chunk compression {chunk.compression!r}")
    try:
        data = _decompress(chunk.compression, chunk.data, size)
    except (zstandard.ZstdError, RuntimeError) as exc:  # lz4's errors are RuntimeErrors
        raise ValueError(f"{chunk.compression}: {exc}") from None
    if len(data) != size:
        raise ValueError(
            f"chunk decompresses to {'more' if len(data) > size else len(data)} "
            f"bytes, its header says {size}"
        )
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """At most ``size`` bytes (and one more, to show there are more) out of ``data``."""
    if not size or not compression:
        return data if not compression else b""
    if compression == "lz4":
        out: bytes = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
        return out
    # zstandard allocates what the frame header says when it says anything
    # (max_output_size bounds only a frame that does not): that is checked first
    declared = zstandard.frame_content_size(data)
    if declared not in (-1, size):
        raise ValueError(f"zstd frame says {declared} bytes, the chunk header {size}")
    return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)


def chunk_records(
    chunk: Chunk,
    keep: Callable[[Channel], bool] | None = None,
    channels: Mapping[int, Channel] | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
) -> tuple[list[Schema | Channel], list[Message]]:
    """The schemas and channels a chunk declares, and its messages; CRC checked
    (faster than mcap's breakup_chunk, which reads every field through a stream
    object).  Pure: raises on any damage, and registers nothing anywhere.

    ``keep(channel)``: only the messages of channels it accepts (asked once per
    channel and chunk; their payloads are never copied otherwise); a channel is
    the first declaration of its id, in ``channels`` (those seen before) or in the
    chunk itself.  Messages of channels not declared by then are left out.
    """
    return _records(chunk_data(chunk, limits), keep, channels)


def _records(
    data: bytes,
    keep: Callable[[Channel], bool] | None = None,
    channels: Mapping[int, Channel] | None = None,
) -> tuple[list[Schema | Channel], list[Message]]:
    """chunk_records of the chunk's decompressed records."""
    known = channels if channels is not None else {}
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
        if not opcode:  # reserved: zeros (a bomb of them takes a record per 9 bytes)
            raise ValueError("no record starts here (opcode 0x0)")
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


def _looks_like_chunk(body: bytes) -> bool:
    """The lengths inside ``body`` add up as a Chunk record's do (cheap: no copy, no
    exception; the test before a record of another opcode is tried as a chunk)."""
    fixed = _CHUNK_HEAD.size + 4
    if len(body) < fixed + 8:
        return False
    (name_length,) = struct.unpack_from("<I", body, _CHUNK_HEAD.size)
    if name_length > 4 or len(body) < fixed + name_length + 8:
        return False
    (data_length,) = struct.unpack_from("<Q", body, fixed + name_length)
    return bool(fixed + name_length + 8 + data_length == len(body))


def _exact_chunk(body: bytes) -> Chunk | None:
    """``body`` read as a Chunk record whose fields fill it exactly, in a compression
    chunk_data reads; None if it is not one."""
    try:
        chunk = _chunk(body)
    except Exception:
        return None
    fields = _CHUNK_HEAD.size + 4 + len(chunk.compression.encode()) + 8 + len(chunk.data)
    if chunk.compression not in _COMPRESSIONS or fields != len(body):
        return None
    return chunk


def _side_record(opcode: int, body: bytes) -> Header | Schema | Channel | Attachment | Metadata:
    """A record outside the chunks, parsed; an attachment's CRC is checked (it is the
    only one of them that has one)."""
    if opcode == _OP_ATTACHMENT:
        (crc,) = struct.unpack_from("<I", body, len(body) - 4)
        if crc and zlib.crc32(body[:-4]) != crc:
            raise ValueError("attachment CRC mismatch")
    record: Header | Schema | Channel | Attachment | Metadata
    record = _NOTED[opcode].read(ReadDataStream(io.BytesIO(body)))
    return record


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


@dataclass(frozen=True, slots=True)
class Place:
    """Where the summary says a chunk, metadata or attachment record is."""

    offset: int
    length: int  # of the whole record
    opcode: int
    start_ns: int = 0  # a chunk's message log times (0 and 2**64 - 1 for the others)
    end_ns: int = 2**64 - 1


@dataclass(slots=True)
class Summary:
    """What a scan uses of a finished file's summary section: its schemas and channels,
    and the places of the chunks, metadata and attachments, in file order."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    statistics: Statistics | None = None
    places: list[Place] = field(default_factory=list)


def _parse_summary(data: bytes) -> Summary:
    summary = Summary()
    pos = 0
    while pos < len(data):
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        pos += _RECORD_HEAD.size
        if pos + length > len(data):
            raise ValueError(f"summary record {opcode:#x} runs past the summary")
        body_at = pos
        pos += length
        if opcode in (_OP_SCHEMA, _OP_CHANNEL, _OP_STATISTICS):
            stream = ReadDataStream(io.BytesIO(data[body_at:pos]))
        if opcode == _OP_SCHEMA:
            schema = Schema.read(stream)
            summary.schemas.setdefault(schema.id, schema)
        elif opcode == _OP_CHANNEL:
            channel = Channel.read(stream)
            summary.channels.setdefault(channel.id, channel)
        elif opcode == _OP_STATISTICS:
            summary.statistics = Statistics.read(stream)
        elif opcode == _OP_CHUNK_INDEX:  # start time, end time, offset, length, ...
            start, end, offset, chunk_length = _FOUR_U64.unpack_from(data, body_at)
            summary.places.append(Place(offset, chunk_length, _OP_CHUNK, start, end))
        elif opcode in (_OP_METADATA_INDEX, _OP_ATTACHMENT_INDEX):  # offset, length, ...
            offset, record_length = _TWO_U64.unpack_from(data, body_at)
            kind = _OP_METADATA if opcode == _OP_METADATA_INDEX else _OP_ATTACHMENT
            summary.places.append(Place(offset, record_length, kind))
    # The index against the file's real content: records do not overlap, so an index
    # naming one twice, or one inside another, is no index of this file (reading it
    # would read the same chunk once per entry, and count its messages as often).
    summary.places.sort(key=lambda p: (p.offset, p.length))
    end = 0
    for place in summary.places:
        if place.offset < end:
            raise ValueError(
                f"the summary indexes offset {place.offset} twice or inside another record"
            )
        end = place.offset + place.length
    return summary


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


@dataclass
class McapScan:
    """Iterate ``messages()`` once; schemas, channels, attachments, metadata fill in as found.

    ``stream``: the file, opened for reading at its start (a file that cannot seek is
    only walked, with no summary and no search past damage).  ``limits``: what the scan
    may spend (the file may be hostile); a chunk over them is skipped and counted, a scan
    past ``limits.seconds`` raises ScanTimeoutError.
    """

    stream: IO[bytes]
    limits: ReadLimits = DEFAULT_LIMITS
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    attachments: list[Attachment] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    chunks: int = 0
    skipped_chunks: int = 0
    skipped_records: int = 0  # records outside chunks that could not be read (metadata, ...)
    skipped_bytes: int = 0  # passed over while searching for the next chunk after damage
    data_end: bool = False  # the data section was closed (DataEnd seen, or read by the index)
    footer: bool = False  # the file ends with a footer and the closing magic
    indexed: bool = False  # the chunks were read through the summary's chunk index
    statistics: Statistics | None = None  # the summary's, when it is readable
    summary_error: str | None = None  # why a finished file's summary could not be used
    error: str | None = None  # why the scan stopped early, if it did
    damage: list[str] = field(default_factory=list)  # what was skipped, and where
    _noted_at: set[int] = field(default_factory=set, repr=False)  # side records already noted
    _inflate_left: int | None = field(default=None, repr=False)  # decompressed bytes allowed
    _deadline: float | None = field(default=None, repr=False)  # of the whole scan
    _search_deadline: float | None = field(default=None, repr=False)  # of all its searches
    _window: tuple[int, int] = field(default=(0, 2**64), repr=False)  # log times wanted
    _side_left: int = field(default=0, repr=False)  # attachment and metadata bytes allowed

    @property
    def truncated(self) -> bool:
        return self.error is not None or not self.footer

    @property
    def damaged(self) -> bool:
        """Something in the file could not be read: a reader that got past it could
        have more than this scan (a cut-off tail alone is not damage)."""
        return bool(self.skipped_chunks or self.skipped_records or self.skipped_bytes) or bool(
            self.damage
        )

    def messages(
        self,
        keep: Callable[[Channel], bool] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[Message]:
        """Messages in file order, each with its channel registered before it.

        ``keep(channel)``: only the messages of channels it accepts; the others are
        skipped before their payloads are copied.  It must be a cheap, pure test (it
        runs inside the chunk walk, where an exception counts as a damaged chunk).
        ``start_ns``, ``end_ns``: chunks whose messages all lie outside that window of
        log times are not read (the messages of the others still need a test).

        Records are read here rather than by mcap's readers, which parse every
        message index (a Python call per indexed message): index records are
        skipped, chunk and message headers are unpacked in one call.
        """
        f = self.stream
        self._window = (start_ns or 0, 2**64 if end_ns is None else end_ns)
        self._side_left = self.limits.side_bytes
        if self.limits.seconds is not None:
            self._deadline = time.monotonic() + self.limits.seconds
        magic = f.read(len(MAGIC))
        if magic != MAGIC:
            if not MAGIC.startswith(magic):  # a cut-off magic is a recording cut at its start
                name = getattr(f, "name", "the input")
                raise NotMcapError(f"{name}: not an MCAP recording (it starts {magic!r})")
            self.error = "EOFError: file ends inside the magic"
            return
        size = None
        if f.seekable():
            size = f.seek(0, os.SEEK_END)
            self._inflate_left = self.limits.inflation * size + self.limits.chunk_bytes
            summary = self._summary(size)
            if summary is not None:
                self.statistics = summary.statistics
                for schema in summary.schemas.values():
                    self.schemas.setdefault(schema.id, schema)
                for channel in summary.channels.values():
                    self.channels.setdefault(channel.id, channel)
                if any(place.opcode == _OP_CHUNK for place in summary.places):
                    yield from self._indexed(summary, size, keep)
                    return
            f.seek(len(MAGIC))
        yield from self._walk(size, keep)

    # -- a finished file, through its summary -----------------------------------------

    def _summary(self, size: int) -> Summary | None:
        """The summary, when the file ends with a footer (which sets ``footer``) and the
        summary is whole; otherwise None (and ``summary_error`` says what was wrong)."""
        f = self.stream
        footer_at = size - len(MAGIC) - _FOOTER.size
        if footer_at < len(MAGIC):
            return None
        f.seek(footer_at)
        tail = f.read(_FOOTER.size + len(MAGIC))
        opcode, length, summary_start, _, summary_crc = _FOOTER.unpack_from(tail)
        if tail[_FOOTER.size :] != MAGIC or opcode != _OP_FOOTER or length != _FOOTER.size - 9:
            return None
        self.footer = True
        if summary_start == 0:
            return None  # finished without a summary
        try:
            if not len(MAGIC) < summary_start <= footer_at:
                raise ValueError(f"summary start {summary_start} is outside the file")
            if footer_at - summary_start > self.limits.record_bytes:
                raise ValueError(
                    f"summary of {footer_at - summary_start} bytes, over the "
                    f"limit of {self.limits.record_bytes}"
                )
            f.seek(summary_start)
            data = f.read(footer_at - summary_start)
            # the CRC covers the summary and the footer up to the CRC itself
            if summary_crc and zlib.crc32(tail[: _FOOTER.size - 4], zlib.crc32(data)) != (
                summary_crc
            ):
                raise ValueError("summary CRC mismatch")
            return _parse_summary(data)
        except Exception as exc:
            self.summary_error = _describe(exc)
            return None

    def _indexed(
        self, summary: Summary, size: int, keep: Callable[[Channel], bool] | None
    ) -> Iterator[Message]:
        """Chunks, metadata and attachments where the summary's indexes say, in file order."""
        f = self.stream
        self.indexed = self.data_end = True
        self._indexed_header(size)
        wanted_from, wanted_to = self._window
        for place in summary.places:
            self._check_time()
            offset, length, opcode = place.offset, place.length, place.opcode
            if opcode == _OP_CHUNK and (place.end_ns < wanted_from or place.start_ns >= wanted_to):
                continue  # no message of the window in it
            try:
                if length < _RECORD_HEAD.size or offset + length > size:
                    raise ValueError("the summary's index points outside the file")
                if length > self.limits.record_bytes:
                    raise ValueError(
                        f"the summary's index says {length} bytes, over the "
                        f"limit of {self.limits.record_bytes}"
                    )
                if opcode != _OP_CHUNK:
                    self._keep_side(length)
                f.seek(offset)
                head = f.read(_RECORD_HEAD.size)
                # the index's length, not the record's: a damaged length costs nothing here
                body = f.read(length - _RECORD_HEAD.size)
                if len(body) != length - _RECORD_HEAD.size:
                    raise ValueError("the file ends inside the record the summary indexes")
                if head[0] != opcode:  # only a chunk's CRC can show the rest is whole
                    chunk = _exact_chunk(body) if opcode == _OP_CHUNK else None
                    if chunk is None or not chunk.uncompressed_crc:
                        raise ValueError(f"damaged opcode {head[0]:#x}")
                    self._note_damage(f"offset {offset}: damaged opcode {head[0]:#x}")
                if opcode == _OP_CHUNK:
                    declared, inner = self._chunk_records(_chunk(body), keep)
                else:
                    self._note(_side_record(opcode, body), offset)
                    continue
            except Exception as exc:
                if opcode == _OP_CHUNK:
                    self._skip_chunk(offset, exc)
                else:
                    self._skip_record(offset, opcode, exc)
                continue
            for record in declared:
                self._note(record)
            self.chunks += 1
            yield from inner

    def _indexed_header(self, size: int) -> None:
        f = self.stream
        f.seek(len(MAGIC))
        try:
            opcode, length = _RECORD_HEAD.unpack(f.read(_RECORD_HEAD.size))
            too_long = length > self.limits.record_bytes
            if opcode != _OP_HEADER or too_long or len(MAGIC) + _RECORD_HEAD.size + length > size:
                raise ValueError("no header record after the magic")
            self._note(_side_record(opcode, f.read(length)))
        except Exception as exc:
            self._skip_record(len(MAGIC), _OP_HEADER, exc)

    # -- any other file: the records in turn ------------------------------------------

    def _walk(self, size: int | None, keep: Callable[[Channel], bool] | None) -> Iterator[Message]:
        """Every record from the start; past damage to the next whole chunk (when the
        file can seek); ends at the cut-off tail or the footer."""
        f = self.stream
        decided: dict[int, bool] = {}  # keep's answers, for messages outside chunks
        pos = len(MAGIC)  # where the record being read starts
        good_end = pos  # a sure record boundary: the end of the last chunk read whole
        search_from = pos  # a search never finds the same chunk twice
        crc: int | None = zlib.crc32(MAGIC)  # of the data section so far, for DataEnd's CRC
        head_size, limit = _RECORD_HEAD.size, self.limits.record_bytes
        index_fixed, unpack_index = _INDEX_HEAD.size, _INDEX_HEAD.unpack_from
        data_end = False
        while True:
            self._check_time()
            record_at = pos
            try:
                head = f.read(head_size)
                if len(head) < head_size:
                    raise EOFError("file ends inside a record header")
                opcode, length = _RECORD_HEAD.unpack(head)
                if opcode == 0:  # reserved: no record starts here (zeros, or misaligned)
                    raise ValueError("no record starts here (opcode 0x0)")
                if size is not None and pos + head_size + length > size:
                    raise EOFError(f"file ends inside record {opcode:#x}")
                side = opcode in (_OP_ATTACHMENT, _OP_METADATA) and not data_end
                over = length > limit or (side and length > self._side_left)
                if over and size is not None:
                    # inside the file, but not read: passed over (a damaged length shows
                    # at the next record, and the search then starts before this one)
                    pos = record_at + head_size + length
                    f.seek(pos)
                    crc = None
                    try:
                        if length > limit:
                            raise ValueError(f"{length} bytes, over the limit of {limit}: not read")
                        self._keep_side(length)
                    except ValueError as too_long:
                        if opcode == _OP_CHUNK:
                            self._skip_chunk(record_at, too_long)
                        else:
                            self._skip_record(record_at, opcode, too_long)
                    continue
                if length > limit:  # a stream cannot pass over it
                    raise ValueError(f"record {opcode:#x} claims {length} bytes")
                if side:
                    self._side_left -= length
                body = f.read(length)
                if len(body) < length:
                    raise EOFError(f"file ends inside record {opcode:#x}")
                pos = record_at + head_size + length
                if opcode == _OP_DATA_END and length == 4:
                    self.data_end = data_end = True
                    (expected,) = struct.unpack_from("<I", body)
                    if expected and crc is not None and expected != crc:
                        self._note_damage(f"offset {record_at}: data section CRC mismatch")
                    continue
                if data_end:  # the summary repeats what the data section holds
                    if opcode == _OP_FOOTER and length == _FOOTER.size - head_size:
                        self._footer()
                        return
                    continue
                if crc is not None:
                    crc = zlib.crc32(body, zlib.crc32(head, crc))
                if opcode == _OP_CHUNK:
                    try:
                        declared, inner = self._chunk_records(_chunk(body), keep)
                    except Exception as exc:
                        self._skip_chunk(record_at, exc)
                        continue
                    for record in declared:
                        self._note(record)
                    self.chunks += 1
                    good_end = pos
                    yield from inner
                elif (
                    opcode == _OP_MESSAGE_INDEX
                    and length >= index_fixed
                    and length == index_fixed + unpack_index(body)[1]
                ):
                    continue  # a linear pass does not need the indexes (one that fits is one)
                elif (
                    opcode == _OP_MESSAGE
                    and length >= _MESSAGE_HEAD.size
                    and not _looks_like_chunk(body)  # a chunk whose opcode byte is damaged
                ):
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
                elif opcode == _OP_FOOTER and length == _FOOTER.size - head_size:
                    self._footer()  # a file without DataEnd
                    return
                else:  # a side record, or a record the data section should not hold
                    found = self._misnamed_chunk(body, keep)
                    if found is not None:  # a whole chunk whose opcode byte is damaged
                        self._note_damage(f"offset {record_at}: a chunk read as opcode {opcode:#x}")
                        declared, inner = found
                        for record in declared:
                            self._note(record)
                        self.chunks += 1
                        good_end = pos
                        yield from inner
                    elif opcode in _NOTED:
                        try:
                            noted = _side_record(opcode, body)
                        except Exception as exc:  # its length held: the walk goes on after it
                            self._skip_record(record_at, opcode, exc)
                            continue
                        self._note(noted, record_at)
                    elif opcode < _OP_USER:  # 0x80 and up: an application's own records
                        self._skip_record(record_at, opcode, ValueError("unexpected record"))
            except Exception as exc:  # a cut-off tail (EOFError), or damage
                if size is None or self.data_end:
                    # no search: a stream cannot seek; after DataEnd only the summary is left
                    if not self.footer:
                        self.error = _describe(exc)
                    return
                resume = self._find_chunk(max(good_end, search_from), size)
                if resume is None:
                    self._tail(record_at, size, exc)
                    return
                self.skipped_bytes += max(0, resume - record_at)
                self._note_damage(
                    f"offset {record_at}: {_describe(exc)}; read on at the chunk at {resume}"
                )
                pos, search_from, crc = resume, resume + 1, None
                f.seek(resume)

    def _footer(self) -> None:
        if self.stream.read(len(MAGIC)) != MAGIC:
            raise EOFError("no closing magic after the footer")
        self.footer = True

    def _find_chunk(self, start: int, size: int) -> int | None:
        """Offset of the first whole, readable Chunk record at or after ``start``; None
        when there is none, or the scan's searches have taken ``limits.search_s``."""
        f = self.stream
        if self._search_deadline is None:
            self._search_deadline = time.monotonic() + self.limits.search_s
        at = start
        while at < size:
            data_at = self._next_data(at)
            if data_at is None:
                return None  # holes to the end
            at = data_at
            if time.monotonic() > self._search_deadline:
                self._note_damage(
                    f"offset {at}: the search for a whole chunk stopped after "
                    f"{self.limits.search_s:g} s"
                )
                return None
            f.seek(at)
            block = f.read(_SEARCH_BLOCK + _CHUNK_FIXED)  # whole heads for offsets in the block
            i = block.find(_CHUNK_OPCODE, 0, _SEARCH_BLOCK)
            while i >= 0:
                if self._chunk_at(at + i, block, i, size):
                    return at + i
                i = block.find(_CHUNK_OPCODE, i + 1, _SEARCH_BLOCK)
            at += _SEARCH_BLOCK
        return None

    def _chunk_at(self, offset: int, block: bytes, i: int, size: int) -> bool:
        """Is there a whole Chunk record at ``offset`` (``block[i]``)?  Cheap tests
        first: most candidates are a 0x06 byte inside other data."""
        if i + _CHUNK_FIXED > len(block):
            return False  # too close to the end of the file to be a whole chunk
        _, length = _RECORD_HEAD.unpack_from(block, i)
        (name_length,) = struct.unpack_from("<I", block, i + _CHUNK_FIXED - 4)
        if name_length > 4 or offset + _RECORD_HEAD.size + length > size:
            return False
        if length > self.limits.record_bytes:
            return False
        if length < _CHUNK_FIXED - _RECORD_HEAD.size + name_length + 8:
            return False
        f = self.stream
        f.seek(offset + _RECORD_HEAD.size)
        chunk = _exact_chunk(f.read(length))
        if chunk is None:
            return False  # lengths that disagree: not a chunk record
        try:
            data = self._inflate(chunk)
            _records(data)  # its records parse (the test when a chunk has no CRC)
        except Exception:
            return False
        return len(data) == chunk.uncompressed_size

    def _misnamed_chunk(
        self, body: bytes, keep: Callable[[Channel], bool] | None
    ) -> tuple[list[Schema | Channel], list[Message]] | None:
        """chunk_records of ``body`` if it is a whole chunk with a good CRC (only that
        makes a record with another opcode a chunk), else None."""
        chunk = _exact_chunk(body) if _looks_like_chunk(body) else None
        if chunk is None or not chunk.uncompressed_crc:
            return None
        try:
            return self._chunk_records(chunk, keep)
        except Exception:
            return None

    def _tail(self, pos: int, size: int, exc: Exception) -> None:
        """The walk stopped at ``pos`` with no whole chunk after it: a cut-off tail (the
        last records being written when the writer died), or damage up to the end."""
        self.error = _describe(exc)
        if isinstance(exc, EOFError) and not self._chunk_fits(pos, size):
            return  # the last record is cut off: nothing after it was ever written
        if not self._searched_out() and self._zeros(pos, size):
            self.error = f"EOFError: the file ends in {size - pos} zero bytes (never written)"
            return
        if isinstance(exc, EOFError):  # a chunk's record length runs past the end, its fields not
            self._skip_chunk(pos, ValueError("its record length runs past the end of the file"))
            return
        self.skipped_bytes += size - pos
        self._note_damage(f"offset {pos}: {self.error}; nothing readable after it")

    def _chunk_fits(self, pos: int, size: int) -> bool:
        """A Chunk record at ``pos`` whose own fields end inside the file (so its record
        length, which runs past the end, is damaged rather than cut off)."""
        f = self.stream
        f.seek(pos)
        fixed = f.read(_CHUNK_FIXED)
        if len(fixed) < _CHUNK_FIXED or fixed[0] != _OP_CHUNK:
            return False
        (name_length,) = struct.unpack_from("<I", fixed, _CHUNK_FIXED - 4)
        f.seek(pos + _CHUNK_FIXED + name_length)
        data_length = f.read(8)
        if len(data_length) < 8:
            return False
        end = pos + _CHUNK_FIXED + int(name_length) + 8 + int.from_bytes(data_length, "little")
        return end <= size

    def _searched_out(self) -> bool:
        return self._search_deadline is not None and time.monotonic() > self._search_deadline

    def _zeros(self, pos: int, size: int) -> bool:
        f = self.stream
        while pos < size:
            data_at = self._next_data(pos)
            if data_at is None:
                return True  # holes to the end
            pos = data_at
            f.seek(pos)
            block = f.read(min(_SEARCH_BLOCK, size - pos))
            if not block or block.count(0) != len(block):
                return False
            pos += len(block)
        return True

    def _next_data(self, at: int) -> int | None:
        """Where the first byte at or after ``at`` that is not in a hole of a sparse file
        is; None if only holes follow.  A hole reads as zeros, where no record starts:
        a search passes over 2 GB of it at once, not in 2,000 reads."""
        try:
            fd = self.stream.fileno()
            here = os.lseek(fd, 0, os.SEEK_CUR)  # put back: the buffered file counts on it
        except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
            return at  # not a file (or no SEEK_DATA): read it all
        try:
            return os.lseek(fd, at, os.SEEK_DATA)
        except OSError as exc:
            return None if exc.errno == errno.ENXIO else at
        finally:
            os.lseek(fd, here, os.SEEK_SET)

    # -- the limits --------------------------------------------------------------------

    def _chunk_records(
        self, chunk: Chunk, keep: Callable[[Channel], bool] | None
    ) -> tuple[list[Schema | Channel], list[Message]]:
        """chunk_records within the scan's limits; a chunk whose messages all lie outside
        the window (by its header's times) yields none, and is not decompressed."""
        wanted_from, wanted_to = self._window
        if chunk.message_end_time < wanted_from or chunk.message_start_time >= wanted_to:
            return [], []
        return _records(self._inflate(chunk), keep, self.channels)

    def _inflate(self, chunk: Chunk) -> bytes:
        """chunk_data, counted against the file's decompression budget."""
        left = self._inflate_left
        if left is not None and chunk.uncompressed_size <= self.limits.chunk_bytes:
            if chunk.uncompressed_size > left:
                raise ValueError(
                    f"the file's chunks decompress to more than {self.limits.inflation} times "
                    "its size: not read"
                )
            self._inflate_left = left - chunk.uncompressed_size
        return chunk_data(chunk, self.limits)

    def _keep_side(self, length: int) -> None:
        """An attachment or metadata record of ``length`` bytes is to be kept: within the
        scan's budget for them, or ValueError."""
        if length > self._side_left:
            raise ValueError(
                f"attachments and metadata over {self.limits.side_bytes} bytes in all: not read"
            )
        self._side_left -= length

    def _check_time(self) -> None:
        if self._deadline is not None and time.monotonic() > self._deadline:
            raise ScanTimeoutError(f"reading stopped after {self.limits.seconds:g} s")

    # -- bookkeeping -------------------------------------------------------------------

    def _note_damage(self, note: str) -> None:
        if len(self.damage) < _MAX_NOTES:
            self.damage.append(note)

    def _skip_chunk(self, offset: int, exc: Exception) -> None:
        self.skipped_chunks += 1
        self._note_damage(f"offset {offset}: chunk skipped: {_describe(exc)}")

    def _skip_record(self, offset: int, opcode: int, exc: Exception) -> None:
        self.skipped_records += 1
        self._note_damage(f"offset {offset}: record {opcode:#x} skipped: {_describe(exc)}")

    def _note(self, record: object, offset: int | None = None) -> None:
        """Register a record; one outside a chunk (``offset``) once, even when a search
        past damage walks over it again."""
        if offset is not None:
            if offset in self._noted_at:
                return
            self._noted_at.add(offset)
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
