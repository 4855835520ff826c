"""log_time is the host clock at arrival and never goes back on a channel (issue 17).

The daemon maps monotonic arrival times to UTC by the realtime-monotonic offset of
its start (as rosbag2 does); the recorder's own /status and the /log handler take
the same clock.  Here the host's realtime clock is set back an hour in the middle
of a recording (what NTP or the GPS does to a host without a battery clock): the
wall-clock functions are replaced for that, since the machine's real clock must
not be stepped under everyone else.  The file is read by the official mcap reader.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from drivers.records import RawChunk
from recorder.config import RecorderConfig
from recorder.writer import LogHandler, Recorder, realtime_offset_to_utc

HOUR_NS = 3600 * 1_000_000_000


def test_log_time_ignores_a_step_of_the_host_clock(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = RecorderConfig(directory=str(tmp_path), min_free_mb=0, flush_interval_s=0.05)
    rec = Recorder(config, to_utc=realtime_offset_to_utc())
    logger = logging.getLogger("memsnav.test_log_time")
    logger.setLevel(logging.INFO)
    handler = LogHandler(rec)
    logger.addHandler(handler)
    real_ns, real_s = time.time_ns, time.time

    def record(n: int) -> None:
        for i in range(n):
            rec.write_raw(RawChunk("gps", time.monotonic_ns(), b"$GP%d" % i))
            rec.write_status({"i": i})
            logger.info("message %d", i)
            time.sleep(0.005)

    try:
        record(20)
        monkeypatch.setattr(time, "time_ns", lambda: real_ns() - HOUR_NS)
        monkeypatch.setattr(time, "time", lambda: real_s() - HOUR_NS / 1e9)
        record(20)
    finally:
        logger.removeHandler(handler)
        monkeypatch.undo()
    summary = rec.close()
    last: dict[str, int] = {}
    counts: dict[str, int] = {}
    with open(summary["files"][0], "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            topic = channel.topic
            assert message.log_time >= last.get(topic, 0), topic
            last[topic] = message.log_time
            counts[topic] = counts.get(topic, 0) + 1
    assert counts["/gps/raw"] == 40 and counts["/log"] >= 40 and counts["/status"] >= 40
