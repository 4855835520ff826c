"""Table 4 on a real drive: drive0708-part1 (consumer MEMS IMU + RTK GNSS, 300 s).

``python -m bench drive0708`` writes the ``drive0708`` section of BENCHMARKS.md.

The RTK solution is the truth; the filter sees the same fixes decimated to one every
1/5/10/20/30/60 s (position and velocity) and coasts in between.  Nothing else from the
truth reaches the filter: the standstill detector runs on the IMU (and GPS speed when a
fix is fresh), the initial heading is the GPS course once moving, and the two timing
constants are estimated from the 1 Hz GPS stream and the IMU before the runs
(fusion.timing): the receiver's velocity latency against its own positions, and the IMU
time offset from yaw-rate integrals against course changes.

Bias models: the shipped ``icm45686-drive0708`` model (fitted on the bias time scale,
see docs/filter.md) against models fitted naively to the 100 Hz static samples with the
engine running (AR(4) by Burg and a GM from the lag-1 autocorrelation), which mostly
describe engine vibration.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from typing import Literal

import numpy as np
from statsmodels.regression.linear_model import burg

from bench.filter_consistency import horizontal_rms
from bench.report import write_section
from drivers.records import GpsFix, ImuSample, TruthState
from fusion import models, stage
from fusion.config import FilterConfig
from fusion.geodesy import to_ne
from fusion.mounting import rotation_rpy_deg
from fusion.sensor_model import SensorModel
from fusion.timing import estimate_imu_time_offset, estimate_velocity_latency
from replay.importers import drive_csv
from replay.metrics import (
    RmsRow,
    Track,
    markdown_table4,
    pose_track,
    position_errors,
    rms_row,
    truth_track,
)
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import paper_drive, static_trajectory
from tests.support.shared import drive0708

MOUNTING = (180.0, 0.0, 185.35)  # upstream: [180, 0, 180] + yaw 5.35 deg (pitch: levelled)
INTERVALS = (1, 5, 10, 20, 30, 60)
STATIC_S = 30.0


def load() -> tuple[list[ImuSample], list[GpsFix], list[TruthState]]:
    folder = drive0708()
    with (folder / "imu.csv").open() as f:
        imu = list(drive_csv.parse_imu(f))
    with (folder / "gnss_rtk.csv").open() as f:
        gnss = list(drive_csv.parse_gnss(f))
    fixes = [r for r in gnss if isinstance(r, GpsFix)]
    truth = [r for r in gnss if isinstance(r, TruthState)]
    return imu, fixes, truth


def calibrate_timing(imu: list[ImuSample], fixes: list[GpsFix]) -> tuple[float, float]:
    """(IMU time offset, GPS velocity latency) from the 1 Hz GPS stream and the IMU."""
    one_hz = [f for f in fixes if (f.stamp.time_ns or 0) % 1_000_000_000 < 250_000_000]
    t = np.array([f.stamp.time_ns or 0 for f in one_hz]) / 1e9
    lat0, lon0 = one_hz[0].lat_rad or 0.0, one_hz[0].lon_rad or 0.0
    ne = np.array([to_ne(f.lat_rad or 0.0, f.lon_rad or 0.0, lat0, lon0) for f in one_hz])
    vn = np.array([f.vel_n or 0.0 for f in one_hz])
    ve = np.array([f.vel_e or 0.0 for f in one_hz])
    latency = estimate_velocity_latency(t, ne[:, 0], ne[:, 1], vn, ve)
    m = np.array(rotation_rpy_deg(MOUNTING))
    imu_t = np.array([s.stamp.time_ns or 0 for s in imu]) / 1e9
    gyro = np.array([[s.gyro_x or 0.0, s.gyro_y or 0.0, s.gyro_z or 0.0] for s in imu]) @ m.T
    offset, _ = estimate_imu_time_offset(
        imu_t, gyro[:, 2], t - latency, np.arctan2(ve, vn), np.hypot(vn, ve)
    )
    return offset, latency


def naive_model(imu: list[ImuSample], base: SensorModel) -> tuple[SensorModel, dict[str, str]]:
    """AR(4) (Burg) and GM (lag-1 autocorrelation) fitted to the raw 100 Hz static samples."""
    t0 = imu[0].stamp.time_ns or 0
    static = [s for s in imu if (s.stamp.time_ns or 0) - t0 < STATIC_S * 1e9]
    m = np.array(rotation_rpy_deg(MOUNTING))
    acc = np.array([[s.accel_x or 0.0, s.accel_y or 0.0, s.accel_z or 0.0] for s in static]) @ m.T
    axes = dict(base.axes)
    notes: dict[str, str] = {}
    for i, name in enumerate(("accel_x", "accel_y")):
        x = acc[:, i] - acc[:, i].mean()
        rho, sigma2 = burg(x, order=4, demean=True)
        r1 = float(np.corrcoef(x[1:], x[:-1])[0, 1])
        sigma, beta = fit_gm_naive(x, 100.0)
        axes[name] = replace(
            axes[name],
            gm_sigma=sigma,
            gm_beta_per_s=beta,
            ar_coefficients=tuple(-float(v) for v in rho),
            ar_noise_variance=float(sigma2),
            ar_rate_hz=100.0,
        )
        avg = x[: len(x) // 100 * 100].reshape(-1, 100).mean(axis=1)
        notes[name] = (
            f"100 Hz: st.d. {np.std(x):.3f} m/s^2, lag-1 corr {r1:.2f} -> GM tau "
            f"{1 / beta:.3f} s, AR(4) a = [{', '.join(f'{-v:.2f}' for v in rho)}]; "
            f"1 Hz averages: st.d. {np.std(avg):.4f} m/s^2"
        )
    return replace(base, axes=axes), notes


def fit_gm_band(x: np.ndarray, rate_hz: float, average_s: float) -> tuple[float, float]:
    """GM (sigma, beta) on the bias time scale: average to ``average_s``, then take
    phi = C(2)/C(1) from the autocovariances at lags 1 and 2 (white noise and vibration
    only touch lag 0) and sigma^2 = C(1)/phi."""
    w = round(average_s * rate_hz)
    a = x[: len(x) // w * w].reshape(-1, w).mean(axis=1)
    a = a - a.mean()
    c1, c2 = float(np.mean(a[1:] * a[:-1])), float(np.mean(a[2:] * a[:-2]))
    phi = min(max(c2 / c1, 1e-6), 0.999999) if c1 > 0 else 1e-6
    return math.sqrt(max(c1, 0.0) / phi), -math.log(phi) / average_s


def fit_gm_naive(x: np.ndarray, rate_hz: float) -> tuple[float, float]:
    """GM (sigma, beta) from the raw samples' st.d. and lag-1 autocorrelation."""
    r1 = float(np.corrcoef(x[1:], x[:-1])[0, 1])
    return float(np.std(x)), -math.log(min(max(r1, 1e-6), 0.999999)) * rate_hz


def simulated_fit_effect(lines: list[str]) -> None:
    """Known truth: a slow GM bias (0.01 m/s^2, 60 s) under strong 100 Hz vibration."""
    sm = models.load_default("rga300ca-paper")
    ax = replace(sm.axis("accel_x"), kind="gauss-markov", gm_sigma=0.01, gm_beta_per_s=1 / 60,
                 noise_density=0.008, bias_sigma=0.0)  # fmt: skip
    truth = replace(sm, axes={**sm.axes, "accel_x": ax, "accel_y": ax})
    static = simulate_drive(static_trajectory(3600.0), truth, seed=3, imu_rate_hz=100.0)
    x = static.imu_errors["accel_x"] - float(np.mean(static.imu_errors["accel_x"]))
    fits = {
        "naive (100 Hz samples)": fit_gm_naive(x, 100.0),
        "bias band (5 s averages, lags 1-2)": fit_gm_band(x, 100.0, 5.0),
        "truth": (0.01, 1 / 60),
    }
    lines += [
        "Controlled check on simulated data (known truth): a 1 h static log of an "
        "accelerometer with a GM bias (sigma 0.01 m/s^2, 60 s) under engine-like white "
        "vibration (0.008 m/s^2/sqrt(Hz), 0.08 m/s^2 per 100 Hz sample); GM fitted two ways, "
        "then paper-gm on three simulated 300 s drives with GPS every 30 s:",
        "",
        "| fit | sigma (m/s^2) | correlation time (s) | horiz. RMS seeds 1 / 2 / 3 (m) |",
        "|---|---|---|---|",
    ]
    for name, (sigma, beta) in fits.items():
        fitted = replace(ax, gm_sigma=sigma, gm_beta_per_s=beta)
        model = replace(truth, axes={**truth.axes, "accel_x": fitted, "accel_y": fitted})
        rms = []
        for seed in (1, 2, 3):
            d = simulate_drive(paper_drive(seed, duration_s=300, static_start_s=40), truth,
                               seed=seed, imu_rate_hz=100.0)  # fmt: skip
            cfg = FilterConfig(model_set="paper-gm", init_static_s=30,
                               declination_deg=math.degrees(d.declination_rad))  # fmt: skip
            poses = stage.run(stage.merge(d.imu, d.gps, d.compass), cfg, model, 30.0)
            rms.append(horizontal_rms(poses, d.truth))
        lines.append(f"| {name} | {sigma:.4f} | {1 / beta:.3g} | "
                     + " / ".join(f"{r:.2f}" for r in rms) + " |")  # fmt: skip
    lines.append("")


def cut_at(
    imu: list[ImuSample], fixes: list[GpsFix], truth_records: list[TruthState], cut_s: float
) -> tuple[list[object], Track]:
    """The drive from ``cut_s`` on: its merged records and its truth."""
    start = (imu[0].stamp.time_ns or 0) + round(cut_s * 1e9)
    cut = stage.merge(
        [s for s in imu if (s.stamp.time_ns or 0) >= start],
        [f for f in fixes if (f.stamp.time_ns or 0) >= start],
    )
    return cut, truth_track([t for t in truth_records if t.time_ns >= start])


def moving_start(
    imu: list[ImuSample],
    fixes: list[GpsFix],
    truth_records: list[TruthState],
    *,
    whole: list[object],
    config: FilterConfig,
    sm: SensorModel,
    lines: list[str],
    cut_s: float = 60.0,
) -> None:
    """The drive cut at ``cut_s`` (moving; the first stop comes 140 s later): started on
    the move (init_in_motion) against waiting for that stop, scored on the same epochs as
    the whole drive's run (``whole``: its merged records)."""
    cut, truth = cut_at(imu, fixes, truth_records, cut_s)
    lines += [
        f"### Started while driving (the drive from {cut_s:g} s on)",
        "",
        "Scored on the truth epochs after the cut, from the vehicle's first move on; "
        "'coverage' is the share of them with an estimate (see docs/filter.md, "
        "Initialisation).",
        "",
        "| model set | update | whole drive (static start) | cut, on the move | "
        "cut, waiting for a stop |",
        "|---|---|---|---|---|",
    ]
    for model_set in ("paper-ar", "full"):
        for interval in (1, 10, 60):
            cells = []
            for records, in_motion in ((whole, True), (cut, True), (cut, False)):
                cfg = replace(config, model_set=model_set, init_in_motion=in_motion)  # type: ignore[arg-type]
                poses = stage.run(records, cfg, sm, gps_interval_s=float(interval))
                row = rms_row(model_set, interval, [position_errors(pose_track(poses), truth)])
                rms = "no pose" if math.isnan(row.rms_h_m) else f"{row.rms_h_m:.2f} m"
                cells.append(f"{rms} ({row.coverage:.0%})")
            lines.append(f"| {model_set} | {interval} s | " + " | ".join(cells) + " |")
    lines.append("")


TUNE_S = 150.0  # the tune part: seconds 0-150; the report part: 150 s to the end
TARGETS = {1: 0.5, 5: 1.5, 10: 3.0, 60: 15.0}  # issue 15's for `full` on held-out drives


def report_part(
    imu: list[ImuSample],
    fixes: list[GpsFix],
    truth_records: list[TruthState],
    *,
    whole: list[object],
    config: FilterConfig,
    sm: SensorModel,
    lines: list[str],
) -> None:
    """`full` scored on the report part only: the whole drive's run (static start, the
    tune part driven through first) and the drive cut at the report part's start."""
    cut, truth = cut_at(imu, fixes, truth_records, TUNE_S)
    lines += [
        f"### Tune part and report part (split at {TUNE_S:g} s)",
        "",
        f"Tune part: seconds 0-{TUNE_S:g} of drive0708-part1 (the divergence checks' and reset "
        f"thresholds were checked there, docs/filter.md); report part: {TUNE_S:g} s to the end, "
        "never tuned on.  `full` scored on the report part's truth epochs only; targets "
        "from issue 15 for held-out drives.",
        "",
        "| update | whole run, report part (m) | cut at the report part, moving start (m) "
        "| target (m) |",
        "|---|---|---|---|",
    ]
    cfg = replace(config, model_set="full")
    for interval in (1, 2, 3, 5, 10, 20, 30, 60):
        cells = []
        for records in (whole, cut):
            poses = stage.run(records, cfg, sm, gps_interval_s=float(interval))
            row = rms_row("full", interval, [position_errors(pose_track(poses), truth)])
            cells.append("no pose" if math.isnan(row.rms_h_m) else f"{row.rms_h_m:.2f}")
        target = TARGETS.get(interval)
        lines.append(
            f"| {interval} s | " + " | ".join(cells) + f" | {'' if target is None else target} |"
        )
    lines.append("")


def table(
    records: list[object],
    truth: Track,
    *,
    config: FilterConfig,
    sm: SensorModel,
    model_sets: tuple[str, ...],
    intervals: tuple[int, ...],
) -> list[RmsRow]:
    rows = []
    for model_set in model_sets:
        cfg = replace(config, model_set=model_set)  # type: ignore[arg-type]
        for interval in intervals:
            poses = stage.run(records, cfg, sm, gps_interval_s=float(interval))
            rows.append(rms_row(model_set, interval, [position_errors(pose_track(poses), truth)]))
    return rows


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench drive0708")
    parser.add_argument("--quick", action="store_true", help="10 and 60 s only")
    args = parser.parse_args(argv)
    intervals = (10, 60) if args.quick else INTERVALS
    imu, fixes, truth_records = load()
    offset, latency = calibrate_timing(imu, fixes)
    truth = truth_track(truth_records)
    sm = models.load_default("icm45686-drive0708")
    config = FilterConfig(
        mounting_rpy_deg=MOUNTING,
        init_static_s=STATIC_S,
        imu_time_offset_s=offset,
        gps_velocity_latency_s=latency,
        heading_init="gps-course",
    )
    records = stage.merge(imu, fixes)
    rows = table(records, truth, config=config, sm=sm,
                 model_sets=("paper-gm", "paper-ar", "full"), intervals=intervals)  # fmt: skip
    by = {(r.model, r.interval_s): r for r in rows}
    full60, ar60, full10 = by[("full", 60)], by[("paper-ar", 60)], by[("full", 10)]
    naive, notes = naive_model(imu, sm)
    effect = table(records, truth, config=config, sm=naive,
                   model_sets=("paper-gm", "paper-ar", "full"), intervals=(10, 60))  # fmt: skip
    shipped = {(r.model, r.interval_s): r for r in rows}
    lines = [
        "## drive0708-part1: Table 4 on a real drive (consumer MEMS IMU, RTK truth)",
        "",
        f"IMU time offset estimated {offset * 1e3:+.0f} ms (from 1 Hz GPS course changes vs "
        f"the yaw-rate integral), GPS velocity latency {latency * 1e3:.0f} ms (velocity vs "
        "position differences); mounting rpy (180, 0, 185.35) deg with roll/pitch levelled "
        "from the first 30 s; initial heading from GPS course; sensor model "
        "`icm45686-drive0708`.  Paper columns: Park & Gao (2008) Table 4 (a different car, "
        "IMU and GPS, flat parking lot) for orientation only.",
        "",
        markdown_table4(rows),
        "",
        f"Targets for `full`: 60 s horizontal RMS {full60.rms_h_m:.1f} m (<= 25 m: "
        f"{'met' if full60.rms_h_m <= 25 else 'NOT met'}), "
        f"{ar60.rms_h_m / full60.rms_h_m:.0f}x lower than paper-ar (>= 10x: "
        f"{'met' if ar60.rms_h_m >= 10 * full60.rms_h_m else 'NOT met'}); 10 s "
        f"{full10.rms_h_m:.2f} m (<= 5 m: {'met' if full10.rms_h_m <= 5 else 'NOT met'}).",
        "",
        "The paper's model sets have no roll/pitch tracking (2-D, flat-ground assumption); "
        "on this hilly street drive the unmodelled slope leaks gravity into the horizontal "
        "specific force, so they drift far faster than in the paper's parking lot.",
        "",
        "### Bias models: fitted to the bias, not to the engine vibration",
        "",
        "Static period (first 30 s, engine running): "
        + "; ".join(f"{k}: {v}" for k, v in notes.items())
        + ".",
        "",
        "| model set | update | horiz. RMS, naive 100 Hz fit (m) | horiz. RMS, shipped model (m) |",
        "|---|---|---|---|",
    ]
    for r in effect:
        lines.append(
            f"| {r.model} | {r.interval_s} s | {r.rms_h_m:.2f} | "
            f"{shipped[(r.model, r.interval_s)].rms_h_m:.2f} |"
        )
    lines += [
        "",
        "### Which aid does it (paper-ar plus single switches, same data)",
        "",
        "| configuration | 10 s horiz. RMS (m) | 60 s horiz. RMS (m) |",
        "|---|---|---|",
    ]
    variants: tuple[tuple[str, Literal["paper-ar", "full"], bool | None, bool | None], ...] = (
        ("paper-ar", "paper-ar", None, None),
        ("paper-ar + NHC", "paper-ar", True, None),
        ("paper-ar + roll/pitch tracking", "paper-ar", None, True),
        ("paper-ar + roll/pitch tracking + NHC", "paper-ar", True, True),
        ("full", "full", None, None),
    )
    for label, model_set, nhc, tilt in variants:
        cfg = replace(config, model_set=model_set, nhc=nhc, tilt=tilt)
        rms = [table(records, truth, config=cfg, sm=sm, model_sets=(model_set,),
                     intervals=(i,))[0].rms_h_m for i in (10, 60)]  # fmt: skip
        lines.append(f"| {label} | {rms[0]:.2f} | {rms[1]:.2f} |")
    lines += [
        "",
        "Roll/pitch tracking alone does not help (its errors are unobservable from GPS "
        "position alone); without it the NHC (re-acquired with the covariance inflated when "
        "the gate would refuse it, fusion/kalman.py inflation) helps only part of the way: "
        "the unlevelled lateral force contradicts it; together they make the slope and the "
        "tilt observable.",
        "",
    ]
    moving_start(imu, fixes, truth_records, whole=records, config=config, sm=sm, lines=lines)
    report_part(imu, fixes, truth_records, whole=records, config=config, sm=sm, lines=lines)
    simulated_fit_effect(lines)
    lines += [
        "Only the first 300 s of the drive are in the repository; the rest is kept apart "
        "to check these settings on data they were not tuned on.  Measured on a shared "
        "2-core machine.",
    ]
    text = "\n".join(lines)
    print(text)
    write_section("drive0708", text)
    return 0
