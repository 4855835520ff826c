"""McapScan.messages(keep): a channel filter that skips payloads, same messages otherwise."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, Header, Message

from recorder.mcapscan import MAGIC, McapScan, chunk_records
from recorder.reader import read_messages
from recorder.writer import write_file
from tests.recorder import samples


def _file(tmp_path: Path, finish: bool = True) -> Path:
    items = [it for seed in range(5) for it in samples.every_kind(10**9 * (seed + 1), seed)]
    path = tmp_path / "all.mcap"
    write_file(path, items, to_utc=lambda ns: samples.UTC0 + ns)
    if not finish:  # a killed writer: cut inside the summary, then inside the data
        data = path.read_bytes()
        path.write_bytes(data[: len(data) * 2 // 3])
    return path


def _messages(
    path: Path, keep: Callable[[Channel], bool] | None = None
) -> list[tuple[str, Message]]:
    with open(path, "rb") as f:
        scan = McapScan(f)
        return [(scan.channels[m.channel_id].topic, m) for m in scan.messages(keep)]


def test_keep_selects_channels_and_nothing_else_changes(tmp_path: Path) -> None:
    for finish in (True, False):
        path = _file(tmp_path, finish)
        everything = _messages(path)
        asked: list[str] = []

        def keep(channel: Channel, asked: list[str] = asked) -> bool:
            asked.append(channel.topic)
            return channel.topic.endswith("/raw") or channel.topic == "/pps"

        kept = _messages(path, keep)
        assert kept == [(t, m) for t, m in everything if t.endswith("/raw") or t == "/pps"]
        assert kept  # the filter is not vacuous
        assert len(asked) == len(set(asked)) == len({t for t, _ in everything})  # once each


def test_read_messages_topics_uses_the_filter_with_the_same_result(tmp_path: Path) -> None:
    path = _file(tmp_path)
    every = list(read_messages(path))
    topics = {"/pps", "/clock"}
    assert list(read_messages(path, topics=topics)) == [m for m in every if m.topic in topics]


def _chunk_of(*records: Channel | Message, tail: bytes = b"") -> Chunk:
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    data = builder.end() + tail
    return Chunk(
        compression="",
        data=data,
        message_start_time=0,
        message_end_time=0,
        uncompressed_crc=0,  # no CRC: damage shows only while walking the records
        uncompressed_size=len(data),
    )


def test_a_damaged_chunk_registers_nothing(tmp_path: Path) -> None:
    """A chunk that fails half way leaves no channel behind, even one it declared
    before the damage; a later chunk's messages on that channel are not decoded."""
    status = Channel(id=1, topic="/status", message_encoding="json", schema_id=0, metadata={})
    message = Message(channel_id=1, log_time=5, data=b'{"i": 2}', publish_time=5, sequence=0)
    damaged = _chunk_of(status, tail=b"\x05" + (1000).to_bytes(8, "little"))
    with pytest.raises(ValueError, match="past the end"):
        chunk_records(damaged)
    declared, messages = chunk_records(_chunk_of(status, message))
    assert declared == [status] and messages == [message]
    # keep sees the channel the chunk itself declares, and nothing registers it
    known: dict[int, Channel] = {}
    declared, messages = chunk_records(_chunk_of(status, message), lambda c: True, known)
    assert messages == [message] and known == {}
    # a message whose channel is declared nowhere is left out when filtering
    assert chunk_records(_chunk_of(message), lambda c: True)[1] == []
    # whole file: the damaged chunk first, then a good one with only the message
    path = tmp_path / "damaged.mcap"  # no footer: read as a killed writer's file
    builder = RecordBuilder()
    for record in (Header(profile="", library="test"), damaged, _chunk_of(message)):
        record.write(builder)
    path.write_bytes(MAGIC + builder.end())
    with open(path, "rb") as f:
        scan = McapScan(f)
        assert list(scan.messages()) == [message]  # the message itself is readable ...
        assert scan.skipped_chunks == 1 and scan.channels == {}
    assert list(read_messages(path)) == []  # ... but has no channel to decode it with
