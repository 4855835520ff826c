"""The real daemon started beside the hostile corpus in its recording directory.

``memsnav run`` (subprocess) on ptys fed by the simulator, a real mosquitto, and every
hostile file of tests/recorder/hostile.py under the daemon's own file names (hard links:
recovery replaces or moves aside the name, never the corpus).  Start-up recovery runs
beside the recording: every IMU sample the simulator sends from its first second on is
recorded, and each unfinished hostile file is recovered or moved aside within 10 s of
the first file opening, the daemon staying under 300 MB of RSS (wait4)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from drivers.records import ImuSample
from recorder.mcapscan import is_finished
from recorder.reader import read_messages
from replay.sim.devices import device_streams
from replay.sim.live import LiveSimulator
from replay.sim.sensors import GpsModel, simulate_drive
from replay.sim.trajectory import paper_drive
from tests.daemon.test_end_to_end import _notify_listener, daemon_config
from tests.recorder import hostile
from tests.support.broker import broker_at

REPO = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def test_daemon_records_from_its_first_second_beside_hostile_files(tmp_path: Path) -> None:
    corpus = hostile.corpus(tmp_path / "corpus")
    rec = tmp_path / "rec"
    rec.mkdir()
    leftovers = {}
    for i, (name, path) in enumerate(sorted(corpus.items())):
        own = rec / f"memsnav-20200101T0000{i:02d}.000Z-0000.mcap"
        os.link(path, own)
        if not is_finished(own):
            leftovers[own] = name
    (rec / "other-tool.mcap").write_bytes(corpus["cut-third"].read_bytes())
    assert len(leftovers) >= 8
    trajectory = paper_drive(3, duration_s=3.0, static_start_s=3.0, static_end_s=1.0)
    drive = simulate_drive(trajectory, seed=3, gps_model=GpsModel(white_sigma_m=2.0))
    streams = device_streams(drive)
    for broker in broker_at(tmp_path / "broker"):
        with LiveSimulator(streams, port_dir=tmp_path, pps_path=tmp_path / "pps.sock") as sim:
            config = tmp_path / "memsnav.toml"
            config.write_text(daemon_config(streams, sim, tmp_path, broker))
            notify: list[str] = []
            stop_notify = threading.Event()
            listener = _notify_listener(tmp_path / "notify.sock", notify, stop_notify)
            env = {**os.environ, "NOTIFY_SOCKET": str(tmp_path / "notify.sock")}
            usage = tmp_path / "rusage.json"  # its RSS, measured apart from this process
            cmd = [sys.executable, "-m", "tests.support.rusage", str(usage)]
            cmd += [sys.executable, "-m", "memsnav", "run", "--config", str(config)]
            cmd += ["--summary", str(tmp_path / "summary.json")]
            errors = open(tmp_path / "stderr.txt", "wb")  # noqa: SIM115 (closed below)
            daemon = subprocess.Popen(cmd, env=env, stderr=errors, cwd=REPO)
            try:
                deadline = time.monotonic() + 60
                while not any("READY=1" in n for n in notify):
                    assert daemon.poll() is None, "the daemon died before READY=1"
                    assert time.monotonic() < deadline, "no READY=1 from the daemon"
                    time.sleep(0.05)
                sim.start()
                assert sim.wait(timeout=trajectory.duration_s + 30)
                assert sim.error is None
                time.sleep(1.0)  # the last bytes through the pipeline
                daemon.send_signal(signal.SIGTERM)  # passed on to the daemon
                daemon.wait(timeout=30)
            finally:
                if daemon.poll() is None:
                    daemon.kill()
                    daemon.wait()
                errors.close()
                stop_notify.set()
                listener.join(5)
    log = (tmp_path / "stderr.txt").read_text(errors="replace")
    measured = json.loads(usage.read_text())
    assert measured["returncode"] == 0, log[-3000:]
    assert "Traceback" not in log, log[-3000:]
    assert measured["max_rss_mb"] < 300, measured
    recording = json.loads((tmp_path / "summary.json").read_text())["recording"]
    new = [Path(f) for f in recording["files"]]
    assert new and all(f.parent == rec and f not in leftovers for f in new)
    # every IMU sample sent, from the first, is in the new recording
    imu = [m for f in new for m in read_messages(f, ["/imu/imu"])]
    assert len(imu) == sim.sent["imu"] and all(isinstance(m.record, ImuSample) for m in imu)
    assert recording["dropped"] == 0, recording
    # each unfinished hostile file recovered in place or moved aside, and said so
    handled = set(recording["recovered"]) | {
        e.split(": recovery failed")[0] for e in recording["errors"] if "recovery failed" in e
    }
    assert handled == {str(p) for p in leftovers}, (handled, recording["errors"])
    for path, name in leftovers.items():
        aside = path.with_name(path.name + ".damaged")
        assert is_finished(path) or aside.exists(), name
    assert (rec / "other-tool.mcap").read_bytes() == corpus["cut-third"].read_bytes()
    # recording first: the file opened before any recovery ended, all of which took < 10 s
    statuses = [m.record for f in new for m in read_messages(f, ["/status"])]
    events = [s for s in statuses if s.get("component") == "recorder"]
    opened = next(i for i, s in enumerate(events) if s["event"] == "file_opened")
    done = [i for i, s in enumerate(events) if s["event"] in ("recovered", "error")]
    assert done and opened < min(done), [s["event"] for s in events]
    times = [m.log_time_ns for f in new for m in read_messages(f, ["/status"])]
    ends = [times[i] for i, s in enumerate(statuses) if s.get("event") in ("recovered", "error")]
    start = times[statuses.index(events[opened])]
    assert max(ends) - start < 10e9, (max(ends) - start) / 1e9
