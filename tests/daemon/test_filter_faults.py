"""A filter fault never costs a sample: the live daemon on ptys with failing navigators.

The simulator drives ``memsnav run``'s daemon (tests/daemon/faulty_daemon.py: the same
daemon, its filter stage given navigators from a factory) over pseudo-terminals with
PPS, a real mosquitto takes its MQTT.  The first navigator raises from its 31st pose on
(the ``ValueError`` a square root of a negative variance raised), the second returns a
NaN pose from its 31st on, the ones after are sound.  The subscriber sees the last good
pose again marked ``invalid`` at each fault, then the fresh navigator's poses marked
``reset`` for a second.  Before the filter stage, a
navigator whose ``pose()`` raised from its 101st call on left 152 of 1,208 IMU samples
of a 25 s drive recorded, with 10 tracebacks: the exception escaped through the IMU's
device session, which the supervisor restarted with a growing delay.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from fusion.pose import Pose
from recorder.reader import read_messages
from replay.sim.devices import DeviceStreams, device_streams
from replay.sim.live import LiveSimulator
from replay.sim.sensors import GpsModel, simulate_drive
from replay.sim.trajectory import paper_drive
from tests.daemon.test_end_to_end import SAMPLE_TYPES, Subscriber, daemon_config
from tests.support.broker import broker_at

AFTER = 30  # sound poses of each faulty navigator (3 s at 10 Hz)


@dataclass
class Run:
    streams: DeviceStreams
    sent: dict[str, int]
    returncode: int
    log: str
    subscriber: Subscriber
    mcaps: list[Path]
    summary: dict[str, Any]


def _streams(seed: int = 6) -> DeviceStreams:
    trajectory = paper_drive(seed, duration_s=22.0, static_start_s=12.0, static_end_s=2.0)
    white_gps = GpsModel(horizontal_sigma_m=0.0, white_sigma_m=2.0)
    return device_streams(simulate_drive(trajectory, seed=seed, gps_model=white_gps))


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    tmp = tmp_path_factory.mktemp("faults")
    streams = _streams()
    for broker in broker_at(tmp / "broker"):
        with LiveSimulator(
            streams, port_dir=tmp, pps_path=tmp / "pps.sock", start_delay_s=0.5
        ) as sim:
            config_path = tmp / "memsnav.toml"
            config_path.write_text(daemon_config(streams, sim, tmp, broker))
            subscriber = Subscriber(broker)
            sub_thread = threading.Thread(target=subscriber.run, daemon=True)
            sub_thread.start()
            summary_path = tmp / "summary.json"
            cmd = [sys.executable, "-m", "tests.daemon.faulty_daemon", str(config_path)]
            cmd += [str(summary_path), str(AFTER), "raise", "nan"]
            daemon = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
            try:
                deadline = time.monotonic() + 20
                while not subscriber.of("status"):  # the daemon is up and publishing
                    assert daemon.poll() is None, daemon.stderr.read() if daemon.stderr else ""
                    assert time.monotonic() < deadline, "no status from the daemon"
                    time.sleep(0.05)
                sim.start()
                assert sim.wait(timeout=streams.drive.trajectory.duration_s + 15)
                assert sim.error is None
                time.sleep(1.0)  # the last bytes through the pipeline
                assert daemon.poll() is None, "the daemon died"
                daemon.terminate()
                returncode = daemon.wait(timeout=15)
                time.sleep(0.5)  # the last status reaches the subscriber
            finally:
                if daemon.poll() is None:
                    daemon.kill()
                    daemon.wait()
                subscriber.stop.set()
                sub_thread.join(5)
            yield Run(
                streams=streams,
                sent=dict(sim.sent),
                returncode=returncode,
                log=daemon.stderr.read() if daemon.stderr else "",
                subscriber=subscriber,
                mcaps=sorted((tmp / "rec").glob("*.mcap")),
                summary=json.loads(summary_path.read_text()) if summary_path.exists() else {},
            )


def test_every_sample_sent_is_recorded(run: Run) -> None:
    assert run.returncode == 0, run.log[-3000:]
    assert "Traceback" not in run.log, run.log[-3000:]
    counts: Counter[str] = Counter()
    for path in run.mcaps:
        for message in read_messages(path):
            for port, kind in SAMPLE_TYPES.items():
                if message.topic.startswith(f"/{port}/") and isinstance(message.record, kind):
                    counts[port] += 1
    assert run.sent["imu"] > 1000
    assert dict(counts) == {port: run.sent[port] for port in SAMPLE_TYPES}, run.sent
    # and no device session was restarted by an exception
    tasks = next(s for s in reversed(run.subscriber.of("status")) if "tasks" in s)["tasks"]
    assert all(t["restarts"] == 0 for t in tasks.values()), tasks


def test_status_counts_the_faults_and_the_log_tells_each_once(run: Run) -> None:
    statuses = [s for s in run.subscriber.of("status") if "filter" in s]
    last = statuses[-1]["filter"]
    assert last["faults"] == 2 and last["reinits"] == 2, last
    assert last["faults_by_step"] == {"non_finite": 1, "pose": 1}
    assert str(last["last_fault"]).startswith("non_finite")
    assert last["integrity"]["invalid"] == 2 and last["integrity"]["reset"] > 10
    assert run.summary["pipeline"]["filter"]["faults"] == 2
    recorded = [m.record for p in run.mcaps for m in read_messages(p, topics=["/status"])]
    assert recorded and any(
        isinstance(s, dict) and s.get("filter", {}).get("faults") == 2 for s in recorded
    )
    assert run.log.count("filter fault in pose (ValueError: math domain error)") == 1
    assert run.log.count("filter fault in non_finite") == 1


def test_poses_go_on_after_each_reinitialisation(run: Run) -> None:
    poses = run.subscriber.of("pose")
    times = [p["time_ns"] for p in poses]
    restarts = [i for i in range(1, len(times)) if times[i] - times[i - 1] > 500_000_000]
    assert len(restarts) == 2, restarts  # a gap while each fresh navigator starts
    first, second = restarts
    # each faulty navigator's good poses, then its last one again marked "invalid"
    assert first == AFTER + 1 and second - first == AFTER + 1
    integrity = [p["integrity"] for p in poses]
    assert integrity[first - 1] == integrity[second - 1] == "invalid"
    assert integrity.count("invalid") == 2
    assert integrity[first] == integrity[second] == "reset"  # a fresh navigator's first second
    assert integrity[-1] == "ok"
    assert len(poses) - second > 20  # the third navigator: 2 s and more of poses
    recorded = [m.record for p in run.mcaps for m in read_messages(p, topics=["/pose"])]
    assert len(recorded) == len(poses)
    assert all(
        isinstance(p, Pose) and math.isfinite(p.lat_rad + p.north_m + p.sigma_vel_n)
        for p in recorded
    )
