"""McapScan.messages(keep): a channel filter that skips payloads, same messages otherwise."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from mcap.records import Channel, Message

from recorder.mcapscan import McapScan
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
