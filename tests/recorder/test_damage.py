"""Damaged recordings (a bad byte, a zeroed page): nothing readable is lost, nothing is
lost silently, and recovery in place never deletes a source it could not copy whole.

The files are made by the project's writer; recovered copies are checked with the
official ``mcap`` reader (CRCs validated)."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import breakup_chunk, make_reader
from mcap.records import Chunk, ChunkIndex, Message

from memsnav.cli import main as memsnav
from recorder.config import RecorderConfig
from recorder.export import export
from recorder.info import summarize
from recorder.mcapscan import McapScan
from recorder.recovery import recover, recover_in_place
from recorder.writer import FileWriter, Recorder, write_item
from tests.recorder import samples
from tests.recorder.helpers import assert_independent_reader_agrees, recovery_events

Key = tuple[str, int, int, bytes]  # topic, log time, sequence, payload


def _write(path: Path, chunks: int = 8) -> None:
    """A finished recording of ``chunks`` flushed chunks; the first holds only /imu/raw,
    so its channel is the only one declared in chunk 0 (the writer declares a channel in
    the chunk of its first message)."""
    raw_only = [samples.kill_item(i, 10**9 + i * 10**6) for i in range(0, 200, 4)]
    rest = [samples.kill_item(i, 10**9 + i * 10**6) for i in range(200, 200 + 60 * (chunks - 1))]
    with open(path, "wb") as f:
        w = FileWriter(
            f,
            to_utc=lambda ns: samples.UTC0 + ns,
            metadata={"config": {"k": "v"}},
            attachments={"a.toml": b"x=1"},
        )
        for item in raw_only:
            write_item(w, item)
        w.flush()
        for n, item in enumerate(rest):
            write_item(w, item)
            if (n + 1) % 60 == 0:
                w.flush()
        w.finish()


def _unfinished(finished: Path, path: Path) -> Path:
    """``finished`` as a killed writer would have left it after its last flush: the
    same data section, without DataEnd, summary and footer."""
    path.write_bytes(finished.read_bytes()[: _summary_start(finished) - 13])  # 13: DataEnd
    return path


def _summary_start(finished: Path) -> int:
    data = finished.read_bytes()
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 20)  # in the footer
    return int(summary_start)


def _chunks(finished: Path) -> list[ChunkIndex]:
    with open(finished, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


def _keys(path: Path) -> list[Key]:
    """Every message as the official reader reads it (the file must be finished), sorted
    (the order of a copy is checked elsewhere: test_recovery)."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        return sorted(
            (channel.topic, m.log_time, m.sequence, m.data)
            for _, channel, m in reader.iter_messages(log_time_order=False)
        )


def _without(finished: Path, lost: list[ChunkIndex]) -> list[Key]:
    """The messages of ``finished`` less those of the chunks ``lost``, sorted; each chunk
    taken apart by the official reader."""
    keys: list[Key] = []
    with open(finished, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        for index in summary.chunk_indexes:
            if index in lost:
                continue
            f.seek(index.chunk_start_offset + 9)  # the record's opcode and length
            chunk = Chunk.read(ReadDataStream(f))
            keys += [
                (summary.channels[m.channel_id].topic, m.log_time, m.sequence, m.data)
                for m in breakup_chunk(chunk, validate_crc=True)
                if isinstance(m, Message)
            ]
    return sorted(keys)


def _damage(src: Path, dst: Path, offset: int, zeros: int = 0) -> None:
    data = bytearray(src.read_bytes())
    if zeros:
        data[offset : offset + zeros] = bytes(zeros)
    else:
        data[offset] ^= 0x5A
    dst.write_bytes(bytes(data))


@pytest.fixture
def intact(tmp_path: Path) -> Path:
    path = tmp_path / "intact.mcap"
    _write(path)
    return path


def test_bad_chunk_with_the_channel_records_finished_file(intact: Path, tmp_path: Path) -> None:
    """Chunk 0 declares /imu/raw and fails its CRC: the summary still has the channel,
    so every later /imu/raw message is recovered, exported and listed by its topic."""
    chunks = _chunks(intact)
    bad = tmp_path / "bad.mcap"
    _damage(intact, bad, chunks[0].chunk_start_offset + chunks[0].chunk_length // 2)
    out = tmp_path / "out.mcap"
    report = recover(bad, out)
    expected = _without(intact, chunks[:1])
    assert _keys(out) == expected
    assert any(k[0] == "/imu/raw" for k in expected)
    assert report.messages == len(expected) and report.dropped_messages == 0
    assert report.skipped_chunks == 1 and not report.complete
    assert_independent_reader_agrees(out)
    s = summarize(bad)
    assert s.finished and s.stopped_at is None and s.skipped_chunks == 1
    assert {c.topic: c.messages for c in s.channels}["/imu/raw"] == sum(
        k[0] == "/imu/raw" for k in expected
    )
    assert not any(c.topic.startswith("<channel") for c in s.channels)
    csv = export(bad, "csv")
    assert csv == export(out, "csv") and "/pose" in csv and "/gps/fix" in csv


def test_in_place_recovery_keeps_a_damaged_original(intact: Path, tmp_path: Path) -> None:
    """``--in-place`` on a file it cannot copy whole: the copy takes the name, the source
    is kept, byte for byte, as NAME.damaged (never deleted)."""
    chunks = _chunks(intact)
    drive = tmp_path / "drive.mcap"
    _damage(intact, drive, chunks[3].chunk_start_offset + chunks[3].chunk_length // 2)
    damaged_bytes = drive.read_bytes()
    assert memsnav(["recover", str(drive), "--in-place"]) == 0
    assert (tmp_path / "drive.mcap.damaged").read_bytes() == damaged_bytes
    assert _keys(drive) == _without(intact, chunks[3:4])
    # a second damaged copy under the same name does not overwrite the first original
    _damage(intact, drive, chunks[5].chunk_start_offset + chunks[5].chunk_length // 2)
    report = recover_in_place(drive)
    assert report.kept_original == str(tmp_path / "drive.mcap.damaged.1")
    assert (tmp_path / "drive.mcap.damaged").read_bytes() == damaged_bytes


def test_cut_off_tail_alone_is_replaced_in_place(intact: Path, tmp_path: Path) -> None:
    """A file cut inside its last chunk (a crash) or ending in zeros (a power cut after the
    size grew) loses nothing a reader could have: replaced, no NAME.damaged."""
    chunks = _chunks(intact)
    unfinished = _unfinished(intact, tmp_path / "unfinished.mcap")
    data = unfinished.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: chunks[6].chunk_start_offset + 100])
    zero_tail = tmp_path / "zeros.mcap"
    zero_tail.write_bytes(data + bytes(8192))
    for path, lost in ((cut, chunks[6:]), (zero_tail, [])):
        report = recover_in_place(path)
        assert report.complete and report.kept_original is None, report
        assert report.stopped_at is not None and report.stopped_at.startswith("EOFError")
        assert _keys(path) == _without(intact, lost)
    assert sorted(p.name for p in tmp_path.glob("*.damaged*")) == []


def test_bad_chunk_with_the_channel_records_unfinished_file(intact: Path, tmp_path: Path) -> None:
    """No summary to fall back on: the later messages of the channel declared only in the
    bad chunk cannot be recovered; they are counted, the rest is copied, and the start-up
    recovery keeps the original."""
    chunks = _chunks(intact)
    unfinished = _unfinished(intact, tmp_path / "unfinished.mcap")
    left = tmp_path / "memsnav-20200101T000000.000Z-0000.mcap"
    _damage(unfinished, left, chunks[0].chunk_start_offset + chunks[0].chunk_length // 2)
    damaged_bytes = left.read_bytes()
    expected = _without(intact, chunks[:1])
    raw = [k for k in expected if k[0] == "/imu/raw"]
    report = recover(left, tmp_path / "out.mcap")
    assert report.dropped_messages == len(raw) > 0 and not report.complete
    assert _keys(tmp_path / "out.mcap") == [k for k in expected if k[0] != "/imu/raw"]

    statuses: list[dict[str, Any]] = []
    rec = Recorder(
        RecorderConfig(directory=str(tmp_path), min_free_mb=0), on_status=statuses.append
    )
    recovery_events(statuses, 1)  # start-up recovery runs beside the recording
    summary = rec.close()
    assert summary["recovered"] == [str(left)]
    (event,) = [s for s in statuses if s["event"] == "recovered"]
    assert event["complete"] is False and event["dropped_messages"] == len(raw)
    assert event["kept_original"] == str(tmp_path / (left.name + ".damaged"))
    assert Path(event["kept_original"]).read_bytes() == damaged_bytes
    assert _keys(left) == [k for k in expected if k[0] != "/imu/raw"]


def test_bad_message_index_finished_file(intact: Path, tmp_path: Path) -> None:
    """A damaged length in a record between the chunks (a MessageIndex) costs nothing in
    a finished file: the chunks are found through the summary's chunk index."""
    chunks = _chunks(intact)
    bad = tmp_path / "bad.mcap"
    index_at = min(chunks[1].message_index_offsets.values())
    _damage(intact, bad, index_at + 2)  # the second byte of the record's length
    s = summarize(bad)
    assert s.finished and s.stopped_at is None and s.messages == len(_keys(intact))
    assert memsnav(["info", str(bad)]) == 0
    recover(bad, tmp_path / "out.mcap")
    assert _keys(tmp_path / "out.mcap") == _keys(intact)
    assert export(bad, "csv") == export(intact, "csv")


def test_bad_message_index_unfinished_file(
    intact: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Unfinished: the walk goes on at the next whole chunk, so every message is read;
    the copy is not called complete (bytes were misread), so in place keeps the source."""
    chunks = _chunks(intact)
    unfinished = _unfinished(intact, tmp_path / "unfinished.mcap")
    bad = tmp_path / "bad.mcap"
    _damage(unfinished, bad, min(chunks[1].message_index_offsets.values()) + 2)
    report = recover(bad, tmp_path / "out.mcap")
    assert _keys(tmp_path / "out.mcap") == _keys(intact)
    assert report.damage and not report.complete
    assert memsnav(["info", str(bad)]) == 0
    assert f"messages:    {len(_keys(intact))} in 8 chunks" in capsys.readouterr().out
    assert recover_in_place(bad).kept_original == str(bad) + ".damaged"
    assert _keys(bad) == _keys(intact)


@pytest.mark.parametrize("finish", [True, False])
def test_zeroed_page(intact: Path, tmp_path: Path, finish: bool) -> None:
    """A 4 KiB page of zeros (a power cut with fsync off) over the start of chunk 3:
    only the chunks it touches are lost, not those after it."""
    chunks = _chunks(intact)
    page = chunks[3].chunk_start_offset // 4096 * 4096
    touched = [
        c
        for c in chunks
        if c.chunk_start_offset < page + 4096 and page < c.chunk_start_offset + c.chunk_length
    ]
    assert chunks[0] not in touched and chunks[-1] not in touched
    src = intact if finish else _unfinished(intact, tmp_path / "src.mcap")
    bad = tmp_path / "bad.mcap"
    _damage(src, bad, page, zeros=4096)
    report = recover(bad, tmp_path / "out.mcap")
    assert _keys(tmp_path / "out.mcap") == _without(intact, touched)
    assert not report.complete
    if finish:  # each chunk the page touched is counted, even one left with no header
        assert report.skipped_chunks == len(touched) == 2
    else:  # one cut short, then the walk searched past the zeros for the next chunk
        assert report.skipped_chunks == 1 and report.skipped_bytes > 0


@pytest.mark.parametrize("finish", [True, False])
def test_zeroed_chunk_fields_are_a_bad_chunk(intact: Path, tmp_path: Path, finish: bool) -> None:
    """Zeros over a chunk's fields, its opcode and length intact: all zero, the fields
    describe an empty chunk with no CRC; it is a bad chunk, not a chunk of no messages."""
    chunks = _chunks(intact)
    src = intact if finish else _unfinished(intact, tmp_path / "src.mcap")
    bad = tmp_path / "bad.mcap"
    _damage(src, bad, chunks[4].chunk_start_offset + 9, zeros=200)
    report = recover(bad, tmp_path / "out.mcap")
    assert _keys(tmp_path / "out.mcap") == _without(intact, chunks[4:5])
    assert report.skipped_chunks == 1 and not report.complete


def test_chunk_with_a_damaged_opcode_is_still_read(intact: Path, tmp_path: Path) -> None:
    """The opcode byte of a chunk flipped: its CRC-checked contents are still read (the
    walk must not skip it as a record of another kind), and the damage is reported."""
    chunks = _chunks(intact)
    unfinished = _unfinished(intact, tmp_path / "unfinished.mcap")
    for mask in (0x5A, 0x01, 0x02, 0x03):  # unknown opcode, MessageIndex, Channel, Message
        bad = tmp_path / f"bad-{mask}.mcap"
        data = bytearray(unfinished.read_bytes())
        data[chunks[4].chunk_start_offset] ^= mask
        bad.write_bytes(bytes(data))
        report = recover(bad, tmp_path / "out.mcap")
        assert _keys(tmp_path / "out.mcap") == _keys(intact), mask
        assert not report.complete


def test_damaged_summary_falls_back_to_the_walk(intact: Path, tmp_path: Path) -> None:
    """A bad byte in the summary (its CRC fails): the file is walked as an unfinished
    one would be, and nothing is lost."""
    bad = tmp_path / "bad.mcap"
    _damage(intact, bad, _summary_start(intact) + 40)
    with open(bad, "rb") as f:
        scan = McapScan(f)
        assert len(list(scan.messages())) == len(_keys(intact))
    assert scan.summary_error == "ValueError: summary CRC mismatch" and not scan.indexed
    assert scan.footer and not scan.damaged
    report = recover_in_place(bad)
    assert report.complete and _keys(bad) == _keys(intact)


def test_finished_file_read_through_its_index_as_the_walk_reads_it(
    intact: Path, tmp_path: Path
) -> None:
    """The same messages, channels, metadata and attachments, in the same order, through
    the summary (finished) as through the walk (the same data section, unfinished)."""
    unfinished = _unfinished(intact, tmp_path / "unfinished.mcap")
    results = []
    for path in (intact, unfinished):
        with open(path, "rb") as f:
            scan = McapScan(f)
            next(scan.messages())
            metadata_at_first = [m.name for m in scan.metadata]
        with open(path, "rb") as f:
            scan = McapScan(f)
            messages = list(scan.messages(lambda c: c.topic != "/pose/local"))
        results.append((messages, scan.channels, scan.metadata, scan.attachments, scan.header))
        assert metadata_at_first == ["memsnav", "config"]  # before the first message
        assert scan.indexed is (path == intact) and not scan.damaged
    assert results[0] == results[1]
    assert len(results[0][0]) == sum(k[0] != "/pose/local" for k in _keys(intact))
