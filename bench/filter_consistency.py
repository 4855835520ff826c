"""NEES / NIS of the navigator on seeded simulated drives with known truth.

NEES per state = (estimate - truth)^2 / P_ii for north, east, v_n, v_e, heading, sampled
once a second after the filter runs, averaged over the drive; NIS per measurement kind =
innovation^T S^-1 innovation / dof, averaged.  A consistent filter gives about 1 for both.
The simulator (replay.sim) draws the IMU errors from the same sensor model the filter is
given; GPS and compass errors are simulated white here (3 m per axis, 0.5 deg), as the
filter's measurement models assume.  With the simulator's default time-correlated GPS
error (3.5 m / 60 s Gauss-Markov) a filter that treats GPS as white is over-confident in
position by construction; ``correlated=True`` shows that case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from drivers.records import CompassReading, GpsFix, ImuSample, TruthState
from fusion import models
from fusion.config import FilterConfig
from fusion.geodesy import to_ne, wrap
from fusion.navigator import Navigator, Phase
from fusion.pose import Pose
from fusion.sensor_model import SensorModel
from fusion.stage import merge
from replay.metrics import pose_track, position_errors, rms_row, truth_track
from replay.sim.sensors import CompassModel, GpsModel, simulate_drive
from replay.sim.trajectory import paper_drive

STATES = ("north", "east", "v_n", "v_e", "heading")
# the simulated bias process matches each model set's assumption (paper-ar/full: the
# sensor model's own kinds, AR(4) accelerometers)
TRUTH_KIND: dict[str, str | None] = {
    "paper-rc": "random-constant",
    "paper-gm": "gauss-markov",
    "paper-ar": None,
    "full": None,
}
GPS_SIGMA_M = 3.0  # per axis, white
WHITE_GPS = GpsModel(horizontal_sigma_m=0.0, white_sigma_m=GPS_SIGMA_M)
WHITE_COMPASS = CompassModel(
    white_sigma_deg=0.5, deviation_deg=(0.0, 0.0, 0.0, 0.0), gm_sigma_deg=0.0
)


def truth_model(sm: SensorModel, model_set: str) -> SensorModel:
    """The sensor model the simulator draws from: accelerometer x/y kinds as assumed."""
    kind = TRUTH_KIND[model_set]
    if kind is None:
        return sm
    axes = dict(sm.axes)
    for name in ("accel_x", "accel_y"):
        axes[name] = replace(axes[name], kind=kind)
    return replace(sm, axes=axes)


@dataclass(frozen=True)
class SeedResult:
    nees: NDArray[np.float64]  # per state, averaged over the drive
    nis: dict[str, float]  # per measurement kind, NIS / dof averaged
    rms_horizontal_m: float


def config_for(model_set: str, declination_deg: float, **overrides: object) -> FilterConfig:
    base = FilterConfig(
        model_set=model_set,  # type: ignore[arg-type]
        declination_deg=declination_deg,
        init_static_s=50.0,
        gps_position_sigma_m=GPS_SIGMA_M,
        gps_velocity_sigma_mps=0.1,
        compass_sigma_deg=0.5,
        initial_heading_sigma_deg=1.5,
        covariance_every_n=1,
    )
    return replace(base, **overrides)  # type: ignore[arg-type]


def run_seed(
    model_set: str,
    seed: int,
    *,
    duration_s: float = 240.0,
    gps_interval_s: float = 1.0,
    imu_rate_hz: float = 20.0,
    correlated: bool = False,
    **overrides: object,
) -> SeedResult:
    sm = models.load_default("rga300ca-paper")
    drive = simulate_drive(
        paper_drive(seed, duration_s=duration_s, static_start_s=60.0),
        truth_model(sm, model_set),
        seed=seed,
        imu_rate_hz=imu_rate_hz,
        gps_model=GpsModel() if correlated else WHITE_GPS,
        compass_model=CompassModel() if correlated else WHITE_COMPASS,
    )
    config = config_for(model_set, math.degrees(drive.declination_rad), **overrides)
    nav = Navigator(config, sm)
    truth_t = np.array([t.time_ns for t in drive.truth], dtype=np.float64)
    truth_lat = np.array([t.lat_rad for t in drive.truth])
    truth_lon = np.array([t.lon_rad for t in drive.truth])
    truth_vn = np.array([t.vel_n or 0.0 for t in drive.truth])
    truth_ve = np.array([t.vel_e or 0.0 for t in drive.truth])
    truth_h = np.unwrap(np.array([t.heading_rad or 0.0 for t in drive.truth]))
    sums = np.zeros(5)
    count = 0
    sq = 0.0
    next_sample_ns = 0
    next_gps_ns = 0
    for record in merge(drive.imu, drive.gps, drive.compass):
        if isinstance(record, ImuSample):
            nav.predict(record)
            if nav.phase is not Phase.RUNNING or nav.time_ns is None:
                continue
            if nav.time_ns < next_sample_ns or nav.origin is None:
                continue
            next_sample_ns = nav.time_ns + 1_000_000_000
            t = float(nav.time_ns)
            lat = float(np.interp(t, truth_t, truth_lat))
            lon = float(np.interp(t, truth_t, truth_lon))
            north, east = to_ne(lat, lon, *nav.origin)
            truth = (
                north,
                east,
                float(np.interp(t, truth_t, truth_vn)),
                float(np.interp(t, truth_t, truth_ve)),
                float(np.interp(t, truth_t, truth_h)),
            )
            est = (nav.n, nav.e, nav.vn, nav.ve, nav.psi)
            err = [e - tr for e, tr in zip(est, truth, strict=True)]
            err[4] = wrap(err[4])
            sums += np.array(err) ** 2 / np.diag(nav.covariance)[:5]
            sq += err[0] ** 2 + err[1] ** 2
            count += 1
        elif isinstance(record, GpsFix):
            assert record.stamp.time_ns is not None
            if nav.phase is Phase.RUNNING and record.stamp.time_ns < next_gps_ns:
                continue
            next_gps_ns = record.stamp.time_ns + round(gps_interval_s * 1e9) - 50_000_000
            nav.update(record)
        elif isinstance(record, CompassReading):
            nav.update(record)
    kinds: dict[str, list[float]] = {}
    for r in nav.nis_log:
        kinds.setdefault(r.kind, []).append(r.nis / r.dof)
    return SeedResult(
        nees=sums / max(count, 1),
        nis={k: float(np.mean(v)) for k, v in kinds.items()},
        rms_horizontal_m=math.sqrt(sq / max(count, 1)),
    )


def horizontal_rms(poses: list[Pose], truth: list[TruthState]) -> float:
    """Horizontal RMS of a pose track against truth (replay.metrics, pooled over epochs)."""
    return rms_row("-", 0, [position_errors(pose_track(poses), truth_track(truth))]).rms_h_m


def start_navigator(nav: Navigator, records: list[object]) -> int:
    """Feed records until the navigator runs; returns how many were used."""
    i = 0
    while nav.phase is not Phase.RUNNING:
        record = records[i]
        i += 1
        if isinstance(record, ImuSample):
            nav.predict(record)
        elif isinstance(record, GpsFix | CompassReading):
            nav.update(record)
    return i


def run_seeds(
    model_set: str, seeds: range, **kwargs: object
) -> tuple[NDArray[np.float64], dict[str, float], float]:
    """Mean NEES per state, mean NIS per kind and mean horizontal RMS over the seeds."""
    results = [run_seed(model_set, s, **kwargs) for s in seeds]  # type: ignore[arg-type]
    nees = np.mean([r.nees for r in results], axis=0)
    kinds = sorted({k for r in results for k in r.nis})
    nis = {k: float(np.mean([r.nis[k] for r in results if k in r.nis])) for k in kinds}
    return nees, nis, float(np.mean([r.rms_horizontal_m for r in results]))
