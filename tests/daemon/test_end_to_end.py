"""End to end: simulator on ptys -> `memsnav run` (subprocess, real config) -> real mosquitto.

One run of the simulated parking-lot drive (~25 s) with the faults injected in
sequence: garbage bursts, a device port closed and reopened, PPS removed and
restored, the broker killed and restarted, SIGHUP, then SIGTERM.  The tests
below check what a subscriber received, what the MCAP files hold, what the
status said and what systemd's notify socket was told.
"""

from __future__ import annotations

import asyncio
import fcntl
import gc
import json
import math
import os
import signal
import socket
import subprocess
import sys
import termios
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import aiomqtt
import numpy as np
import pytest

from drivers.records import CompassReading, GpsFix, ImuSample
from memsnav.mosquitto import subscribe
from recorder.reader import read_messages
from replay.sim.config import daemon_config_text
from replay.sim.devices import DeviceStreams, device_streams
from replay.sim.live import LiveSimulator
from replay.sim.sensors import GpsModel, simulate_drive
from replay.sim.trajectory import paper_drive
from tests.support.broker import Broker, broker_at

REPO = Path(__file__).resolve().parents[2]
EARTH_RADIUS_M = 6_371_000.0
SAMPLE_TYPES = {"imu": ImuSample, "gps": GpsFix, "compass": CompassReading}


def e2e_streams(seed: int = 5) -> DeviceStreams:
    trajectory = paper_drive(seed, duration_s=10.0, static_start_s=12.0, static_end_s=2.0)
    white_gps = GpsModel(horizontal_sigma_m=0.0, white_sigma_m=2.0)  # what the filter assumes
    return device_streams(simulate_drive(trajectory, seed=seed, gps_model=white_gps))


def daemon_config(streams: DeviceStreams, sim: LiveSimulator, tmp: Path, broker: Broker) -> str:
    text = daemon_config_text(
        streams,
        port_paths=sim.ports,
        pps_path=str(tmp / "pps.sock"),
        vehicle="e2e",
        reconnect_s=(0.1, 0.5),  # a 1 s unplug is back within 2 s
        extra=f"""
[mqtt]
host = "{broker.host}"
port = {broker.port}
reconnect_s = 0.5
[recorder]
directory = "{tmp / "rec"}"
flush_interval_s = 0.2
fsync = false
""",
    )
    text = text.replace(
        "[daemon]\n",
        f'[daemon]\npose_rate_hz = 10.0\nstatus_interval_s = 0.5\nlog_file = "{tmp / "log"}"\n',
    )
    text = text.replace("[filter]\n", "[filter]\ngps_position_sigma_m = 2.0\n")
    # The simulator's PPS comes from a thread of a busy test machine: USB-class jitter.
    text += "\n[timebase]\npps_tolerance_us = 5000.0\n"
    return text


@dataclass
class Subscriber:
    """Collects every message on memsnav/e2e/# with its arrival time, reconnecting."""

    broker: Broker
    messages: list[tuple[float, str, dict[str, Any], bool]] = field(default_factory=list)
    stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        asyncio.run(self._main())

    async def _main(self) -> None:
        await subscribe(
            self.broker.host,
            self.broker.port,
            "memsnav/e2e/#",
            self._keep,
            qos=1,
            stop=self.stop,
            retry_s=0.05,
        )
        gc.collect()  # clients of refused connections go while this loop still runs

    def _keep(self, message: aiomqtt.Message) -> None:
        assert isinstance(message.payload, bytes)
        self.messages.append(
            (
                time.monotonic(),
                str(message.topic),
                json.loads(message.payload),
                bool(message.retain),
            )
        )

    def of(self, suffix: str) -> list[dict[str, Any]]:
        return [m[2] for m in self.messages if m[1] == f"memsnav/e2e/{suffix}"]


@dataclass
class Run:
    streams: DeviceStreams
    sent: dict[str, int]
    lost: dict[str, int]
    reopen_real_s: float
    subscriber: Subscriber
    returncode: int
    stop_s: float
    notify: list[str]
    mcaps: list[Path]
    summary: dict[str, Any]
    log: str


def _unplug_when_read(sim: LiveSimulator, port: str) -> None:
    """Close the port once the daemon has read everything in it.

    Bytes still waiting in a pty when it closes die with it, as in a real USB adapter
    that is pulled; the simulator counts those as sent, so pick a moment when the
    input queue is empty (checked with FIONREAD on a second descriptor of the tty).
    """
    fd = os.open(sim.ports[port], os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    try:
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            pending = fcntl.ioctl(fd, termios.FIONREAD, b"\0\0\0\0")
            if int.from_bytes(pending, sys.byteorder) == 0:
                break
            time.sleep(0.0005)
    finally:
        os.close(fd)
    sim.close_port(port, reopen_after_s=1.0)


def _notify_listener(path: Path, out: list[str], stop: threading.Event) -> threading.Thread:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(0.2)

    def loop() -> None:
        with sock:
            while not stop.is_set():
                try:
                    out.append(sock.recv(4096).decode())
                except TimeoutError:
                    continue

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    return thread


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    tmp = tmp_path_factory.mktemp("e2e")
    streams = e2e_streams()
    for broker in broker_at(tmp / "broker"):
        with LiveSimulator(
            streams, port_dir=tmp, pps_path=tmp / "pps.sock", start_delay_s=0.5
        ) as sim:
            config_path = tmp / "memsnav.toml"
            config_path.write_text(daemon_config(streams, sim, tmp, broker))
            notify: list[str] = []
            stop_notify = threading.Event()
            listener = _notify_listener(tmp / "notify.sock", notify, stop_notify)
            subscriber = Subscriber(broker)
            sub_thread = threading.Thread(target=subscriber.run, daemon=True)
            sub_thread.start()
            env = {
                **os.environ,
                "NOTIFY_SOCKET": str(tmp / "notify.sock"),
                "WATCHDOG_USEC": "2000000",
            }
            cmd = [sys.executable, "-m", "memsnav", "run", "--config", str(config_path)]
            cmd += ["--summary", str(tmp / "summary.json")]
            daemon = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
            try:
                deadline = time.monotonic() + 20
                while not any("READY=1" in n for n in notify):
                    assert daemon.poll() is None, daemon.stderr.read() if daemon.stderr else ""
                    assert time.monotonic() < deadline, "no READY=1 from the daemon"
                    time.sleep(0.05)
                sim.start()
                t0 = time.monotonic()

                def at(
                    seconds: float, t0: float = t0, daemon: subprocess.Popen[str] = daemon
                ) -> None:
                    time.sleep(max(0.0, t0 + seconds - time.monotonic()))
                    assert daemon.poll() is None, "the daemon died"

                at(6.0)
                sim.garbage("gps", 300)
                sim.garbage("imu", 200)
                at(8.0)
                _unplug_when_read(sim, "compass")
                reopen_real_s = time.monotonic() + 1.0
                at(10.0)
                sim.pause_pps()
                at(14.5)
                sim.resume_pps()
                at(15.0)
                broker.stop()
                at(17.5)
                broker.start()
                at(19.0)
                daemon.send_signal(signal.SIGHUP)
                assert sim.wait(timeout=streams.drive.trajectory.duration_s + 10)
                assert sim.error is None
                time.sleep(1.0)  # the last bytes through the pipeline
                assert daemon.poll() is None, "the daemon died"
                stopped = time.monotonic()
                daemon.send_signal(signal.SIGTERM)
                returncode = daemon.wait(timeout=15)
                stop_s = time.monotonic() - stopped
                time.sleep(0.5)  # the retained offline status reaches the subscriber
            finally:
                if daemon.poll() is None:
                    daemon.kill()
                    daemon.wait()
                subscriber.stop.set()
                stop_notify.set()
                sub_thread.join(5)
                listener.join(5)
            stderr = daemon.stderr.read() if daemon.stderr else ""
            summary_path = tmp / "summary.json"
            summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
            yield Run(
                streams=streams,
                sent=dict(sim.sent),
                lost=dict(sim.lost),
                reopen_real_s=reopen_real_s,
                subscriber=subscriber,
                returncode=returncode,
                stop_s=stop_s,
                notify=notify,
                mcaps=sorted((tmp / "rec").glob("*.mcap")),
                summary=summary,
                log=stderr,
            )


def test_daemon_survives_and_stops_cleanly_within_5_s(run: Run) -> None:
    assert run.returncode == 0, run.log[-3000:]
    assert run.stop_s < 5.0
    assert "Traceback" not in run.log, run.log[-3000:]
    statuses = run.subscriber.of("status")
    tasks = next(s for s in reversed(statuses) if "tasks" in s)["tasks"]
    assert all(t["restarts"] == 0 for t in tasks.values()), tasks


def test_poses_within_three_sigma_of_truth(run: Run) -> None:
    poses = run.subscriber.of("pose")
    assert len(poses) > 150
    truth = run.streams.drive.truth
    t = np.array([x.time_ns for x in truth], dtype=np.float64)
    lat = np.array([x.lat_rad for x in truth])
    lon = np.array([x.lon_rad for x in truth])
    checked = outside = 0
    for pose in poses[len(poses) // 5 :]:
        if not t[0] <= pose["time_ns"] <= t[-1]:
            continue
        ref_lat = float(np.interp(pose["time_ns"], t, lat))
        ref_lon = float(np.interp(pose["time_ns"], t, lon))
        d_n = (math.radians(pose["lat_deg"]) - ref_lat) * EARTH_RADIUS_M
        d_e = (math.radians(pose["lon_deg"]) - ref_lon) * EARTH_RADIUS_M * math.cos(ref_lat)
        checked += 1
        if abs(d_n) > 3 * pose["sigma_north_m"] or abs(d_e) > 3 * pose["sigma_east_m"]:
            outside += 1
    assert checked > 100
    assert outside <= 0.01 * checked, f"{outside} of {checked} poses outside 3 sigma"
    # PPS locked again after the pause (10 s .. 14.5 s of the drive).
    assert "PPS_LOCKED" in {p["time_quality"] for p in poses[-40:]}


def test_mcap_holds_every_sample_sent(run: Run) -> None:
    """Zero lost for the ports that stayed plugged in.

    The unplugged compass may lose the few readings its new pty carried before the
    daemon reopened it (opening a port flushes its input, as a re-plugged adapter
    starts empty): at most its reopen backoff (0.5 s) of readings at 8 Hz.
    """
    assert len(run.mcaps) >= 2, "SIGHUP did not rotate the recording"
    counts: Counter[str] = Counter()
    for path in run.mcaps:
        for message in read_messages(path):
            for port, kind in SAMPLE_TYPES.items():
                if message.topic.startswith(f"/{port}/") and isinstance(message.record, kind):
                    counts[port] += 1
    detail = f"recorded {dict(counts)}, sent {run.sent}, lost while unplugged {run.lost}"
    assert counts["imu"] == run.sent["imu"], detail
    assert counts["gps"] == run.sent["gps"], detail
    assert 0 <= run.sent["compass"] - counts["compass"] <= 5, detail


def test_last_file_is_complete_with_summary(run: Run) -> None:
    from mcap.reader import make_reader

    with run.mcaps[-1].open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count > 0
    assert run.summary["recording"]["state"] == "closed"
    assert run.summary["pipeline"]["ports"]["imu"]["records"]["ImuSample"] == run.sent["imu"]


def test_files_carry_config_sensor_model_and_log(run: Run) -> None:
    """Each file says what made it: the config file attached, the sensor model in the
    metadata, the daemon's log on /log."""
    from mcap.reader import make_reader

    for path in run.mcaps:
        with path.open("rb") as f:
            reader = make_reader(f)
            attachments = {a.name: a.data for a in reader.iter_attachments()}
            metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert any(b"[devices.imu]" in data for data in attachments.values()), path
        assert "[axes." in metadata["sensor_model"]["toml"], path
        assert metadata["memsnav"]["version"], path
    topics = {m.topic for path in run.mcaps for m in read_messages(path, topics=["/log"])}
    assert topics == {"/log"}


def test_faults_show_in_status(run: Run) -> None:
    statuses = run.subscriber.of("status")
    online = [s for s in statuses if "event_counts" in s]
    counts = online[-1]["event_counts"]
    assert counts.get("device-lost", 0) >= 1  # the compass unplug
    assert counts.get("pps-lost", 0) >= 1 and counts.get("pps-restored", 0) >= 1
    assert counts.get("broker-lost", 0) >= 1
    assert counts.get("sighup", 0) == 1
    ports = online[-1]["ports"]
    assert ports["gps"]["rejected"] + ports["gps"]["bytes_dropped"] > 0  # garbage counted
    assert ports["imu"]["bytes_dropped"] > 0
    assert ports["compass"]["session"]["opens"] >= 2
    assert online[-1]["mqtt"]["connects"] >= 2
    # During the PPS pause the clock said so.
    qualities = {s["clock"]["quality"] for s in online}
    assert "PPS_HOLDOVER" in qualities and "PPS_LOCKED" in qualities
    # Status is retained and, after the stop, says offline.
    last = run.subscriber.messages[-1]
    assert last[1] == "memsnav/e2e/status" and last[2]["state"] == "offline"


def test_unplugged_port_is_read_again_within_2_s(run: Run) -> None:
    statuses = [(m[0], m[2]) for m in run.subscriber.messages if m[1].endswith("/status")]
    after = [
        t for t, s in statuses if "ports" in s and s["ports"]["compass"]["session"]["opens"] >= 2
    ]
    assert after, "the compass was never reopened"
    # status every 0.5 s: the first one showing the reopen came within 2 s of the port's return
    assert after[0] - run.reopen_real_s < 2.0


def test_gps_fixes_published(run: Run) -> None:
    fixes = run.subscriber.of("gps/fix")
    assert len(fixes) > 10
    assert {"time_utc", "lat_deg", "lon_deg", "fix_mode"} <= set(fixes[-1])


def test_systemd_was_told(run: Run) -> None:
    assert run.notify[0].startswith("READY=1")
    assert sum(n == "WATCHDOG=1" for n in run.notify) >= 10
    assert any(n.startswith("STOPPING=1") for n in run.notify)
    assert any(n.startswith("STATUS=") for n in run.notify)
