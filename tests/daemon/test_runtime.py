"""The daemon runtime in-process: watchdog only while healthy, signals, supervised tasks."""

from __future__ import annotations

import asyncio
import math
import os
import signal
import socket
import threading
import time
from pathlib import Path

import pytest

from daemon import runtime, session
from daemon.config import parse_config
from daemon.logs import LogSetup
from daemon.runtime import Daemon
from daemon.sdnotify import Notifier
from daemon.session import Supervisor
from drivers.records import FixMode, GpsFix, Stamp, TimeQuality
from fusion.magnetic import MagneticModelError


def _config(tmp_path: Path, port: str) -> str:
    return f"""
[daemon]
status_interval_s = 0.1
healthy_imu_age_s = 0.5
[devices.imu]
protocol = "rga300ca"
port = "{port}"
baud = 38400
[mqtt]
enabled = false
[recorder]
directory = "{tmp_path / "rec"}"
fsync = false
"""


class Listener:
    """A notify socket read by a thread: (receive time, message)."""

    def __init__(self, path: Path) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.05)
        self.messages: list[tuple[float, str]] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                self.messages.append((time.monotonic(), self.sock.recv(4096).decode()))
            except TimeoutError:
                continue

    def between(self, start: float, end: float) -> list[str]:
        return [m for t, m in self.messages if start <= t < end]

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.sock.close()


def test_a_missing_imu_is_degraded_not_restarted_and_signals_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runtime, "STARTUP_GRACE_S", 0.5)
    listener = Listener(tmp_path / "notify.sock")
    notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": "200000"})
    config = parse_config(_config(tmp_path, str(tmp_path / "no-such-port")))
    logs = LogSetup("info", str(tmp_path / "memsnav.log"))
    daemon = Daemon(config, notifier=notifier, logs=logs)

    async def main() -> dict[str, object]:
        task = asyncio.create_task(daemon.run())
        await asyncio.sleep(2.0)
        os.kill(os.getpid(), signal.SIGHUP)
        await asyncio.sleep(0.3)
        os.kill(os.getpid(), signal.SIGTERM)
        return await asyncio.wait_for(task, 5.0)

    start = time.monotonic()
    summary = asyncio.run(main())
    listener.close()
    early = listener.between(0, start + 0.4)
    assert early[0].startswith("READY=1")
    assert "WATCHDOG=1" in early  # within the start-up grace
    late = listener.between(start + 1.2, start + 2.0)
    # the IMU never delivered, but its session keeps reopening the port, which is all a
    # restart would do: the watchdog is petted, the status says degraded
    assert late and "WATCHDOG=1" in late
    assert any(m.startswith("STATUS=degraded") for m in late)
    assert any(m.startswith("STOPPING=1") for _, m in listener.messages)
    assert daemon.event_counts["device-missing"] == 1
    assert daemon.event_counts["sighup"] == 1
    recording = summary["recording"]
    assert isinstance(recording, dict) and recording["state"] == "closed"
    assert len(list((tmp_path / "rec").glob("*.mcap"))) == 2  # rotated by SIGHUP
    assert logs.reopens == 1  # ... and the log file reopened
    logs.close()
    assert "device-missing" in (tmp_path / "memsnav.log").read_text()


def test_watchdog_stops_when_the_imu_session_hangs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # An open that never returns (a wedged USB serial driver) is what a restart cures:
    # past silence + longest backoff + margin, the watchdog is no longer petted.
    monkeypatch.setattr(runtime, "STARTUP_GRACE_S", 0.3)
    monkeypatch.setattr(session, "STUCK_MARGIN_S", 0.2)
    release = threading.Event()

    def hung_open(port: str, baud: int) -> None:
        release.wait(10.0)
        raise OSError(f"{port}: gave up")

    monkeypatch.setattr(session, "open_serial", hung_open)
    listener = Listener(tmp_path / "notify.sock")
    notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": "200000"})
    text = _config(tmp_path, str(tmp_path / "imu"))
    text = text.replace("baud = 38400", "baud = 38400\nsilence_s = 0.2\nreconnect_max_s = 0.3")
    daemon = Daemon(parse_config(text), notifier=notifier)

    async def main() -> None:
        task = asyncio.create_task(daemon.run())
        await asyncio.sleep(1.6)
        release.set()
        daemon.request_stop("test")
        await asyncio.wait_for(task, 5.0)

    start = time.monotonic()
    asyncio.run(main())
    listener.close()
    assert "WATCHDOG=1" in listener.between(start, start + 0.3)
    assert "WATCHDOG=1" not in listener.between(start + 1.0, start + 1.5)  # 0.7 s stuck


def test_supervisor_restarts_a_failing_task() -> None:
    events: list[tuple[str, str, str]] = []
    runs = 0

    async def flaky() -> None:
        nonlocal runs
        runs += 1
        if runs < 3:
            raise RuntimeError(f"bug number {runs}")
        await asyncio.sleep(10)

    async def main() -> None:
        supervisor = Supervisor(lambda *e: events.append(e), restart_delay_s=0.01)
        supervisor.start("flaky", flaky)
        await asyncio.sleep(0.3)
        assert supervisor.as_dict()["flaky"] == {
            "restarts": 2,
            "last_error": "RuntimeError: bug number 2",
        }
        await supervisor.stop()

    asyncio.run(main())
    assert runs == 3
    assert [e[1] for e in events] == ["task-restart", "task-restart"]


def test_device_identity_goes_into_the_recording_metadata(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    from drivers.records import DeviceReply, Stamp
    from recorder.config import RecorderConfig
    from recorder.writer import Recorder

    recorder = Recorder(RecorderConfig(directory=str(tmp_path), fsync=False, min_free_mb=0.0))
    output = runtime.RecorderOutput(recorder)
    output.on_record("imu", DeviceReply(Stamp(1), "rga300ca", "serial", "8051234", 8051234))
    output.on_record("imu", DeviceReply(Stamp(2), "rga300ca", "version", "RGA300CA v2.1"))
    output.on_record("imu", DeviceReply(Stamp(3), "rga300ca", "ping"))  # not identity
    recorder.close()
    (path,) = tmp_path.glob("*.mcap")
    with path.open("rb") as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert metadata["device:imu"] == {
        "protocol": "rga300ca",
        "serial": "8051234",
        "version": "RGA300CA v2.1",
    }


def test_a_declination_the_magnetic_model_refuses_is_one_event(tmp_path: Path) -> None:
    def refusing(lat_deg: float, lon_deg: float, alt_m: float, utc_ns: int) -> float:
        raise MagneticModelError("2031-01-01 is outside the WMM-2025 life span 2025-2030")

    config = parse_config(_config(tmp_path, str(tmp_path / "no-such-port")))
    daemon = Daemon(config, magnetic_model=refusing)
    navigator = daemon.pipeline.navigator
    assert navigator is not None
    daemon._watch_faults(0)
    assert "no-declination" not in daemon.event_counts
    stamp = Stamp(arrival_ns=1, time_ns=1_924_992_000_000_000_000, quality=TimeQuality.PPS_LOCKED)
    fix = GpsFix(stamp, "nmea:GGA", stamp.time_ns, FixMode.FIX_3D, math.radians(51.08),
                 math.radians(-114.13), 1100.0)  # fmt: skip
    for _ in range(3):
        navigator.update(fix)
        daemon._watch_faults(0)
    assert daemon.event_counts["no-declination"] == 1
    assert "life span" in daemon.events[-1]["detail"]
