"""recorder.mcapwrite.McapWriter writes exactly the bytes of mcap's own Writer."""

from __future__ import annotations

import io
import random

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from recorder.mcapwrite import McapWriter

_MCAP_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "": CompressionType.NONE,
}


def _script(seed: int) -> list[tuple[str, tuple[object, ...]]]:
    """A mixed sequence of calls: schemas and channels appearing mid-file, out-of-order
    log times, metadata and attachments between chunks, payloads of every size."""
    rng = random.Random(seed)
    calls: list[tuple[str, tuple[object, ...]]] = [
        ("register_schema", ("memsnav.A", "protobuf", b"schema-a")),
        ("register_channel", ("/a", "protobuf", 1, {"port": "a"})),
        ("add_metadata", ("memsnav", {"k": "v"})),
        ("add_attachment", (5, 6, "config.toml", "application/toml", b"x = 1\n")),
    ]
    channels, schemas = 1, 1
    t = 1_700_000_000_000_000_000
    for i in range(3000):
        r = rng.random()
        if r < 0.003:
            schemas += 1
            calls.append(("register_schema", (f"s{schemas}", "jsonschema", b"{}")))
        elif r < 0.008:
            channels += 1
            calls.append(("register_channel", (f"/c{channels}", "json", schemas, {})))
        elif r < 0.01:
            calls.append(("add_metadata", (f"m{i}", {"i": str(i)})))
        elif r < 0.012:
            calls.append(("flush", ()))
        else:
            t += rng.randrange(-1000, 5_000_000)  # log times may go backwards
            size = rng.choice([0, 1, 30, 200, 3000])
            calls.append(
                (
                    "add_message",
                    (rng.randrange(1, channels + 1), t, rng.randbytes(size), t - 7, i & 0xFFFF),
                )
            )
    return calls


def _write(
    writer: Writer | McapWriter, stream: io.BytesIO, calls: list[tuple[str, tuple[object, ...]]]
) -> bytes:
    writer.start(profile="", library="memsnav test")
    for name, args in calls:
        getattr(writer, name)(*args)
    writer.finish()
    return stream.getvalue()


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
@pytest.mark.parametrize("chunk_size", [256, 4096, 1024 * 1024])
def test_identical_to_mcap_writer(compression: str, chunk_size: int) -> None:
    calls = _script(seed=chunk_size)
    theirs_stream, ours_stream = io.BytesIO(), io.BytesIO()
    theirs = Writer(
        theirs_stream,
        chunk_size=chunk_size,
        compression=_MCAP_COMPRESSION[compression],
        index_types=IndexType.ALL,
    )
    ours = McapWriter(ours_stream, chunk_size=chunk_size, compression=compression)
    expected = _write(theirs, theirs_stream, calls)
    assert _write(ours, ours_stream, calls) == expected


def test_empty_file_identical() -> None:
    theirs_stream, ours_stream = io.BytesIO(), io.BytesIO()
    expected = _write(Writer(theirs_stream), theirs_stream, [])
    assert _write(McapWriter(ours_stream), ours_stream, []) == expected


def test_indexed_reader_reads_it() -> None:
    stream = io.BytesIO()
    w = McapWriter(stream, chunk_size=100)
    w.start()
    schema = w.register_schema("s", "jsonschema", b"{}")
    channel = w.register_channel("/x", "json", schema, {})
    for i in range(50):
        w.add_message(channel, 1000 + i, b'{"i": %d}' % i, 1000 + i, i)
    w.finish()
    stream.seek(0)
    reader = make_reader(stream)
    got = [m.data for _, _, m in reader.iter_messages(starting_at=1010, ending_before=1020)]
    assert got == [b'{"i": %d}' % i for i in range(10, 20)]
    assert reader.get_summary().statistics.message_count == 50  # type: ignore[union-attr]
