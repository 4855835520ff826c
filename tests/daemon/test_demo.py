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
