"""The simulator's noise, checked by the calibration toolkit.

A simulated static record, modelled with ``calibration.stochastic`` (and with
``memsnav model`` on a CSV written here), gives back the parameters it was
simulated with, within statistical tolerance.  The records go through the
whole sensor simulation (``simulate_drive`` on a static trajectory: turn-on
bias, scale factor, the IMU's own 20 ppm oscillator), quantisation off where
the wire LSB (white, LSB^2/12) would swamp the tiny AR innovations.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from calibration.stochastic import allan_deviation, fit_allan_terms, fit_ar, fit_gauss_markov
from fusion.models import load_default
from fusion.sensor_model import SensorModel, load
from replay.sim.sensors import ImuQuantisation, SimulatedDrive, simulate_drive
from replay.sim.trajectory import static_trajectory

PAPER = load_default("rga300ca-paper")
RATE = 20.0


def _static(
    model: SensorModel, seconds: float, seed: int, quantised: bool = False
) -> SimulatedDrive:
    return simulate_drive(
        static_trajectory(seconds, rate_hz=RATE),
        model,
        seed,
        imu_rate_hz=RATE,
        quantisation=ImuQuantisation() if quantised else None,
        earth_rate=False,
    )


def _series(drive: SimulatedDrive, axis: str) -> np.ndarray:
    return np.array([getattr(s, axis) for s in drive.imu], dtype=np.float64)


def _stationary_variance(coefficients: tuple[float, ...], noise_variance: float) -> float:
    # impulse response of 1 / A(z): variance = noise_variance * sum h_k^2
    impulse = np.zeros(200_000)
    impulse[0] = 1.0
    h = lfilter([1.0], [1.0, *coefficients], impulse)
    return float(noise_variance * np.sum(h * h))


def test_ar4_accelerometer_comes_back_from_burg() -> None:
    axis = dataclasses.replace(PAPER.axis("accel_x"), noise_density=0.0)
    assert axis.kind == "ar" and axis.ar_noise_variance is not None
    drive = _static(SensorModel(axes={"accel_x": axis}), 3600.0, seed=21)
    fit = fit_ar(_series(drive, "accel_x"), RATE, max_order=12, order=4)
    np.testing.assert_allclose(fit.coefficients, axis.ar_coefficients, atol=0.04)
    assert fit.noise_variance == pytest.approx(axis.ar_noise_variance, rel=0.03)
    # the residual variance levels off from order 4 on (the paper's order rule)
    rv = fit.residual_variance_by_order
    assert rv[4] < rv[2] and (rv[4] - rv[8]) / rv[4] < 0.002
    # the slow, bias-like pole and the process variance come back too
    poles = np.sort(np.abs(np.roots([1.0, *axis.ar_coefficients])))
    assert fit.pole_radius == pytest.approx(poles[-1], abs=0.001)
    want = _stationary_variance(axis.ar_coefficients, axis.ar_noise_variance)
    got = _stationary_variance(tuple(fit.coefficients), fit.noise_variance)
    assert got == pytest.approx(want, rel=0.35)  # dominated by the 60 s pole: ~60 cycles/h


def test_gauss_markov_plus_white_comes_back() -> None:
    axis = dataclasses.replace(
        PAPER.axis("accel_y"), kind="gauss-markov", gm_sigma=0.005, gm_beta_per_s=0.2
    )
    drive = _static(SensorModel(axes={"accel_y": axis}), 3600.0, seed=22)
    fit = fit_gauss_markov(_series(drive, "accel_y"), RATE)
    assert fit.sigma == pytest.approx(0.005, rel=0.1)
    assert fit.beta_per_s == pytest.approx(0.2, rel=0.2)
    # white part: per-sample variance = noise_density^2 / dt
    assert fit.white_variance == pytest.approx(axis.noise_density**2 * RATE, rel=0.05)


def test_white_gyro_noise_density_from_the_allan_deviation() -> None:
    axis = PAPER.axis("gyro_z")
    assert axis.kind == "white"
    drive = _static(SensorModel(axes={"gyro_z": axis}), 1800.0, seed=23, quantised=True)
    x = _series(drive, "gyro_z")
    terms = fit_allan_terms(allan_deviation(x, RATE))
    # ARW read at tau = 1 s (IEEE 952): the density the model states, in rad/s/sqrt(Hz)
    assert terms.white == pytest.approx(axis.noise_density, rel=0.05)
    bias = axis.bias + drive.turn_on_bias["gyro_z"]
    per_sample = axis.noise_density * math.sqrt(RATE)
    assert np.mean(x) == pytest.approx(bias, abs=4 * per_sample / math.sqrt(len(x)))
    lsb = ImuQuantisation().gyro_lsb_rps
    assert np.std(x) == pytest.approx(math.sqrt(per_sample**2 + lsb**2 / 12), rel=0.03)


def test_memsnav_model_on_a_simulated_static_csv(tmp_path: Path) -> None:
    ar_axis = dataclasses.replace(PAPER.axis("accel_x"), noise_density=0.0)
    gyro = PAPER.axis("gyro_z")
    drive = _static(SensorModel(axes={"accel_x": ar_axis, "gyro_z": gyro}), 1800.0, seed=24)
    csv = tmp_path / "static.csv"
    with csv.open("w") as f:
        f.write("time_ns,accel_x,gyro_z\n")
        for s in drive.imu:
            f.write(f"{s.stamp.time_ns},{s.accel_x!r},{s.gyro_z!r}\n")
    out = tmp_path / "model.toml"
    proc = subprocess.run(
        [sys.executable, "-m", "memsnav", "model", str(csv), "--json", "--order", "4",
         "--max-order", "8", "--sensor-model", str(out), "--quiet"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    entries = {e["name"]: e for e in json.loads(proc.stdout)["series"]}
    ar = entries["accel_x"]["ar"]
    assert ar["order"] == 4
    np.testing.assert_allclose(ar["coefficients"], ar_axis.ar_coefficients, atol=0.04)
    assert ar["noise_variance"] == pytest.approx(ar_axis.ar_noise_variance, rel=0.03)
    # the IMU's own oscillator runs 20 ppm fast: the rate comes from the time column
    assert entries["accel_x"]["input_rate_hz"] == pytest.approx(RATE * (1 + 20e-6), rel=1e-6)
    # the sensor-model file it writes holds the same numbers, and the gyro's density
    written = load(out)
    assert written.axis("accel_x").ar_coefficients == pytest.approx(ar["coefficients"])
    assert written.axis("gyro_z").noise_density == pytest.approx(gyro.noise_density, rel=0.05)
