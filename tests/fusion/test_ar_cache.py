"""The navigator's cache of AR transition parts stays bounded and changes nothing."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from drivers.records import ImuSample
from fusion import models, stage
from fusion import navigator as navigator_module
from fusion.config import FilterConfig
from fusion.navigator import Navigator, Phase
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import paper_drive

SM = models.load_default("rga300ca-paper")


def with_gaps(records: list[object]) -> Iterator[object]:
    """IMU samples dropped in bursts of uneven length (odd AR tick counts, clamped dt)."""
    imu = 0
    for record in records:
        if isinstance(record, ImuSample):
            imu += 1
            if imu % 400 < (imu // 400) % 13:
                continue
        yield record


def _run(records: list[object], cfg: FilterConfig) -> tuple[Navigator, list[str]]:
    nav = Navigator(cfg, SM)
    poses = stage.run(records, cfg, SM, navigator=nav)
    return nav, [repr(p) for p in poses] + [nav.P.tobytes().hex(), nav.state.tobytes().hex()]


def test_ar_cache_is_bounded_and_refills(monkeypatch: pytest.MonkeyPatch) -> None:
    """Many distinct tick counts (gaps): the cache is cleared, not grown, and a cleared
    cache gives the very floats of an unbounded one."""
    drive = simulate_drive(paper_drive(3, duration_s=70, static_start_s=15), SM, seed=3)
    records = list(with_gaps(stage.merge(drive.imu, drive.gps, drive.compass)))
    cfg = FilterConfig(
        model_set="paper-ar", declination_deg=math.degrees(drive.declination_rad),
        init_static_s=10.0, covariance_every_n=3,
    )  # fmt: skip
    unbounded, expected = _run(records, cfg)
    assert len(unbounded._ar_cache) > 2
    monkeypatch.setattr(navigator_module, "AR_CACHE_SIZE", 2)
    bounded, got = _run(records, cfg)
    assert bounded.phase is Phase.RUNNING and np.all(np.isfinite(bounded.P))
    assert len(bounded._ar_cache) <= 2
    assert got == expected
