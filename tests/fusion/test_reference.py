"""Ours against the plain FilterPy implementation of the paper model: identical estimates."""

from __future__ import annotations

import numpy as np
import pytest

from bench import filterpy_reference as reference
from bench.filter_consistency import start_navigator
from fusion import models, stage
from fusion.config import FilterConfig
from fusion.navigator import Navigator
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import paper_drive


@pytest.mark.parametrize("model_set", ["paper-ar", "paper-gm", "paper-rc"])
def test_same_estimates_as_filterpy(model_set: str) -> None:
    sm = models.load_default("rga300ca-paper")
    drive = simulate_drive(paper_drive(8, duration_s=60, static_start_s=15), sm, seed=8,
                           imu_rate_hz=100.0)  # fmt: skip
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    cfg = FilterConfig(model_set=model_set, init_static_s=10, covariance_every_n=1, gating=False)  # type: ignore[arg-type]
    nav = Navigator(cfg, sm)
    i = start_navigator(nav, records)
    start = reference.Start.of(nav)
    theirs = reference.run(records[i:], sm, model_set, start)
    ours = stage.run(records[i:], cfg, sm, navigator=nav)
    assert nav.dim == (14 if model_set == "paper-ar" else 8)
    a = np.array([(p.north_m, p.east_m) for p in ours])
    b = np.array([(n, e) for _, n, e in theirs])
    assert len(a) == len(b) > 3000
    assert np.max(np.abs(a - b)) < 1e-6
