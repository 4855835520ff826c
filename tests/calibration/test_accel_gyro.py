"""Least-squares calibration: accelerometer (static, rotating table) and gyro (rate table)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calibration.accel import (
    PAPER_GRAVITY,
    calibrate_rotating,
    calibrate_static,
    face_reference,
    gravity_reference,
    position_means,
)
from calibration.gyro import calibrate_rate_table, paper_schedule_deg_s, step_means
from calibration.prepare import ModelInputError

G = PAPER_GRAVITY
# Table 2 means: bias 2.3961 / 2.4233 / 2.0901 mg, S.F. -0.093 / -0.1284 / -0.0962 %
BIAS = np.array([2.3961, 2.4233, 2.0901]) * 1e-3 * G
SF = np.array([-0.093, -0.1284, -0.0962]) * 1e-2
FACES = ("+x", "-x", "+y", "-y", "+z", "-z")


def _positions() -> np.ndarray:
    faces = [face_reference(f, G) for f in FACES]
    tilted = [
        gravity_reference(math.radians(r), math.radians(p), G)
        for r, p in ((30, 0), (0, 45), (-20, -60), (120, 10))
    ]
    return np.array(faces + tilted)


def test_reference_conventions() -> None:
    np.testing.assert_allclose(gravity_reference(0.0, 0.0, G), [0, 0, -G])  # level: z down
    np.testing.assert_allclose(gravity_reference(0.0, math.pi / 2, G), [G, 0, 0], atol=1e-12)
    np.testing.assert_allclose(face_reference("-z", G), [0, 0, -G])
    with pytest.raises(ModelInputError, match="expected"):
        face_reference("up")


def test_static_noise_free_recovers_bias_and_scale_factor() -> None:
    ref = _positions()
    measured = (1 + SF) * ref + BIAS
    cal = calibrate_static(measured, ref)
    for i, axis in enumerate(("accel_x", "accel_y", "accel_z")):
        assert abs(cal[axis].bias - BIAS[i]) < 1e-6
        assert abs(cal[axis].scale_factor - SF[i]) < 1e-6
        assert cal[axis].residual_rms < 1e-9


def test_static_noisy_within_stated_uncertainty() -> None:
    rng = np.random.default_rng(42)
    ref = np.repeat(_positions(), 5, axis=0)
    measured = (1 + SF) * ref + BIAS + rng.normal(0, 0.003, ref.shape)  # ~0.3 mg per mean
    cal = calibrate_static(measured, ref)
    for i, axis in enumerate(("accel_x", "accel_y", "accel_z")):
        c = cal[axis]
        assert abs(c.bias - BIAS[i]) < 3 * c.bias_sigma
        assert abs(c.scale_factor - SF[i]) < 3 * c.scale_factor_sigma
        assert c.bias_sigma == pytest.approx(0.003 / math.sqrt(50), rel=0.5)


def test_position_means_groups_rows_by_reference() -> None:
    ref = np.array([[0, 0, -1], [0, 0, -1], [0, 0, 1], [0, 0, 1], [0, 0, 1.0]])
    samples = np.array([[1, 2, 3], [3, 4, 5], [0, 0, 0], [0, 0, 3], [0, 0, 6.0]])
    means, refs, counts = position_means(samples, ref)
    assert refs.tolist() == [[0, 0, -1], [0, 0, 1]]
    assert counts.tolist() == [2, 3]
    assert means.tolist() == [[2, 3, 4], [0, 0, 3]]


def test_static_needs_two_distinct_references() -> None:
    ref = np.array([face_reference("-z")] * 4)
    with pytest.raises(ModelInputError, match="separate bias from scale factor"):
        calibrate_static(ref + 0.01, ref)


def _rotation(rate_deg_s: float, seconds: float, noise: float, seed: int) -> tuple:
    rng = np.random.default_rng(seed)
    t = np.arange(0, seconds, 1 / 20.0)
    w = math.radians(rate_deg_s)
    true = np.column_stack([G * np.cos(w * t + 0.4), G * np.sin(w * t + 0.4), np.zeros_like(t)])
    measured = (1 + SF) * true + BIAS + rng.normal(0, noise, true.shape)
    return t, measured, w


def test_rotating_table_noise_free() -> None:
    t, measured, w = _rotation(12.0, 120.0, 0.0, 1)
    result = calibrate_rotating(t, measured, ("accel_x", "accel_y", "accel_z"), G)
    assert result.rate_rad_s == pytest.approx(w, rel=1e-9)
    for i, axis in enumerate(("accel_x", "accel_y")):
        assert abs(result.axes[axis].bias - BIAS[i]) < 1e-6
        assert abs(result.axes[axis].scale_factor - SF[i]) < 1e-6
    z = result.axes["accel_z"]  # along the rotation axis: bias only
    assert z.scale_factor is None
    assert abs(z.bias - BIAS[2]) < 1e-9


def test_rotating_table_noisy_within_stated_uncertainty() -> None:
    t, measured, w = _rotation(12.0, 120.0, 0.02, 2)  # 2 mg noise per sample
    result = calibrate_rotating(t, measured, ("accel_x", "accel_y", "accel_z"), G)
    assert result.rate_rad_s == pytest.approx(w, rel=1e-4)
    for i, axis in enumerate(("accel_x", "accel_y")):
        c = result.axes[axis]
        assert abs(c.bias - BIAS[i]) < 3 * c.bias_sigma
        assert abs(c.scale_factor - SF[i]) < 3 * c.scale_factor_sigma + 1e-5


def test_rotating_table_needs_a_full_turn() -> None:
    t, measured, _ = _rotation(2.0, 60.0, 0.0, 1)  # 120 degrees only
    with pytest.raises(ModelInputError, match="less than one revolution"):
        calibrate_rotating(t, measured, ("accel_x", "accel_y", "accel_z"), G)


def test_paper_schedule() -> None:
    rates = paper_schedule_deg_s()
    assert len(rates) == 33
    assert rates[:3] == (0.0, 10.0, 20.0)
    assert rates[8] == 80.0
    assert rates[24] == -80.0
    assert rates[-1] == 0.0


# Table 3 means: bias 0.2813 deg/s, S.F. -0.3984 %
GYRO_BIAS = math.radians(0.2813)
GYRO_SF = -0.3984e-2


def _rate_table_run(noise: float, seed: int, lead_s: float = 0.0) -> tuple:
    rng = np.random.default_rng(seed)
    rates = np.radians(paper_schedule_deg_s())
    t = np.arange(0, lead_s + 33 * 20.0, 1 / 20.0)
    step = np.clip(((t - lead_s) // 20.0).astype(int), 0, 32)
    true = np.where(t < lead_s, 0.0, rates[step])
    # the table takes a few seconds to reach each rate: garbage in the settle window
    settling = ((t - lead_s) % 20.0) < 3.0
    true = np.where(settling & (t >= lead_s), true * 0.5, true)
    measured = (1 + GYRO_SF) * true + GYRO_BIAS + rng.normal(0, noise, t.size)
    return t, measured, rates


def test_rate_table_noise_free() -> None:
    t, x, rates = _rate_table_run(0.0, 1)
    result = calibrate_rate_table(t, x, rates)
    c = result.calibration
    assert abs(c.bias - GYRO_BIAS) < 1e-6
    assert abs(c.scale_factor - GYRO_SF) < 1e-6
    assert c.observations == 33
    assert result.steps.counts.tolist() == [200] * 33  # 10 s at 20 Hz each


def test_rate_table_noisy_within_stated_uncertainty() -> None:
    t, x, rates = _rate_table_run(math.radians(0.5), 2)
    c = calibrate_rate_table(t, x, rates).calibration
    assert abs(c.bias - GYRO_BIAS) < 3 * c.bias_sigma
    assert abs(c.scale_factor - GYRO_SF) < 3 * c.scale_factor_sigma


def test_rate_table_finds_the_start() -> None:
    t, x, rates = _rate_table_run(math.radians(0.05), 3, lead_s=7.3)
    result = calibrate_rate_table(t, x, rates, start_s=None)
    # any start that puts every sample window in the stable part is right: 0.3..7.3 s here
    assert 0.3 - 0.11 <= result.steps.start_s <= 7.3 + 0.11
    assert abs(result.calibration.scale_factor - GYRO_SF) < 1e-4
    assert abs(result.calibration.bias - GYRO_BIAS) < 1e-4
    naive = calibrate_rate_table(t, x, rates, start_s=0.0).calibration  # windows hit settling
    assert abs(naive.scale_factor - GYRO_SF) > 1e-2


def test_rate_table_run_too_short() -> None:
    t, x, rates = _rate_table_run(0.0, 1)
    with pytest.raises(ModelInputError, match="shorter than the schedule"):
        step_means(t[: t.size // 2], x[: t.size // 2], rates)
    bad = x.copy()
    bad[100] = math.nan
    with pytest.raises(ModelInputError, match="NaN"):
        calibrate_rate_table(t, bad, rates)
