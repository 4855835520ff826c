"""A corpus of hostile MCAP files, built as real MCAP bytes record by record.

Each file starts from a small good recording written by the project's own writer (every
record kind, a recorded config naming three devices, several chunks), taken apart into
its records with mcap's stream reader, and put together again with hostile records in
between or in place of good ones: zstd and lz4 bombs, chunks of tiny messages just under
the size cap, a summary that indexes one chunk 200,000 times, a record that claims 2 GB
in a sparse file, garbage payloads and schemas, deeply nested schemas and payloads, and
cuts at every part of a file.  ``corpus(directory)`` writes them all, the good file as
``good``: its messages are what a reader must still find in each (the good chunks
around the bad ones).
"""

from __future__ import annotations

import contextlib
import io
import random
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import lz4.frame  # type: ignore[import-untyped]
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.reader import breakup_chunk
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
    Message,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader

from recorder.mcapscan import MAGIC, ReadLimits, chunk_records
from recorder.writer import FileWriter, write_item
from tests.recorder import samples

LIMITS = ReadLimits()
GB = 2**30
CONFIG = """[daemon]
vehicle = "hostile"

[devices.imu]
protocol = "rga300ca"
port = "/dev/imu"
baud = 38400

[devices.gps]
protocol = "nmea"
port = "/dev/gps"
baud = 4800

[devices.compass]
protocol = "hmr3300"
port = "/dev/compass"
baud = 19200

[pps]
source = "none"
"""
SECONDS = 12  # of sample items (14 kinds a second), flushed into a chunk every 2 s


def good_records() -> list[McapRecord]:
    """The data section of a good recording (header to the last chunk; no message
    indexes), as mcap's stream reader reads it."""
    out = io.BytesIO()
    w = FileWriter(
        out,
        to_utc=lambda ns: samples.UTC0 + ns,
        metadata={"config": {"text": CONFIG, "source": "hostile.py"}},
        attachments={"memsnav.toml": CONFIG.encode()},
    )
    for second in range(SECONDS):
        for item in samples.every_kind(10**9 * (second + 1), second):
            write_item(w, item)
        if second % 2 == 1:
            w.flush()
    w.finish()
    records = []
    for record in StreamReader(io.BytesIO(out.getvalue()), emit_chunks=True).records:
        if isinstance(record, DataEnd):
            break
        if isinstance(record, Header | Schema | Channel | Chunk | Metadata | Attachment):
            records.append(record)
    return records


def _bytes(record: McapRecord) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return bytes(builder.end())


@dataclass
class Hole:
    """``size`` bytes never written: a sparse region of the file (reads as zeros)."""

    size: int


Piece = McapRecord | bytes | Hole


def write_mcap(
    path: Path,
    pieces: Iterable[Piece],
    finished: bool = True,
    summary: Callable[[list[McapRecord]], list[McapRecord]] | None = None,
) -> Path:
    """A file of the magic, ``pieces`` (records, raw bytes, holes) and, when
    ``finished``, DataEnd, a summary (schemas, channels, statistics, an index entry per
    chunk, metadata and attachment; ``summary`` may change its records) and the footer."""
    index: list[McapRecord] = []
    declared: dict[tuple[type, int], McapRecord] = {}
    chunks = messages = 0
    with open(path, "wb") as f:
        f.write(MAGIC)
        for piece in pieces:
            at = f.tell()
            if isinstance(piece, Hole):
                f.seek(piece.size, io.SEEK_CUR)
                continue
            data = piece if isinstance(piece, bytes) else _bytes(piece)
            f.write(data)
            if isinstance(piece, Chunk):
                chunks += 1
                index.append(_chunk_index(piece, at, len(data)))
                declared_in: list[Schema | Channel] = []
                inner: list[Message] = []
                if piece.uncompressed_size <= 1 << 20:  # a good one: its records counted
                    # bounded (mcap's own breakup_chunk inflates a lying bomb whole)
                    with contextlib.suppress(ValueError):
                        declared_in, inner = chunk_records(piece)
                for record in declared_in:
                    declared.setdefault((type(record), record.id), record)
                messages += len(inner)
            elif isinstance(piece, Schema | Channel):
                declared.setdefault((type(piece), piece.id), piece)
            elif isinstance(piece, Metadata):
                index.append(MetadataIndex(at, len(data), piece.name))
            elif isinstance(piece, Attachment):
                index.append(
                    AttachmentIndex(
                        at, len(data), piece.log_time, piece.create_time, len(piece.data),
                        piece.name, piece.media_type,
                    )
                )  # fmt: skip
        if not finished:
            return path
        f.write(_bytes(DataEnd(0)))
        summary_start = f.tell()
        stats = Statistics(
            attachment_count=sum(isinstance(r, AttachmentIndex) for r in index),
            channel_count=sum(kind is Channel for kind, _ in declared),
            channel_message_counts={},
            chunk_count=chunks,
            message_count=messages,
            message_end_time=0,
            message_start_time=0,
            metadata_count=sum(isinstance(r, MetadataIndex) for r in index),
            schema_count=sum(kind is Schema for kind, _ in declared),
        )
        records = [*declared.values(), stats, *index]
        for record in summary(records) if summary else records:
            f.write(_bytes(record))
        f.write(_bytes(Footer(summary_start=summary_start, summary_offset_start=0, summary_crc=0)))
        f.write(MAGIC)
    return path


def _chunk_index(chunk: Chunk, offset: int, length: int) -> ChunkIndex:
    return ChunkIndex(
        message_start_time=chunk.message_start_time,
        message_end_time=chunk.message_end_time,
        chunk_start_offset=offset,
        chunk_length=length,
        message_index_offsets={},
        message_index_length=0,
        compression=chunk.compression,
        compressed_size=len(chunk.data),
        uncompressed_size=chunk.uncompressed_size,
    )


def chunk_of(
    records: bytes, compression: str = "zstd", claim: int | None = None, crc: bool = True
) -> Chunk:
    """A chunk of ``records`` (the bytes of records), claiming ``claim`` bytes."""
    if compression == "zstd":
        data = zstandard.ZstdCompressor().compress(records)
    elif compression == "lz4":
        data = lz4.frame.compress(records)
    else:
        data = records
    return Chunk(
        compression=compression,
        data=data,
        message_start_time=samples.UTC0,
        message_end_time=samples.UTC0 + 10**9,
        uncompressed_crc=zlib.crc32(records) if crc else 0,
        uncompressed_size=len(records) if claim is None else claim,
    )


def zstd_zeros(size: int, content_size: bool = True) -> bytes:
    """``size`` zero bytes, zstd-compressed in pieces (never ``size`` bytes in memory)."""
    compressor = zstandard.ZstdCompressor(write_content_size=content_size)
    out = io.BytesIO()
    block = bytes(1 << 20)
    with compressor.stream_writer(out, size=size if content_size else -1, closefd=False) as w:
        for _ in range(size // len(block)):
            w.write(block)
    return out.getvalue()


def bomb(data: bytes, claim: int, compression: str = "zstd") -> Chunk:
    return Chunk(
        compression=compression,
        data=data,
        message_start_time=samples.UTC0,
        message_end_time=samples.UTC0 + 10**9,
        uncompressed_crc=0,
        uncompressed_size=claim,
    )


def record_head(opcode: int, length: int) -> bytes:
    return bytes([opcode]) + length.to_bytes(8, "little")


def sparse_attachment(size: int) -> list[Piece]:
    """An Attachment record whose ``size`` bytes of data are a hole (CRC 0: unchecked)."""
    name, media = b"big.bin", b"application/octet-stream"
    fields = (2 * samples.UTC0.to_bytes(8, "little") + len(name).to_bytes(4, "little") + name
              + len(media).to_bytes(4, "little") + media + size.to_bytes(8, "little"))  # fmt: skip
    return [record_head(0x09, len(fields) + size + 4) + fields, Hole(size), bytes(4)]


def _around(records: list[McapRecord], *bad: Piece) -> list[Piece]:
    """``bad`` between the good file's second and third chunks."""
    at = [i for i, r in enumerate(records) if isinstance(r, Chunk)][2]
    return [*records[:at], *bad, *records[at:]]


def _rewrite_chunks(
    records: list[McapRecord], change: Callable[[McapRecord], McapRecord]
) -> list[McapRecord]:
    """The records with every chunk's content passed through ``change``, CRC made good."""
    out: list[McapRecord] = []
    for record in records:
        if isinstance(record, Chunk):
            inner = b"".join(_bytes(change(r)) for r in breakup_chunk(record))
            out.append(chunk_of(inner))
        else:
            out.append(change(record))
    return out


def _garbage(rng: random.Random) -> Callable[[McapRecord], McapRecord]:
    def change(record: McapRecord) -> McapRecord:
        if isinstance(record, Message):
            n = rng.randrange(0, 80)
            data = rng.randbytes(n)
            if record.channel_id % 3 == 0:  # valid protobuf wire data of wrong meaning
                data = b"\x08" + b"\xff" * 9 + b"\x01" + b"\x10\x80\x80\x80\x80\x10"
            return Message(
                record.channel_id, record.log_time, data, record.publish_time, record.sequence
            )
        return record

    return change


def _garbage_schema(rng: random.Random) -> Callable[[McapRecord], McapRecord]:
    def change(record: McapRecord) -> McapRecord:
        if isinstance(record, Schema):
            return Schema(
                id=record.id, name=record.name, encoding=record.encoding,
                data=rng.randbytes(len(record.data)),
            )  # fmt: skip
        return record

    return change


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        byte, n = n & 0x7F, n >> 7
        out.append(byte | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _field(number: int, data: bytes) -> bytes:
    return _varint(number << 3 | 2) + _varint(len(data)) + data


def nested_schema(depth: int) -> bytes:
    """A FileDescriptorSet whose message type nests ``depth`` deep (built as wire bytes:
    protobuf's own objects would recurse that deep)."""
    message = _field(1, b"M")  # DescriptorProto.name
    for _ in range(depth - 1):
        message = _field(1, b"M") + _field(3, message)  # nested_type
    file = _field(1, b"deep.proto") + _field(2, b"deep") + _field(4, message)
    return _field(1, file)  # FileDescriptorSet.file


def recursive_schema() -> bytes:
    """``message R { R r = 1; }`` in package deep."""
    field = _field(1, b"r") + b"\x18\x01" + b"\x20\x01" + b"\x28\x0b" + _field(6, b".deep.R")
    message = _field(1, b"R") + _field(2, field)
    return _field(1, _field(1, b"r.proto") + _field(2, b"deep") + _field(4, message))


def recursive_payload(depth: int) -> bytes:
    payload = b""
    for _ in range(depth):
        payload = _field(1, payload)
    return payload


def _deep_records() -> bytes:
    """Channels whose schemas nest too deep, or are too big, and deep payloads."""
    schemas = [
        Schema(
            id=101, name="deep.M", encoding="protobuf", data=nested_schema(50)
        ),  # over the limit of 32
        Schema(
            id=102, name="deep.M", encoding="protobuf", data=nested_schema(5000)
        ),  # over protobuf's own
        Schema(id=103, name="deep.R", encoding="protobuf", data=recursive_schema()),
        Schema(
            id=104,
            name="memsnav.ImuSample",
            encoding="protobuf",
            data=bytes(LIMITS.schema_bytes + 1),
        ),
    ]
    out = b""
    for i, schema in enumerate(schemas):
        out += _bytes(schema)
        out += _bytes(Channel(201 + i, f"/deep/{i}", "protobuf", {}, schema.id))
    payloads = [b"", b"", recursive_payload(10_000), b"\x08\x01"]
    deep_json = b"[" * 100_000 + b"]" * 100_000
    out += _bytes(Channel(205, "/status", "json", {}, 0))
    for n in range(20):
        for i, payload in enumerate(payloads):
            out += _bytes(Message(201 + i, samples.UTC0 + n, payload, samples.UTC0 + n, n))
        out += _bytes(Message(205, samples.UTC0 + n, deep_json, samples.UTC0 + n, n))
    return out


def _tiny_messages(size: int) -> bytes:
    """``size`` bytes of empty /imu/raw-channel messages, the smallest records there are
    that every reader keeps (channel 1 is the good file's first channel)."""
    one = _bytes(Message(1, samples.UTC0, b"", samples.UTC0, 0))
    return one * (size // len(one))


def _repeat_first_chunk_index(times: int) -> Callable[[list[McapRecord]], list[McapRecord]]:
    def change(records: list[McapRecord]) -> list[McapRecord]:
        first = next(r for r in records if isinstance(r, ChunkIndex))
        return [*records, *([first] * times)]

    return change


def _index_into_hole(
    offset: int,
) -> Callable[
    [
        list[McapRecord],
    ],
    list[McapRecord],
]:
    def change(records: list[McapRecord]) -> list[McapRecord]:
        fake = ChunkIndex(
            message_start_time=0, message_end_time=2**63, chunk_start_offset=offset,
            chunk_length=2 * GB, message_index_offsets={}, message_index_length=0,
            compression="zstd", compressed_size=2 * GB, uncompressed_size=2 * GB,
        )  # fmt: skip
        return [*records, fake]

    return change


def corpus(directory: Path) -> dict[str, Path]:
    """Every hostile file, by name (the files are what the tests run the commands on)."""
    directory.mkdir(parents=True, exist_ok=True)
    good = good_records()
    rng = random.Random(16)
    big = int(1.5 * GB)
    files: dict[str, Path] = {}

    def add(name: str, pieces: Iterable[Piece], **kw: object) -> None:
        files[name] = write_mcap(directory / f"{name}.mcap", pieces, **kw)  # type: ignore[arg-type]

    add("good", good)
    # 49 KB of zstd that says, and is, 1.5 GB of zeros, in a finished file's index
    zeros = zstd_zeros(big)
    add("zstd-bomb", _around(good, bomb(zeros, big)))
    add("zstd-bomb-unfinished", _around(good, bomb(zeros, big)), finished=False)
    # bombs that lie: the header says 1 MiB, the frame 1.5 GB / nothing; lz4 that goes on
    # (unfinished: read record by record, as start-up recovery reads)
    add(
        "bombs-that-lie",
        _around(
            good,
            bomb(zeros, 1 << 20),
            bomb(zstd_zeros(256 << 20, content_size=False), 1 << 20),
            bomb(lz4.frame.compress(bytes(64 << 20)), 1 << 20, "lz4"),
        ),
        finished=False,
    )
    # 300 chunks of tiny messages just under the cap: 2 KB each, 16 MiB decompressed
    tiny = chunk_of(_tiny_messages(LIMITS.chunk_bytes), crc=False)
    add("message-bombs", _around(good, *([tiny] * 300)), finished=False)
    # the summary indexes the first chunk 200,000 more times (a 13.8 MB file)
    add("amplified-index", good, summary=_repeat_first_chunk_index(200_000))
    # a record that claims 2 GB, and has them: a sparse hole, then the good chunks
    add("sparse-2gb-record", _around(good, record_head(0x09, 2 * GB), Hole(2 * GB)),
        finished=False)  # fmt: skip
    # a finished file whose index points 2 GB into a hole, and a record head that says 2 GB
    at = len(MAGIC) + sum(len(_bytes(r)) for r in good)
    add("sparse-2gb-index", [*good, Hole(2 * GB + 1)], summary=_index_into_hole(at))
    # 100 attachments of 30 MiB each (a 3 GB sparse file): readers keep 64 MiB of them
    add(
        "sparse-attachments",
        _around(good, *[piece for _ in range(100) for piece in sparse_attachment(30 << 20)]),
        finished=False,
    )
    add("garbage-payloads", _rewrite_chunks(good, _garbage(rng)))
    add("garbage-schemas", _rewrite_chunks(good, _garbage_schema(rng)))
    add("deep-schemas", _around(good, chunk_of(_deep_records())))
    files.update(truncations(files["good"], directory))
    return files


def truncations(good: Path, directory: Path) -> dict[str, Path]:
    """The good file cut inside its magic, header, metadata, chunks, summary and footer."""
    data = good.read_bytes()
    cuts = {"magic": 3, "header": 12, "third": len(data) // 3, "summary": len(data) - 200}
    cuts["footer"] = len(data) - 20
    out = {}
    for name, cut in cuts.items():
        path = directory / f"cut-{name}.mcap"
        path.write_bytes(data[:cut])
        out[f"cut-{name}"] = path
    return out


def every_cut(good: Path, step: int) -> Iterable[bytes]:
    """The good file cut at every ``step``-th byte (and one byte short of its end)."""
    data = good.read_bytes()
    for cut in [*range(0, len(data), step), len(data) - 1]:
        yield data[:cut]
