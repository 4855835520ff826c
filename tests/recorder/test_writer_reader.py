"""Write every kind of message, read it back identical; the independent reader agrees."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from drivers.records import ClockState, PpsEdge, RawChunk, TruthState
from fusion.pose import Pose
from recorder.config import RecorderConfig
from recorder.mcapscan import McapScan, is_finished
from recorder.reader import read_messages
from recorder.writer import Recorder, write_file, write_item
from tests.recorder import samples
from tests.recorder.helpers import (
    assert_independent_reader_agrees,
    assert_independent_reader_agrees_all,
)


def _expected_topic(item: object) -> str:
    if isinstance(item, RawChunk):
        return f"/{item.port}/raw"
    if isinstance(item, PpsEdge):
        return "/pps"
    if isinstance(item, ClockState):
        return "/clock"
    if isinstance(item, Pose):
        return "/pose"
    if isinstance(item, TruthState):
        return "/truth"
    raise AssertionError(item)


def test_every_record_type_round_trips(tmp_path: Path) -> None:
    items = [it for seed in range(20) for it in samples.every_kind(10**9 * (seed + 1), seed)]
    path = tmp_path / "all.mcap"
    write_file(path, items, to_utc=lambda ns: samples.UTC0 + ns)
    assert is_finished(path)
    own = [
        m
        for m in read_messages(path)
        if not m.topic.endswith("/location") and m.topic not in ("/pose/local", "/tf")
    ]
    assert len(own) == len(items)
    for m, item in zip(own, items, strict=True):
        if isinstance(item, tuple):
            assert m.record == item[1]
            assert m.topic.startswith(f"/{item[0]}/")
            assert m.log_time_ns == samples.UTC0 + item[1].stamp.arrival_ns
            expected_pub = item[1].stamp.time_ns or m.log_time_ns
            assert m.publish_time_ns == expected_pub
        else:
            assert m.record == item
            assert m.topic == _expected_topic(item)
    assert_independent_reader_agrees(path)


def test_foxglove_views_and_filters(tmp_path: Path) -> None:
    items = samples.every_kind(5 * 10**9, seed=3)
    path = tmp_path / "v.mcap"
    write_file(path, items, to_utc=lambda ns: samples.UTC0 + ns)
    pose = next(i for i in items if isinstance(i, Pose))
    views = {m.topic: m.record for m in read_messages(path, topics=["/pose/location", "/tf"])}
    assert set(views) == {"/pose/location", "/tf"}
    assert views["/pose/location"].latitude == pytest.approx(57.29577951308232 * pose.lat_rad)
    assert views["/tf"].translation.x == pose.east_m  # ENU
    # time filter: start inclusive, end exclusive, on log time
    all_msgs = list(read_messages(path))
    t = sorted({m.log_time_ns for m in all_msgs})
    window = list(read_messages(path, start_ns=t[2], end_ns=t[5]))
    assert window and all(t[2] <= m.log_time_ns < t[5] for m in window)
    assert len(window) == sum(1 for m in all_msgs if t[2] <= m.log_time_ns < t[5])


def test_metadata_and_config_attachment(tmp_path: Path) -> None:
    cfg = b"[recorder]\ndirectory = 'x'\n"
    cfg_dir = tmp_path / "rec"
    rec = Recorder(
        RecorderConfig(directory=str(cfg_dir), min_free_mb=0),
        metadata={"device.imu": {"serial": "0123", "firmware": "v1.2"}, "sensor_model": {"a": "1"}},
        attachments={"memsnav.toml": cfg},
    )
    rec.write_raw(RawChunk("imu", time.monotonic_ns(), b"abc"))
    summary = rec.close()
    (path,) = summary["files"]
    with open(path, "rb") as f:
        scan = McapScan(f)
        list(scan.messages())
    names = [m.name for m in scan.metadata]
    assert names[:3] == ["memsnav", "device.imu", "sensor_model"]
    assert scan.metadata[0].metadata["software_version"]
    assert scan.metadata[1].metadata == {"serial": "0123", "firmware": "v1.2"}
    assert [(a.name, a.data) for a in scan.attachments] == [("memsnav.toml", cfg)]
    report = assert_independent_reader_agrees(path)
    assert report["attachments"] == ["memsnav.toml"]
    assert "device.imu" in report["metadata"]


def test_recorder_normal_file(tmp_path: Path) -> None:
    statuses: list[dict[str, object]] = []
    rec = Recorder(
        RecorderConfig(directory=str(tmp_path), min_free_mb=0, flush_interval_s=0.05),
        on_status=statuses.append,
    )
    t0 = time.monotonic_ns()
    written = []
    for i in range(2000):
        item = samples.kill_item(i, t0 + i * 1000)
        written.append(item)
        write_item(rec, item)
    rec.write_status({"daemon": "ok"})
    rec.write_log(30, "memsnav.test", "a warning", time.time_ns())
    summary = rec.close()
    assert summary["dropped"] == 0
    assert summary["errors"] == []
    (path,) = summary["files"]
    assert Path(path).name.startswith("memsnav-") and is_finished(path)
    events = [s["event"] for s in statuses]
    assert events == ["file_opened", "file_closed", "closed"]
    logs = [m.record for m in read_messages(path, topics=["/log"])]
    assert logs[0]["message"] == "a warning" and logs[0]["level"] == 30
    status = [m.record for m in read_messages(path, topics=["/status"])]
    assert {"daemon": "ok"} in status
    from tests.recorder.helpers import primary_items

    assert primary_items(path) == written
    report = assert_independent_reader_agrees(path)
    assert summary["messages_by_topic"] == {t: c["messages"] for t, c in report["channels"].items()}


def test_rotation_by_size_and_duration_and_on_request(tmp_path: Path) -> None:
    cfg = RecorderConfig(
        directory=str(tmp_path),
        min_free_mb=0,
        flush_interval_s=0.02,
        rotate_size_mb=0.02,  # ~20 kB
        rotate_duration_s=0.3,
    )
    rec = Recorder(cfg)
    t0 = time.monotonic_ns()
    written = []
    for i in range(1500):
        item = samples.kill_item(i, t0 + i * 1000)
        written.append(item)
        write_item(rec, item)
        if i % 100 == 0:
            time.sleep(0.01)
        if i == 750:
            rec.rotate()
    time.sleep(0.4)  # an idle file: rotated by duration
    rec.write_raw(RawChunk("imu", time.monotonic_ns(), b"last"))
    summary = rec.close()
    files = summary["files"]
    assert len(files) >= 4
    assert files == sorted(files)  # names sort in time order
    assert sorted(Path(p).name for p in tmp_path.glob("*.mcap")) == [Path(p).name for p in files]
    from tests.recorder.helpers import primary_items

    together = [it for p in files for it in primary_items(p)]
    assert together == [*written, RawChunk("imu", together[-1].arrival_ns, b"last")]
    assert all(is_finished(p) for p in files)
    assert_independent_reader_agrees_all(files)


def test_time_window_by_index_equals_linear_pass(tmp_path: Path) -> None:
    path = tmp_path / "many-chunks.mcap"
    items = [samples.kill_item(i, 10**9 + i * 10**6) for i in range(3000)]
    with open(path, "wb") as f:
        from recorder.writer import FileWriter

        w = FileWriter(f, to_utc=lambda ns: samples.UTC0 + ns, chunk_size=4096)
        for item in items:
            write_item(w, item)
        w.finish()
    everything = list(read_messages(path))
    t0, t1 = samples.UTC0 + 10**9 + 1000 * 10**6, samples.UTC0 + 10**9 + 1500 * 10**6
    for topics in (None, ["/imu/imu", "/pose"]):
        window = list(read_messages(path, topics=topics, start_ns=t0, end_ns=t1))
        linear = [
            m
            for m in everything
            if t0 <= m.log_time_ns < t1 and (topics is None or m.topic in topics)
        ]
        assert [_comparable(m) for m in window] == [_comparable(m) for m in linear]
        assert len(window) > 100


def _comparable(m: object) -> object:
    """Protobuf views decode to classes of per-file pools: compare those by their bytes."""
    record = m.record  # type: ignore[attr-defined]
    if hasattr(record, "SerializeToString"):
        record = record.SerializeToString()
    return (m.topic, m.log_time_ns, m.publish_time_ns, record)  # type: ignore[attr-defined]


def test_file_names_sort_in_order_when_the_clock_steps_back(tmp_path: Path) -> None:
    offset = [time.time_ns() - time.monotonic_ns()]
    rec = Recorder(
        RecorderConfig(directory=str(tmp_path), min_free_mb=0),
        to_utc=lambda ns: ns + offset[0],
    )
    for step in range(3):
        rec.write_raw(RawChunk("gps", time.monotonic_ns(), bytes([step])))
        offset[0] -= 200 * 86400 * 10**9  # GPS lock corrects a host clock months ahead
        rec.rotate()
    files = rec.close()["files"]
    assert len(files) == 4 and files == sorted(files)
    from tests.recorder.helpers import primary_items

    assert [x.data for f in files for x in primary_items(f)] == [b"\x00", b"\x01", b"\x02"]


def test_log_handler_records_the_daemon_log(tmp_path: Path) -> None:
    import logging

    from recorder.writer import LogHandler

    rec = Recorder(RecorderConfig(directory=str(tmp_path), min_free_mb=0))
    logger = logging.getLogger("memsnav.test.loghandler")
    handler = LogHandler(rec)
    logger.addHandler(handler)
    try:
        logger.warning("disk at %d %%", 93)
        logger.debug("not recorded: below INFO")
    finally:
        logger.removeHandler(handler)
    (path,) = rec.close()["files"]
    logs = [m.record for m in read_messages(path, topics=["/log"])]
    assert [(x["level"], x["name"], x["message"]) for x in logs] == [
        (logging.WARNING, "memsnav.test.loghandler", "disk at 93 %")
    ]


def test_metadata_learned_later_goes_into_this_and_later_files(tmp_path: Path) -> None:
    rec = Recorder(RecorderConfig(directory=str(tmp_path), min_free_mb=0))
    rec.write_raw(RawChunk("imu", time.monotonic_ns(), b"a"))
    rec.set_metadata("device.imu", {"serial": "0042", "firmware": "RGA300CA v2"})
    rec.rotate()
    rec.write_raw(RawChunk("imu", time.monotonic_ns(), b"b"))
    files = rec.close()["files"]
    assert len(files) == 2
    for path in files:
        with open(path, "rb") as f:
            scan = McapScan(f)
            list(scan.messages())
        tables = {m.name: m.metadata for m in scan.metadata}
        assert tables["device.imu"] == {"serial": "0042", "firmware": "RGA300CA v2"}
    assert_independent_reader_agrees_all(files)


def test_a_tool_file_appears_only_when_finished(tmp_path: Path) -> None:
    """write_file (simulate, import): a run that fails half way, or whose counts keep_if
    refuses, leaves what the path held before, and no partial file."""
    path = tmp_path / "drive.mcap"
    items = [it for seed in range(3) for it in samples.every_kind(10**9 * (seed + 1), seed)]
    write_file(path, items, to_utc=lambda ns: samples.UTC0 + ns)
    before = path.read_bytes()

    def failing() -> Iterator[object]:
        yield from items[:5]
        raise OSError("the disk is gone")

    with pytest.raises(OSError, match="disk"):
        write_file(path, failing(), to_utc=lambda ns: samples.UTC0 + ns)  # type: ignore[arg-type]
    counts = write_file(
        path, items[:5], to_utc=lambda ns: samples.UTC0 + ns, keep_if=lambda c: False
    )
    assert sum(counts.values()) >= 5  # it was written, then refused
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["drive.mcap"]
