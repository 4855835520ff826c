"""Bad input gets clear errors or warnings, never a silent wrong fit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calibration.prepare import (
    ModelInputError,
    block_mean,
    prepare,
    triad_unit_warning,
    unit_for_gain,
)
from calibration.stochastic import model_series
from tests.calibration.synth import PAPER_SIGN_AR4, ar_process, white

RATE = 20.0


def test_too_short() -> None:
    with pytest.raises(ModelInputError, match="too short"):
        prepare(np.random.default_rng(0).normal(size=50), RATE, "accel_x")


def test_nans_named_and_counted() -> None:
    x = np.random.default_rng(0).normal(size=1000)
    x[[10, 20, 30]] = math.nan
    with pytest.raises(ModelInputError, match=r"accel_x: 3 of 1000 samples are NaN"):
        prepare(x, RATE, "accel_x")


def test_constant_signal() -> None:
    with pytest.raises(ModelInputError, match="constant"):
        prepare(np.full(1000, 9.808), RATE, "accel_z")


def test_bad_rate_and_warmup() -> None:
    x = np.random.default_rng(0).normal(size=1000)
    with pytest.raises(ModelInputError, match="sample rate"):
        prepare(x, 0.0)
    with pytest.raises(ModelInputError, match="warm-up"):
        prepare(x, RATE, warmup_s=49.0)


def test_trend_is_removed_and_reported() -> None:
    n = 20_000
    t = np.arange(n) / RATE
    x = white(0.001, RATE, n, seed=1) + 0.0002 * t  # 0.72 unit/h drift
    p = prepare(x, RATE, "gyro_z", "rad/s")
    assert p.trend_per_hour == pytest.approx(0.72, rel=0.02)
    assert any("non-stationary" in w and "removed" in w for w in p.warnings)
    assert abs(np.polyfit(t, p.values, 1)[0]) < 1e-9
    kept = prepare(x, RATE, "gyro_z", "rad/s", detrend=False)
    assert any("NOT removed" in w for w in kept.warnings)


def test_trend_corrupts_model_unless_removed() -> None:
    n = 40_000
    t = np.arange(n) / RATE
    x = white(0.001, RATE, n, seed=2) + 0.0005 * t
    detrended = model_series(x, RATE, "gyro_z", "rad/s", max_order=6)
    assert detrended.ar.order == 0  # white after detrending
    assert detrended.warnings  # and the trend is reported


@pytest.mark.parametrize(
    ("values", "unit", "hint"),
    [
        (2.0 + np.random.default_rng(1).normal(0, 0.05, 2000), "rad/s", "deg/s"),  # deg/s data
        (9808 + np.random.default_rng(2).normal(0, 2, 2000), "m/s^2", "mg"),  # mg data
        (1.0 + np.random.default_rng(3).normal(0, 2e-5, 2000), "m/s^2", "g"),  # g data
    ],
)
def test_wrong_units_warn(values: np.ndarray, unit: str, hint: str) -> None:
    p = prepare(values, RATE, "axis", unit)
    assert any(f"--unit {hint}" in w for w in p.warnings)


def test_plausible_si_gives_no_unit_warning() -> None:
    gyro = 0.004 + np.random.default_rng(4).normal(0, 0.002, 2000)
    accel = -9.80 + np.random.default_rng(5).normal(0, 0.01, 2000)
    assert prepare(gyro, RATE, "g", "rad/s").warnings == ()
    assert prepare(accel, RATE, "a", "m/s^2").warnings == ()


def test_averaging_to_the_bias_time_scale() -> None:
    x = np.arange(100.0)
    np.testing.assert_array_equal(block_mean(x, 10), np.arange(4.5, 100, 10))
    y = ar_process(PAPER_SIGN_AR4, 0.3, 20_000, seed=1)
    p = prepare(y, 100.0, average_to_hz=10.0)
    assert p.averaging == 10
    assert p.rate_hz == 10.0
    assert p.band_hz == pytest.approx(4.43)
    assert p.values.size == 2000
    with pytest.raises(ModelInputError, match="leaves"):
        prepare(y[:5000], 100.0, average_to_hz=1.0)


def test_warmup_is_cut() -> None:
    x = white(0.001, RATE, 10_000, seed=3)
    x[:2000] += np.linspace(0.05, 0, 2000)  # warm-up transient
    p = prepare(x, RATE, warmup_s=100.0)
    assert p.values.size == 8000
    assert p.warmup_s == 100.0


def test_random_walk_is_flagged_as_unit_root() -> None:
    rw = np.cumsum(np.random.default_rng(6).normal(0, 1e-4, 5000))
    m = model_series(rw, RATE, "gyro_z", "rad/s", max_order=3, detrend=False)
    assert any("unit root" in w for w in m.warnings)


@pytest.mark.parametrize("method", ["burg", "ls"])
def test_explosive_record_is_not_fitted_silently(method: str) -> None:
    """A diverging record has no stationary AR model: the fit says so."""
    rng = np.random.default_rng(7)
    x = np.zeros(400)
    for i in range(1, x.size):  # explosive AR(1): x_t = 1.01 x_(t-1) + e_t
        x[i] = 1.01 * x[i - 1] + rng.normal()
    m = model_series(x, RATE, "gyro_z", "", max_order=1, method=method, detrend=False)
    assert m.ar.pole_radius > 0.99
    assert any("unit root" in w or "NOT stable" in w for w in m.warnings)
    assert any("non-stationary" in w for w in m.warnings)


def test_order_at_the_maximum_is_warned() -> None:
    x = ar_process(PAPER_SIGN_AR4, 0.3, 50_000, seed=8)
    m = model_series(x, RATE, "accel_x", "m/s^2", max_order=2)
    assert m.ar.order == 2
    assert any("has not levelled off" in w for w in m.warnings)


def test_accelerometer_triad_magnitude_names_the_unit() -> None:
    assert triad_unit_warning({"accel_x": 0.1, "accel_y": -0.2, "accel_z": -9.80}) is None
    in_g = triad_unit_warning({"accel_x": 0.01, "accel_y": 0.02, "accel_z": -1.0})
    assert in_g is not None and "--unit g" in in_g
    in_mg = triad_unit_warning({"accel_x": 10.0, "accel_y": 20.0, "accel_z": -1000.0})
    assert in_mg is not None and "--unit mg" in in_mg
    assert triad_unit_warning({"accel_x": 0.0, "gyro_z": 1.0}) is None


def test_paper_gyro_bias_logged_in_deg_per_s_is_caught() -> None:
    """Table 3's 0.28 deg/s bias, logged in deg/s and read as rad/s."""
    x = 0.2813 + np.random.default_rng(9).normal(0, 0.05, 4000)
    assert any("--unit deg/s" in w for w in prepare(x, RATE, "gyro_z", "rad/s").warnings)


def test_record_of_exactly_the_minimum_is_accepted() -> None:
    """200 samples were refused with "leaves 200 samples (need >= 200)"."""
    x = white(0.001, RATE, 200, seed=1)
    assert prepare(x, RATE, "accel_x").values.size == 200
    with pytest.raises(ModelInputError, match=r"leaves 199 samples \(need >= 200\)"):
        prepare(x, RATE, "accel_x", warmup_s=0.05)


def test_warmup_longer_than_the_record_says_so() -> None:
    """It said "leaves -96000 samples"."""
    with pytest.raises(ModelInputError, match=r"^accel_x: warm-up of 5000 s is longer than the "):
        prepare(white(0.001, RATE, 4000, seed=1), RATE, "accel_x", warmup_s=5000.0)
    with pytest.raises(ModelInputError, match="warm-up must be >= 0 s"):
        prepare(white(0.001, RATE, 4000, seed=1), RATE, "accel_x", warmup_s=-1.0)


def test_constant_message_has_a_plain_number() -> None:
    with pytest.raises(ModelInputError) as info:
        prepare(np.full(1000, 0.5), RATE, "accel_x")
    assert "constant (0.5);" in str(info.value)  # was "constant (np.float64(0.5))"


def test_unit_for_gain_is_the_one_check_of_model_and_calibrate() -> None:
    assert unit_for_gain(1 / 9.808, "m/s^2") == "g"  # local gravity, not standard: within 20 %
    assert unit_for_gain(1000 / 9.80665, "m/s^2") == "mg"
    assert unit_for_gain(180 / math.pi, "rad/s") == "deg/s"
    assert unit_for_gain(-180 / math.pi, "rad/s") == "deg/s"  # and reversed
    assert unit_for_gain(9.80665, "m/s^2", given="g") == "m/s^2"  # --unit g on m/s^2 data
    assert unit_for_gain(3.0, "m/s^2") is None
    assert unit_for_gain(0.0, "rad/s") is None
    # the model's triad check names the same unit, and knows what --unit was given
    in_g = triad_unit_warning({"accel_x": 0.0, "accel_y": 0.0, "accel_z": -96.2}, given="g")
    assert in_g is not None and "--unit m/s^2" in in_g
