"""The gate never locks the filter out: after a coast (or for a trusted constraint) a
refused measurement is re-acquired with the covariance inflated, and counted."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from daemon.pipeline import load_sensor_model
from drivers.records import GpsFix
from fusion import kalman, models, stage
from fusion.config import FilterConfig
from fusion.navigator import Navigator
from replay.sim.sensors import SimulatedDrive, simulate_drive
from replay.sim.trajectory import paper_drive

SM = models.load_default("rga300ca-paper")
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def vehicle_drive() -> SimulatedDrive:
    # the vehicle's accelerometer errors are 10x the lab model the filter is given: after
    # 60 s of coasting the prediction is over-confident and the gate refuses the next fix
    truth = load_sensor_model(str(REPO / "replay" / "models" / "rga300ca-vehicle.toml"))
    return simulate_drive(paper_drive(8, duration_s=300, static_start_s=30), truth, seed=8)


def config(drive: SimulatedDrive, model_set: str, **kw: object) -> FilterConfig:
    base = FilterConfig(
        model_set=model_set,  # type: ignore[arg-type]
        declination_deg=math.degrees(drive.declination_rad),
        init_static_s=20.0,
    )
    return replace(base, **kw)  # type: ignore[arg-type]


def run(drive: SimulatedDrive, cfg: FilterConfig, interval: float) -> Navigator:
    nav = Navigator(cfg, SM)
    stage.run(stage.merge(drive.imu, drive.gps, drive.compass), cfg, SM, interval, nav)
    return nav


def test_fix_after_a_long_coast_is_reacquired(vehicle_drive: SimulatedDrive) -> None:
    nav = run(vehicle_drive, config(vehicle_drive, "paper-ar"), 60.0)
    fixes = [r for r in nav.nis_log if r.kind == "gps-position"]
    assert all(r.accepted for r in fixes)
    inflated = [r for r in fixes if r.inflation > 1.0]
    assert inflated and nav.reacquisitions["gps-position"] == len(inflated)
    # the old behaviour (no re-acquisition after a coast) refuses some of the same fixes
    old = run(vehicle_drive, config(vehicle_drive, "paper-ar", gps_reacquire_after_s=1e9), 60.0)
    assert any(not r.accepted for r in old.nis_log if r.kind == "gps-position")


def test_nhc_is_never_dropped(vehicle_drive: SimulatedDrive) -> None:
    nav = run(vehicle_drive, config(vehicle_drive, "full"), 60.0)
    nhc = [r for r in nav.nis_log if r.kind == "nhc"]
    assert nhc and all(r.accepted for r in nhc)
    assert nav.reacquisitions.get("nhc", 0) == sum(r.inflation > 1.0 for r in nhc) > 0
    strict = run(vehicle_drive, config(vehicle_drive, "full", trusted_constraints=()), 60.0)
    assert any(not r.accepted for r in strict.nis_log if r.kind == "nhc")


def test_an_outlier_between_regular_fixes_is_still_refused(
    vehicle_drive: SimulatedDrive,
) -> None:
    cfg = config(vehicle_drive, "full")
    nav = Navigator(cfg, SM)
    records = stage.merge(vehicle_drive.imu, vehicle_drive.gps, vehicle_drive.compass)
    jumped = 0
    for i, record in enumerate(records):
        if isinstance(record, GpsFix) and record.lat_rad is not None and i > len(records) // 2:
            if jumped == 0:  # one fix 200 m north: a multipath jump, 1 s after a good fix
                record = replace(record, lat_rad=record.lat_rad + 200.0 / 6.371e6)
            jumped += 1
        stage.run([record], cfg, SM, navigator=nav)
    refused = [r for r in nav.nis_log if r.kind == "gps-position" and not r.accepted]
    assert len(refused) == 1 and refused[0].inflation == 1.0


def test_inflation_brings_the_nis_to_the_gate() -> None:
    P = np.diag([1.0, 1.0, 0.1])
    H = np.zeros((2, 3))
    H[0, 0] = H[1, 1] = 1.0
    R = np.eye(2) * 0.25
    z = np.array([30.0, -20.0])
    lam = kalman.inflation(P, z, H, R, 13.8)
    assert lam > 1.0
    assert kalman.nis(z, lam * H @ P @ H.T + R) == pytest.approx(13.8, rel=1e-6)
    assert kalman.inflation(P, np.array([0.1, 0.1]), H, R, 13.8) == 1.0
