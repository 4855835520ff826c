"""Shared checks for the recorder tests."""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path
from typing import Any

from drivers.records import RawChunk
from fusion.pose import Pose
from recorder.info import summarize
from recorder.reader import read_messages
from tests.support.mcapjs import channel_counts, read_mcaps


def our_counts(path: str | Path) -> dict[str, int]:
    return dict(Counter(m.topic for m in read_messages(path)))


def assert_independent_reader_agrees(path: str | Path, indexed: bool = True) -> dict[str, Any]:
    """@mcap/core reads ``path`` with the same per-channel counts as ours, decoding every
    payload; finished files must open with the indexed reader (as the Foxglove app does)."""
    return assert_independent_reader_agrees_all([path], indexed)[0]


def assert_independent_reader_agrees_all(
    paths: list[str] | list[Path], indexed: bool = True
) -> list[dict[str, Any]]:
    reports = read_mcaps(paths)
    for path, report in zip(paths, reports, strict=True):
        _check(path, report, indexed)
    return reports


def _check(path: str | Path, report: dict[str, Any], indexed: bool) -> None:
    if indexed:
        assert report["mode"] == "indexed", report["indexedError"]
    assert channel_counts(report) == our_counts(path)
    assert channel_counts(report) == {c.topic: c.messages for c in summarize(path).channels}
    errors = {t: c["decodeErrors"] for t, c in report["channels"].items() if c["decodeErrors"]}
    assert not errors


def key_of(item: Any) -> tuple[str, int]:
    """(kind, arrival-like ns) identifying a written item."""
    if isinstance(item, RawChunk):
        return ("raw", item.arrival_ns)
    if isinstance(item, Pose):
        return ("pose", item.time_ns)
    if isinstance(item, tuple):
        return ("record", item[1].stamp.arrival_ns)
    raise TypeError(item)


def primary_items(path: str | Path) -> list[Any]:
    """The recorded raw chunks, records and poses, shaped like what was written."""
    from recorder.topics import port_of

    out: list[Any] = []
    for m in read_messages(path):
        if m.topic.endswith("/raw") or m.topic == "/pose":
            out.append(m.record)
        elif port_of(m.topic) is not None and not m.topic.endswith("/location"):
            out.append((port_of(m.topic), m.record))
    return out


def recovery_events(statuses: list[dict[str, object]], n: int) -> list[dict[str, object]]:
    """The first ``n`` start-up recovery events, waited for (recovery runs in the
    background, beside the recording)."""
    deadline = time.monotonic() + 20
    while True:
        found = [s for s in statuses if s["event"] in ("recovered", "error") and "path" in s]
        if len(found) >= n or time.monotonic() > deadline:
            return found
        time.sleep(0.02)
