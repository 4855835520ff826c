"""``memsnav monitor``: the demo vehicle on a real terminal (tmux) and as --once lines."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from memsnav.cmd_monitor import Monitor, vehicle_lines

MEMSNAV = [sys.executable, "-m", "memsnav"]


def _tmux(socket: str, *args: str) -> str:
    result = subprocess.run(
        ["tmux", "-L", socket, *args], capture_output=True, text=True, timeout=20, check=True
    )
    return result.stdout


@pytest.mark.slow
def test_monitor_shows_the_demo_vehicle_live_and_once(tmp_path: Path) -> None:
    assert shutil.which("tmux"), "tmux is missing: ./dev setup installs it"
    out = tmp_path / "demo"
    demo = subprocess.Popen(
        [*MEMSNAV, "demo", "--duration", "60", "--output", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    socket = f"memsnav-monitor-{os.getpid()}"
    try:
        deadline = time.monotonic() + 60
        while not (out / "demo.toml").exists():  # written once its broker is up
            assert demo.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
        config = str(out / "demo.toml")
        command = " ".join([*MEMSNAV, "monitor", "--config", config])
        _tmux(socket, "new-session", "-d", "-x", "160", "-y", "30", command)
        screen = ""
        deadline = time.monotonic() + 90
        while "pose " not in screen or "/s," not in screen:  # a pose and rates are in
            assert time.monotonic() < deadline, screen
            time.sleep(0.5)
            screen = _tmux(socket, "capture-pane", "-p")
        first = screen
        time.sleep(2.0)
        screen = _tmux(socket, "capture-pane", "-p")
        rows = screen.splitlines()
        # one screen, redrawn in place: each part once, and the numbers move on
        assert sum(r.startswith("vehicle demo: ") for r in rows) == 1, screen
        for part in ("  clock ", "  imu ", "  gps ", "  compass ", "  recorder ", "  filter ",
                     "  pose ", "  mqtt "):  # fmt: skip
            assert sum(r.startswith(part) for r in rows) == 1, (part, screen)
        assert screen != first
        imu = next(r for r in rows if r.startswith("  imu "))
        rate = float(imu.split(" open, ")[1].split("/s")[0])
        assert 15.0 < rate < 25.0  # the simulated IMU's 20 Hz
        assert "connected" in next(r for r in rows if r.startswith("  mqtt "))
        assert "Ctrl-C quits" in screen

        once = subprocess.run(
            [*MEMSNAV, "monitor", "--config", config, "--once"],
            capture_output=True, text=True, timeout=60, check=False,
        )  # fmt: skip
        assert once.returncode == 0, once.stderr
        lines = once.stdout.splitlines()
        assert lines[0].startswith("vehicle demo: running")
        kinds = [line.split()[0] for line in lines[1:]]
        assert kinds == ["clock", "imu", "gps", "compass", "recorder", "filter", "pose", "mqtt"]
        assert "\x1b" not in once.stdout  # piped: plain text, no terminal codes
        pose = next(line for line in lines if line.startswith("  pose "))
        assert "sigma N" in pose and "GPS age" in pose
    finally:
        subprocess.run(["tmux", "-L", socket, "kill-server"], capture_output=True, check=False)
        demo.terminate()
        demo.wait(timeout=60)


def test_once_says_when_no_vehicle_answers(tmp_path: Path) -> None:
    from memsnav.mosquitto import Broker

    with Broker(tmp_path / "broker") as broker:
        config = tmp_path / "m.toml"
        config.write_text(f'[mqtt]\nhost = "{broker.host}"\nport = {broker.port}\n')
        result = subprocess.run(
            [*MEMSNAV, "monitor", "--config", str(config), "--once", "--timeout", "1"],
            capture_output=True, text=True, timeout=60, check=False,
        )  # fmt: skip
    assert result.returncode == 1
    assert "no status of vehicle within 1 s" in result.stderr


def test_views_of_statuses_old_and_new() -> None:
    monitor = Monitor("memsnav")
    status = {
        "state": "running",
        "uptime_s": 10.0,
        "ports": {"imu": {"protocol": "rga300ca", "records": {"ImuSample": 100}}},
        "filter": {"poses": 5, "integrity": "ok", "resets": 2},  # keys of a later daemon
    }
    assert monitor.on_message("memsnav/car1/status", json.dumps(status).encode(), 0.0)
    status = {**status, "uptime_s": 12.0, "ports": {"imu": {"records": {"ImuSample": 140}}}}
    vehicle = monitor.on_message("memsnav/car1/status", json.dumps(status).encode(), 0.1)
    assert vehicle is not None and vehicle.rates["imu"] == pytest.approx(20.0)
    lines = vehicle_lines(vehicle)
    assert any(line.startswith("  imu ") and "20.0/s" in line for line in lines)
    assert any("integrity ok, resets 2" in line for line in lines)
    assert monitor.on_message("memsnav/car1/status", b"not json", 0.2) is None  # skipped
    assert monitor.on_message("other/car1/status", b"{}", 0.2) is None
    offline = {"state": "offline", "vehicle": "car2", "reason": "connection lost"}
    monitor.on_message("memsnav/car2/status", json.dumps(offline).encode(), 0.3)
    assert "vehicle car2: offline (connection lost)" in monitor.lines()
