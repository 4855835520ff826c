"""Truncated and damaged files: read tolerantly, recovered into valid files (CLI and at start)."""

from __future__ import annotations

import time
from pathlib import Path

from drivers.records import RawChunk
from memsnav.cli import main as memsnav
from recorder.config import RecorderConfig
from recorder.mcapscan import ReadLimits, is_finished
from recorder.reader import read_messages
from recorder.recovery import BackgroundRecovery, recover
from recorder.writer import FileWriter, Recorder, write_file, write_item
from tests.recorder import samples
from tests.recorder.helpers import (
    assert_independent_reader_agrees_all,
    our_counts,
    primary_items,
    recovery_events,
)
from tests.support.mcapjs import channel_counts, read_mcaps


def _flushed_file(path: Path, n: int, flush_every: int) -> list[object]:
    """A file as a killed writer leaves it: flushed chunks, no summary, no footer."""
    items = [samples.kill_item(i, 10**9 + i * 10**6) for i in range(n)]
    with open(path, "wb") as f:
        w = FileWriter(f, to_utc=lambda ns: samples.UTC0 + ns, attachments={"a.toml": b"x=1"})
        for i, item in enumerate(items):
            write_item(w, item)
            if (i + 1) % flush_every == 0:
                w.flush()
    return items


def test_truncated_file_read_and_recovered(tmp_path: Path) -> None:
    full = tmp_path / "full.mcap"
    items = _flushed_file(full, 400, flush_every=50)  # 8 chunks; the summary never written
    assert not is_finished(full)
    assert primary_items(full) == items  # the tolerant reader gets every flushed message
    data = full.read_bytes()
    cuts = {
        "whole": len(data),
        "mid": len(data) // 2,
        "end-3": len(data) - 3,
        "tiny": 40,
    }
    sources, recovered = [], []
    for name, cut in cuts.items():
        src = tmp_path / f"{name}.mcap"
        src.write_bytes(data[:cut])
        out = tmp_path / f"{name}-recovered.mcap"
        report = recover(src, out)
        assert is_finished(out)
        got = primary_items(out)
        assert got == items[: len(got)]  # a prefix, message for message
        assert report.messages == sum(our_counts(out).values()) == sum(our_counts(src).values())
        assert report.attachments == (1 if cut > 200 else 0)
        sources.append(src)
        recovered.append(out)
    assert len(primary_items(recovered[0])) == 400
    # The independent reader: recovered files open indexed with our counts; the truncated
    # sources fall back to its stream reader and still agree with our tolerant reader.
    assert_independent_reader_agrees_all(recovered)
    for src, report in zip(sources, read_mcaps(sources), strict=True):
        assert report["mode"] == "stream"
        assert channel_counts(report) == our_counts(src)


def test_damaged_chunk_is_skipped(tmp_path: Path) -> None:
    src = tmp_path / "bad.mcap"
    items = [it for s in range(10) for it in samples.every_kind(10**9 * (s + 1), s)]
    write_file(src, items)
    data = bytearray(src.read_bytes())
    pos = data.find(b"zstd") + 60  # inside the first chunk's compressed data
    data[pos] ^= 0xFF
    src.write_bytes(bytes(data))
    out = tmp_path / "out.mcap"
    report = recover(src, out)
    assert report.skipped_chunks == 1
    assert is_finished(out)


def test_memsnav_recover_cli(tmp_path: Path, capsys: object) -> None:
    src = tmp_path / "drive.mcap"
    items = _flushed_file(src, 120, flush_every=25)
    assert memsnav(["recover", str(src)]) == 0
    out = tmp_path / "drive-recovered.mcap"
    assert primary_items(out) == items[:100]
    assert memsnav(["recover", str(src), "-o", str(tmp_path / "x.mcap")]) == 0
    assert memsnav(["recover", str(src), "--in-place"]) == 0
    assert is_finished(src) and primary_items(src) == items[:100]


def test_unfinished_files_recovered_at_start(tmp_path: Path) -> None:
    left = tmp_path / "memsnav-20200101T000000.000Z-0000.mcap"
    items = _flushed_file(left, 60, flush_every=20)
    statuses: list[dict[str, object]] = []
    rec = Recorder(
        RecorderConfig(directory=str(tmp_path), min_free_mb=0), on_status=statuses.append
    )
    rec.write_raw(RawChunk("imu", time.monotonic_ns(), b"new"))
    events = recovery_events(statuses, 1)
    summary = rec.close()
    assert summary["recovered"] == [str(left)]
    assert is_finished(left) and primary_items(left) == items
    assert [e["event"] for e in events] == ["recovered"]
    assert events[0]["messages"] == sum(our_counts(left).values())
    assert statuses[0]["event"] == "file_opened"  # recording started first
    assert [m.record.data for m in read_messages(summary["files"][0], ["/imu/raw"])] == [b"new"]
    # the recovery's event is in the new recording too
    recorded = [m.record for m in read_messages(summary["files"][0], ["/status"])]
    assert any(r.get("event") == "recovered" and r["path"] == str(left) for r in recorded)


def test_a_foreign_file_among_the_recordings_is_moved_aside(tmp_path: Path) -> None:
    """Not an MCAP file at all (a mistaken copy under a recording's name): the recorder
    says so and records; the file is not "recovered" into an empty recording, but moved
    aside whole (NAME.damaged), so that no later start tries it again."""
    foreign = tmp_path / "memsnav-20200101T000000.000Z-0000.mcap"
    foreign.write_bytes(b"PK\x03\x04 a zip archive, say")
    empty = tmp_path / "memsnav-20200101T000100.000Z-0000.mcap"
    empty.write_bytes(b"")  # a power cut right after the file was made: recovered, empty
    statuses: list[dict[str, object]] = []
    rec = Recorder(
        RecorderConfig(directory=str(tmp_path), min_free_mb=0), on_status=statuses.append
    )
    rec.write_raw(RawChunk("imu", time.monotonic_ns(), b"new"))
    recovery_events(statuses, 2)
    summary = rec.close()
    assert summary["recovered"] == [str(empty)] and is_finished(empty)
    kept = tmp_path / (foreign.name + ".damaged")
    assert not foreign.exists() and kept.read_bytes() == b"PK\x03\x04 a zip archive, say"
    assert any("not an MCAP recording" in e and "moved aside" in e for e in summary["errors"])
    assert [m.record.data for m in read_messages(summary["files"][-1], ["/imu/raw"])] == [b"new"]


def test_start_up_recovery_touches_only_the_daemons_own_names(tmp_path: Path) -> None:
    """Another tool's unfinished file, a symlink and a directory with a matching name,
    and names that are almost the daemon's are all left as they are (a prefix of "*",
    which made the old glob take another tool's file, is now refused by the config)."""
    own = tmp_path / "memsnav-20200101T000000.000Z-0000.mcap"
    _flushed_file(own, 40, flush_every=20)
    data = own.read_bytes()
    others = [
        "other-tool.mcap",
        "memsnav-foreign.mcap",
        "memsnav-old-20200101T000000.000Z-0000.mcap",
        "memsnav-20200101T000000.000Z-0000.mcap.bak",
        "memsnav-20200101T000000Z-0000.mcap",
        "xmemsnav-20200101T000000.000Z-0000.mcap",
    ]
    for name in others:
        (tmp_path / name).write_bytes(data)
    target = tmp_path / "elsewhere.mcap"
    target.write_bytes(data)
    (tmp_path / "memsnav-20200101T000000.000Z-0001.mcap").symlink_to(target)
    (tmp_path / "memsnav-20200101T000000.000Z-0002.mcap").mkdir()
    statuses: list[dict[str, object]] = []
    rec = Recorder(
        RecorderConfig(directory=str(tmp_path), min_free_mb=0),
        on_status=statuses.append,
    )
    recovery_events(statuses, 1)
    summary = rec.close()
    assert summary["recovered"] == [str(own)] and is_finished(own)
    for name in [*others, "elsewhere.mcap"]:
        assert (tmp_path / name).read_bytes() == data, name
    assert not is_finished(target)


def test_start_up_recovery_over_its_time_limit_moves_the_file_aside(tmp_path: Path) -> None:
    """A file that cannot be read within the limit is set aside whole, not half copied."""
    left = tmp_path / "memsnav-20200101T000000.000Z-0000.mcap"
    _flushed_file(left, 60, flush_every=20)
    data = left.read_bytes()
    events: list[tuple[str, dict[str, object]]] = []
    limits = ReadLimits(seconds=0.0)
    worker = BackgroundRecovery([left], lambda e, d: events.append((e, d)), limits)
    deadline = time.monotonic() + 20
    while worker.running and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not worker.running
    assert [e for e, _ in events] == ["error"] and "after 0 s" in str(events[0][1]["error"])
    assert (tmp_path / (left.name + ".damaged")).read_bytes() == data
    assert sorted(p.name for p in tmp_path.iterdir()) == [left.name + ".damaged"]


def test_memsnav_recover_refuses_a_foreign_file(tmp_path: Path) -> None:
    foreign = tmp_path / "notes.mcap"
    foreign.write_bytes(b"not a recording")
    assert memsnav(["recover", str(foreign)]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.mcap"]  # nothing written
