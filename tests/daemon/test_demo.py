"""`memsnav demo`: the simulated vehicle end to end, with its summary and plot."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from memsnav.mosquitto import mosquitto_path


def test_demo_runs_and_reports(tmp_path: Path) -> None:
    mosquitto_path()  # fails clearly when mosquitto is missing
    out = tmp_path / "demo"
    result = subprocess.run(
        [sys.executable, "-m", "memsnav", "demo", "--duration", "30", "--output", str(out)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "samples per device" in result.stdout and "error vs truth" in result.stdout
    summary = json.loads((out / "summary.json").read_text())
    for name, kind in (("imu", "ImuSample"), ("gps", "GpsFix"), ("compass", "CompassReading")):
        assert summary["decoded"][name][kind] == summary["sent"][name] > 0
    assert summary["poses"] > 50
    assert summary["pose_error_rms_m"] < 15.0
    assert summary["mqtt_received"].get("pose", 0) > 50
    assert (out / "trajectory.png").stat().st_size > 10_000
    assert list((out / "recordings").glob("*.mcap"))
    assert (out / "demo.toml").exists()
    _log_time_never_goes_back(out / "recordings")


def _log_time_never_goes_back(recordings: Path) -> None:
    """log_time non-decreasing on every channel, in file order, by the official mcap
    reader (issue 17: at PPS lock it stepped back 130-210 ms; players expect it not to)."""
    from mcap.reader import make_reader

    from drivers.records import TimeQuality
    from recorder.reader import read_messages

    (path,) = recordings.glob("*.mcap")
    last: dict[str, int] = {}
    backwards: dict[str, int] = {}
    imu_gap_ns = 0  # at lock, every channel's log_time jumped 3.6 s forward too
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            topic = channel.topic
            if message.log_time < last.get(topic, 0):
                backwards[topic] = backwards.get(topic, 0) + 1
            if topic == "/imu/imu" and topic in last:
                imu_gap_ns = max(imu_gap_ns, message.log_time - last[topic])
            last[topic] = message.log_time
    assert imu_gap_ns < 500_000_000  # the IMU sends every 50 ms
    clock = [m.record.quality for m in read_messages(path, ["/clock"])]
    assert TimeQuality.PPS_LOCKED in clock and clock[0] != TimeQuality.PPS_LOCKED  # a lock
    assert backwards == {}
    assert {"/imu/imu", "/imu/raw", "/compass/heading", "/gps/fix", "/pose"} <= set(last)
