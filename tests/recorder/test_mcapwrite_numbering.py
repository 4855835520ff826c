"""McapWriter numbers each channel's messages itself when no sequence is given, and
counts them per channel in the order of their first message."""

from __future__ import annotations

import io
import random

import pytest
from mcap.writer import CompressionType, IndexType, Writer

from recorder.mcapwrite import McapWriter


@pytest.mark.parametrize("chunk_size", [200, 5000, 1024 * 1024])
def test_default_sequence_is_the_channels_message_number(chunk_size: int) -> None:
    rng = random.Random(chunk_size)
    theirs_stream, ours_stream = io.BytesIO(), io.BytesIO()
    theirs = Writer(
        theirs_stream,
        chunk_size=chunk_size,
        compression=CompressionType.ZSTD,
        index_types=IndexType.ALL,
    )
    ours = McapWriter(ours_stream, chunk_size=chunk_size, compression="zstd")
    numbers: dict[int, int] = {}
    first_seen: list[int] = []
    for writer in (theirs, ours):
        writer.start(profile="", library="memsnav test")
        writer.register_schema("s", "jsonschema", b"{}")
    for channel in range(1, 8):
        for writer in (theirs, ours):
            writer.register_channel(f"/c{channel}", "json", 1, {})
    # channel 7's numbers pass 2**32 (where the sequence wraps): start it near there
    ours._messages[7] = numbers[7] = 2**32 - 3
    for i in range(2000):
        channel = rng.choice([1, 2, 2, 3, 5, 7]) if i > 10 else rng.choice([5, 3])
        if channel not in first_seen:
            first_seen.append(channel)
        numbers[channel] = numbers.get(channel, 0) + 1
        t = 1_000_000 + i * rng.randrange(1, 1000)
        data = rng.randbytes(rng.choice([0, 10, 100]))
        theirs.add_message(channel, t, data, t + 1, numbers[channel] & 0xFFFFFFFF)
        ours.add_message(channel, t, data, t + 1)
        if i % 500 == 499:
            ours.flush()
            theirs.flush()
    assert ours.message_counts() == {channel: numbers[channel] for channel in first_seen}
    assert ours.message_counts()[7] > 2**32
    assert list(ours.message_counts()) == first_seen
    theirs.finish()
    ours.finish()
    assert ours_stream.getvalue() == theirs_stream.getvalue()


def test_an_explicit_sequence_is_counted_too() -> None:
    writer = McapWriter(io.BytesIO())
    writer.start()
    writer.register_schema("s", "jsonschema", b"{}")
    writer.register_channel("/a", "json", 1, {})
    writer.register_channel("/b", "json", 1, {})
    writer.add_message(2, 5, b"{}", 5, 77)
    writer.add_message(1, 6, b"{}", 6)
    writer.add_message(2, 7, b"{}", 7)
    assert writer.message_counts() == {2: 2, 1: 1}
