"""The Figure 14-19 analogs are written as real PNG files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from replay import plots
from replay.metrics import ErrorSeries, Track, rms_row

PNG = b"\x89PNG\r\n\x1a\n"


def _circle(n: int, radius_deg: float) -> Track:
    t = np.arange(n, dtype=np.int64) * 100_000_000
    a = np.linspace(0, 2 * math.pi, n)
    lat = math.radians(51.08) + np.radians(radius_deg * np.sin(a))
    lon = math.radians(-114.13) + np.radians(radius_deg * np.cos(a))
    return Track(t, lat, lon)


def test_figures_are_png(tmp_path: Path) -> None:
    truth = _circle(600, 1e-3)
    estimate = _circle(600, 1.05e-3)
    plots.plot_trajectory(
        tmp_path / "t.png", truth, truth, {"paper-ar": estimate}, interval_s=5, title="drive"
    )
    err = ErrorSeries(np.arange(600) / 10, np.sin(np.arange(600) / 30), np.zeros(600))
    plots.plot_errors(tmp_path / "e.png", {"paper-ar": err, "paper-gm": err}, 5, "drive")
    rows = [rms_row(m, i, [err]) for m in ("paper-ar", "full") for i in (1, 5, 60)]
    plots.plot_rms(tmp_path / "r.png", rows)
    for name in ("t.png", "e.png", "r.png"):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000, name
