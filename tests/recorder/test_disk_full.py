"""Write errors and full disks: recording stops cleanly or falls back; nothing crashes."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from drivers.records import RawChunk
from recorder.config import RecorderConfig
from recorder.mcapscan import is_finished
from recorder.reader import read_messages
from recorder.recovery import recover
from recorder.writer import Recorder
from tests.recorder.helpers import key_of, our_counts, primary_items
from tests.recorder.samples import kill_item
from tests.support.mcapjs import channel_counts, read_mcaps

REPO = Path(__file__).resolve().parents[2]
EFBIG = 27
MARGIN_NS = 250_000_000  # 5 flush intervals of the child


def _child(directory: Path, limit: int, fallback: Path | None = None) -> dict[str, Any]:
    args = [sys.executable, "-m", "tests.recorder.diskfull_child", str(directory), str(limit)]
    if fallback is not None:
        args.append(str(fallback))
    proc = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr  # no crash
    result: dict[str, Any] = json.loads(proc.stdout)
    return result


def _check_prefix_intact(file: Path, tmp: Path, logged: list[list[int]], before_ns: int) -> int:
    out = tmp / (file.stem + "-recovered.mcap")
    recover(file, out)
    expected = [kill_item(i, arrival) for i, arrival in logged]
    got = primary_items(out)
    assert got == expected[: len(got)]  # identical, in order, no holes
    early = [
        key_of(x) for (i, arrival), x in zip(logged, expected, strict=True) if arrival < before_ns
    ]
    assert {key_of(x) for x in got} >= set(early)
    # the independent reader: the cut file by its stream reader, the recovered one indexed
    cut, rebuilt = read_mcaps([file, out])
    assert cut["mode"] == "stream" and channel_counts(cut) == our_counts(file)
    assert rebuilt["mode"] == "indexed" and channel_counts(rebuilt) == our_counts(out)
    return len(got)


def _recorded_by_topic(files: list[str], tmp: Path) -> Counter[str]:
    """Messages per topic in ``files`` as read back (an unfinished one recovered first)."""
    counts: Counter[str] = Counter()
    for i, name in enumerate(files):
        path = Path(name)
        if not path.exists():
            continue
        if not is_finished(path):
            path = tmp / f"recovered-{i}.mcap"
            recover(name, path)
        counts.update(m.topic for m in read_messages(path))
    return counts


def test_a_file_size_limit_ends_each_file_and_recording_goes_on(tmp_path: Path) -> None:
    # before: the first EFBIG stopped recording for the rest of the run
    rec_dir = tmp_path / "rec"
    result = _child(rec_dir, limit=120_000)
    events = [s["event"] for s in result["statuses"]]
    assert events[:3] == ["file_opened", "error", "file_opened"]
    error = result["statuses"][1]
    assert error["errno"] == EFBIG and "File too large" in error["error"]
    summary = result["summary"]
    assert summary["state"] == "closed" and summary["errors"]
    assert summary["dropped_not_recording"] == 0
    files = sorted(rec_dir.glob("*.mcap"))
    assert len(files) >= 3 and files == [Path(f) for f in summary["files"]]
    n = _check_prefix_intact(files[0], tmp_path, result["logged"], error["mono_ns"] - MARGIN_NS)
    assert n > 100
    # every item written is in a file, or counted as lost with its topic: the sum is exact
    recorded = _recorded_by_topic(summary["files"], tmp_path)
    sent = Counter(_topic(kill_item(i, a)) for i, a in result["logged"])
    for topic, n_sent in sent.items():
        assert recorded[topic] + summary["dropped_by_topic"].get(topic, 0) == n_sent, topic
    # in order, no item twice
    keys = [key_of(x) for f in summary["files"] for x in _items(f, tmp_path)]
    logged_keys = [key_of(kill_item(i, a)) for i, a in result["logged"]]
    position = {k: j for j, k in enumerate(logged_keys)}
    assert [position[k] for k in keys] == sorted({position[k] for k in keys})


def _topic(item: object) -> str:
    if isinstance(item, RawChunk):
        return "/imu/raw"
    if isinstance(item, tuple):
        return "/imu/imu" if item[0] == "imu" else "/gps/fix"
    return "/pose"


def _items(name: str, tmp: Path) -> list[object]:
    path = Path(name)
    if not is_finished(path):
        path = tmp / (path.stem + "-items.mcap")
        recover(name, path)
    return primary_items(path)


def test_unwritable_directory_falls_back(tmp_path: Path) -> None:
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a file where the directory should be")
    statuses: list[dict[str, Any]] = []
    rec = Recorder(
        RecorderConfig(
            directory=str(blocker / "rec"), fallback_directory=str(tmp_path / "fb"), min_free_mb=0
        ),
        on_status=statuses.append,
    )
    rec.write_raw(RawChunk("gps", time.monotonic_ns(), b"$GP"))
    summary = rec.close()
    assert [s["event"] for s in statuses[:3]] == ["error", "fallback", "file_opened"]
    (path,) = summary["files"]
    assert path.startswith(str(tmp_path / "fb"))
    assert [x.data for x in primary_items(path)] == [b"$GP"]


def test_min_free_space_guard(tmp_path: Path) -> None:
    statuses: list[dict[str, Any]] = []
    rec = Recorder(
        RecorderConfig(directory=str(tmp_path), min_free_mb=1e12), on_status=statuses.append
    )
    rec.write_raw(RawChunk("gps", time.monotonic_ns(), b"x"))
    summary = rec.close()
    assert [s["event"] for s in statuses[:2]] == ["low_disk_space", "retrying"]
    assert not statuses[1]["recording"]
    # the chunk (and the reports, if made before the stop) waited in the queue for a
    # file that never came: counted at the stop
    assert summary["files"] == [] and summary["dropped_by_topic"]["/gps/raw"] == 1
    assert summary["dropped_not_recording"] == sum(summary["dropped_by_topic"].values())
    assert not list(tmp_path.glob("*.mcap"))


def test_queue_overflow_is_counted_and_reported(tmp_path: Path) -> None:
    statuses: list[dict[str, Any]] = []
    rec = Recorder(
        RecorderConfig(directory=str(tmp_path), min_free_mb=0, queue_size=5, flush_interval_s=0.01),
        on_status=statuses.append,
    )
    t0 = time.monotonic_ns()
    for i in range(5000):
        rec.write_raw(RawChunk("imu", t0 + i, b"x" * 100))
    time.sleep(0.05)
    summary = rec.close()
    assert summary["dropped_queue_full"] > 0
    # dropped while the first file was still being opened, or while the writer fell
    # behind: each counted with its reason and its topic
    dropped = summary["dropped_by_topic"]["/imu/raw"]
    assert summary["messages_by_topic"]["/imu/raw"] + dropped == 5000
    assert any(s["event"] == "dropped" for s in statuses)


def test_no_drops_at_design_rates(tmp_path: Path) -> None:
    """IMU 100 Hz (raw + decoded), compass 8 Hz, GPS 5 Hz, poses 100 Hz, for 1.5 s."""
    rec = Recorder(RecorderConfig(directory=str(tmp_path), min_free_mb=0))
    start = time.monotonic()
    i = 0
    while time.monotonic() - start < 1.5:
        now = time.monotonic_ns()
        item = kill_item(4 * i + 1, now)
        rec.write_raw(RawChunk("imu", now, b"\xaa\x55" + bytes(22)))
        rec.write_record(*item)
        rec.write_pose(kill_item(4 * i + 3, now))
        if i % 12 == 0:
            rec.write_raw(RawChunk("compass", now, b"$12.3,4.5,-6.7\r\n"))
        if i % 20 == 0:
            rec.write_record(*kill_item(4 * i + 2, now))
        i += 1
        time.sleep(0.01)
    summary = rec.close()
    # The writer keeps up: nothing dropped, and the queue never held half of the run's
    # input (a loaded CI machine holds the writer thread off for a few 100 ms, ~150
    # items of ~470; a writer slower than half the input rate ends above half).
    assert summary["dropped"] == 0
    assert summary["queue_high_water"] < summary["items_written"] // 2


def test_malformed_item_is_rejected_and_recording_goes_on(tmp_path: Path) -> None:
    rec = Recorder(RecorderConfig(directory=str(tmp_path), min_free_mb=0))
    rec.write_raw(RawChunk("pose", time.monotonic_ns(), b"reserved port name"))
    rec.write_raw(RawChunk("gps", time.monotonic_ns(), b"fine"))
    summary = rec.close()
    assert summary["rejected"] == 1 and summary["state"] == "closed"
    assert [x.data for x in primary_items(summary["files"][0])] == [b"fine"]


def _on_a_filling_tmpfs(tmp_path: Path, scenario: str) -> dict[str, Any]:
    """tests.recorder.tmpfs_child in its own mount namespace (root, as CI runs)."""
    args = ["unshare", "--mount", "--propagation", "private", sys.executable, "-m",
            "tests.recorder.tmpfs_child", str(tmp_path / "disk"), scenario]  # fmt: skip
    proc = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    result: dict[str, Any] = json.loads(proc.stdout.splitlines()[-1])
    return result


def test_a_failover_whose_finish_fails_keeps_recording_and_says_so(tmp_path: Path) -> None:
    # the low-space check finished the file on the full disk: that failure failed over
    # already, and the second failover then reported "stopped" while a file was open
    result = _on_a_filling_tmpfs(tmp_path, "low-space")
    events = [s["event"] for s in result["statuses"]]
    assert "fallback" in events and "stopped" not in events
    after = result["statuses"][events.index("fallback") :]
    assert all(s["state"] == "recording" for s in after if s["event"] != "closed")
    assert any(f["path"].startswith(str(tmp_path / "disk" / "fallback")) for f in result["files"])


def test_every_file_after_a_failed_rotation_is_finished(tmp_path: Path) -> None:
    # a rotation whose finish failed opened a second file over the fallback's first,
    # which was never finished nor closed
    result = _on_a_filling_tmpfs(tmp_path, "rotation")
    fallback = [f for f in result["files"] if "/fallback/" in f["path"]]
    assert len(fallback) > 3
    assert all(f["finished"] for f in fallback), [f for f in fallback if not f["finished"]]
    opened = [s["path"] for s in result["statuses"] if s["event"] == "file_opened"]
    closed = [s["path"] for s in result["statuses"] if s["event"] == "file_closed"]
    assert [p for p in opened if "/fallback/" in p] == [p for p in closed if "/fallback/" in p]


def test_messages_lost_at_a_write_error_are_counted(tmp_path: Path) -> None:
    result = _on_a_filling_tmpfs(tmp_path, "write-error")
    summary = result["summary"]
    assert any(s["event"] == "error" for s in result["statuses"])
    # exact: what the files hold (the abandoned one recovered) plus what is counted as
    # lost is what was sent; the chunks written before the error are not counted lost
    recorded = sum(f["by_topic"].get("/imu/raw", 0) for f in result["files"])
    dropped = summary["dropped_by_topic"].get("/imu/raw", 0)
    assert summary["lost_at_write_error"] == dropped
    assert recorded + dropped == result["sent"]


def test_a_recording_deleted_under_the_recorder_is_reported_and_recording_goes_on(
    tmp_path: Path,
) -> None:
    # writes into an unlinked file never fail: the recorder went on into it, reporting
    # nothing, until its next rotation (an hour by default)
    import shutil

    statuses: list[dict[str, Any]] = []
    rec_dir = tmp_path / "rec"
    config = RecorderConfig(directory=str(rec_dir), min_free_mb=0, flush_interval_s=0.05)
    rec = Recorder(config, on_status=statuses.append)
    for i in range(50):
        rec.write_raw(RawChunk("imu", i, b"before"))
    time.sleep(0.3)
    shutil.rmtree(rec_dir)
    time.sleep(0.3)
    for i in range(50):
        rec.write_raw(RawChunk("imu", 100 + i, b"after"))
    summary = rec.close()
    errors = [s for s in statuses if s["event"] == "error"]
    assert errors and "was deleted while recording" in errors[0]["error"]
    # the 50 chunks and the recorder's own status message of the file's opening
    assert summary["lost_at_write_error"] == 51 == summary["dropped"]
    (file,) = rec_dir.glob("*.mcap")  # the directory made again, a new file in it
    from recorder.reader import read_messages

    assert [m.record.data for m in read_messages(file, ["/imu/raw"])] == [b"after"] * 50


def test_items_queued_while_the_recorder_never_started_are_counted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # before: a recorder held up before its first file (start-up recovery of a zstd
    # bomb, now run beside the recording; here an open that hangs) ended with
    # "items_written 0, dropped 0": the queued items vanished uncounted
    import threading

    gate = threading.Event()
    monkeypatch.setattr(Recorder, "_open_anywhere", lambda self, reason: gate.wait(10))
    rec = Recorder(RecorderConfig(directory=str(tmp_path), min_free_mb=0))
    for i in range(100):
        rec.write_raw(RawChunk("imu", i, b"x"))
    summary = rec.close(timeout_s=0.3)
    gate.set()
    assert summary["items_written"] == 0 and summary["dropped_not_recording"] == 100
    assert summary["dropped_by_topic"] == {"/imu/raw": 100} and summary["dropped"] == 100
    time.sleep(0.2)  # the thread, let go, writes nothing more
    assert not list(tmp_path.glob("*.mcap"))


def test_a_bug_in_the_recorder_thread_restarts_it_and_every_item_is_counted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from recorder.writer import FileWriter

    real = FileWriter.write_raw
    calls = [0]

    def write_raw_with_a_bug(self: FileWriter, chunk: RawChunk, *args: Any) -> None:
        calls[0] += 1
        if calls[0] == 5:
            raise RuntimeError("a bug")
        real(self, chunk, *args)

    monkeypatch.setattr(FileWriter, "write_raw", write_raw_with_a_bug)
    config = RecorderConfig(directory=str(tmp_path), min_free_mb=0, flush_interval_s=0.05)
    rec = Recorder(config)
    for i in range(40):
        rec.write_raw(RawChunk("imu", time.monotonic_ns(), b"%d" % i))
        time.sleep(0.01)
    summary = rec.close()
    assert summary["internal_errors"] == 1 and summary["resumed"] == 1
    assert summary["state"] == "closed" and len(summary["files"]) == 2
    recorded = _recorded_by_topic(summary["files"], tmp_path)["/imu/raw"]
    lost = summary["dropped_by_topic"].get("/imu/raw", 0)
    assert recorded + lost + summary["rejected"] == 40 and summary["rejected"] == 1
