"""The real drive: `full` meets its Table-4 targets with nothing from the truth in the filter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench import bench_drive0708 as drive
from fusion import models, stage
from fusion.config import FilterConfig
from fusion.navigator import Navigator
from fusion.timing import estimate_imu_time_offset
from replay.metrics import pose_track, position_errors, rms_row, truth_track


@pytest.mark.slow
def test_full_meets_targets_on_drive0708() -> None:
    imu, fixes, truth_records = drive.load()
    offset, latency = drive.calibrate_timing(imu, fixes)
    assert -0.25 < offset < 0.0 and 0.0 < latency < 0.3
    truth = truth_track(truth_records)
    sm = models.load_default("icm45686-drive0708")
    config = FilterConfig(
        model_set="full",
        mounting_rpy_deg=drive.MOUNTING,
        init_static_s=drive.STATIC_S,
        imu_time_offset_s=offset,
        gps_velocity_latency_s=latency,
        heading_init="gps-course",
    )
    records = stage.merge(imu, fixes)
    limits = {10: 5.0, 60: 25.0}
    for interval, limit in limits.items():
        nav = Navigator(config, sm)
        poses = stage.run(records, config, sm, gps_interval_s=interval, navigator=nav)
        row = rms_row("full", interval, [position_errors(pose_track(poses), truth)])
        assert row.rms_h_m <= limit, f"{interval} s: {row.rms_h_m:.1f} m"
        kinds = {r.kind for r in nav.nis_log}
        assert {"zupt", "nhc", "gps-velocity"} <= kinds  # the detector found the stops


def test_a_10_s_gap_in_the_imu_rows_while_driving_is_survived() -> None:
    # 10 s of IMU rows lost at 60 s, while driving: `full` crashed (a negative variance
    # after the fixes inside the gap were refused and each re-acquisition scaled P up)
    imu, fixes, truth_records = drive.load()
    t0 = imu[0].stamp.time_ns or 0
    end = t0 + round(120e9)
    imu = [s for s in imu if not 60e9 <= (s.stamp.time_ns or 0) - t0 < 70e9]
    imu = [s for s in imu if (s.stamp.time_ns or 0) < end]
    fixes = [f for f in fixes if (f.stamp.time_ns or 0) < end]
    config = FilterConfig(
        model_set="full",
        mounting_rpy_deg=drive.MOUNTING,
        init_static_s=drive.STATIC_S,
        heading_init="gps-course",
    )
    sm = models.load_default("icm45686-drive0708")
    nav = Navigator(config, sm)
    poses = stage.run(stage.merge(imu, fixes), config, sm, navigator=nav)
    assert nav.imu_gaps == 1 and nav.ahead_of_imu >= 8
    row = rms_row("full", 1, [position_errors(pose_track(poses), truth_track(truth_records))])
    assert row.rms_h_m < 1.0, row  # 0.4 m; 0.1 m without the gap


def test_time_offset_estimate_recovers_a_known_shift() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 200.0, 0.01)
    yaw_rate = 0.3 * np.sin(2 * math.pi * t / 17.0) + 0.2 * np.sin(2 * math.pi * t / 5.3)
    heading = np.cumsum(yaw_rate) * 0.01
    fix_t = np.arange(1.0, 199.0, 1.0)
    course = np.interp(fix_t, t, heading) + rng.normal(0, 0.002, len(fix_t))
    # the IMU stamps its samples 0.08 s late: the estimate must say "add -0.08 s"
    offset, rms = estimate_imu_time_offset(
        t + 0.08, yaw_rate + rng.normal(0, 0.01, len(t)), fix_t, course, np.full(len(fix_t), 8.0)
    )
    assert offset == pytest.approx(-0.08, abs=0.01)
    assert rms < 0.01
