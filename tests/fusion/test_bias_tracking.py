"""A Gauss-Markov / AR(4) accelerometer bias simulated with known parameters is tracked."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from drivers.records import ImuSample
from fusion import models, stage
from fusion.config import FilterConfig
from fusion.navigator import Navigator, Phase
from fusion.sensor_model import SensorModel
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import static_trajectory

SIGMA = 0.03  # m/s^2: large against the white noise, so tracking can be judged


def model(kind: str) -> SensorModel:
    sm = models.load_default("rga300ca-paper")
    ax = sm.axis("accel_x")
    scale = (SIGMA / ax.gm_sigma) ** 2 if ax.gm_sigma else 1.0
    ax = replace(
        ax,
        kind=kind,
        noise_density=0.002,
        gm_sigma=SIGMA,
        gm_beta_per_s=1 / 60,
        ar_noise_variance=(ax.ar_noise_variance or 0.0) * scale,
    )
    return replace(sm, axes={**sm.axes, "accel_x": ax})


@pytest.mark.parametrize("kind", ["gauss-markov", "ar"])
def test_bias_process_is_tracked(kind: str) -> None:
    sm = model(kind)
    drive = simulate_drive(static_trajectory(400.0), sm, seed=11)
    cfg = FilterConfig(
        model_set="full", init_static_s=10.0, declination_deg=math.degrees(drive.declination_rad)
    )
    nav = Navigator(cfg, sm)
    index: int | None = None
    times, estimates = [], []
    for record in stage.merge(drive.imu, drive.gps, drive.compass):
        if isinstance(record, ImuSample):
            nav.predict(record)
            if nav.phase is Phase.RUNNING and record.stamp.time_ns is not None:
                index = index if index is not None else nav.state_names().index("b_accel_x")
                times.append(record.stamp.time_ns)
                estimates.append(float(nav.state[index]))
        else:
            nav.update(record)  # type: ignore[arg-type]
    assert nav.blocks[0][1].kind == kind
    # truth: the simulated error (bias + turn-on + process + white), white removed by a 2 s
    # moving average, minus what the static levelling absorbed
    err = drive.imu_errors["accel_x"]  # static: no scale-factor part
    imu_t = np.array([s.stamp.time_ns for s in drive.imu])
    k = int(2 * drive.imu_rate_hz)
    slow = np.convolve(err, np.ones(k) / k, mode="same")
    start = np.searchsorted(imu_t, times[0])
    absorbed = float(np.mean(err[: start + 1]))
    truth = np.interp(times, imu_t, slow) - absorbed
    est = np.array(estimates)
    late = slice(len(est) // 4, -k)  # after convergence, away from the averaging edge
    rms_err = float(np.sqrt(np.mean((est[late] - truth[late]) ** 2)))
    assert np.std(truth[late]) > 0.3 * SIGMA  # the process moved
    assert np.corrcoef(est[late], truth[late])[0, 1] > 0.9
    assert rms_err < 0.35 * SIGMA
