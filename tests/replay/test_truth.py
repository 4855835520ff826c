"""The truth presets' error processes have the statistics their terms state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calibration.allan import allan_deviation, fit_terms
from calibration.correlation import fit_gauss_markov
from replay.sim import truth
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import scenario

RATE = 20.0


def test_flicker_has_the_allan_floor_of_its_bias_instability() -> None:
    b = 1e-3
    x = truth.flicker(400_000, RATE, b, np.random.default_rng(3))
    adev = allan_deviation(x, RATE, "octave")
    middle = adev.adev[(adev.taus >= 0.5) & (adev.taus <= 50)]
    assert np.all(np.abs(middle / (0.664 * b) - 1) < 0.15), middle / (0.664 * b)


def test_white_and_rate_random_walk_are_recovered_by_the_allan_fit() -> None:
    axis = truth.AxisTruth(
        "m/s^2", 0.0, 0.0, 0.0,
        (truth.White(2e-3, "test"), truth.RateRandomWalk(5e-5, "test")),
    )  # fmt: skip
    x = axis.errors(300_000, RATE, np.random.default_rng(4))
    terms = fit_terms(allan_deviation(x, RATE, "octave"))
    assert terms.white == pytest.approx(2e-3, rel=0.1)
    assert terms.rate_random_walk == pytest.approx(5e-5, rel=0.3)


def test_pure_gm_preset_is_recovered_by_the_gauss_markov_fit() -> None:
    accel = truth.preset("pure-gm").axes["accel_x"]
    (gm,) = [t for t in accel.terms if isinstance(t, truth.GaussMarkov)]
    x = accel.errors(round(4 * 3600 * RATE), RATE, np.random.default_rng(5))
    fit = fit_gauss_markov(x, RATE)
    assert fit.sigma == pytest.approx(gm.sigma, rel=0.2)
    assert fit.correlation_time_s == pytest.approx(gm.tau_s, rel=0.35)


def test_warm_up_decays_and_starts_later_are_warm() -> None:
    axis = truth.AxisTruth("m/s^2", 0.0, 0.0, 0.0, (truth.WarmUp(1.0, 600.0, "test"),))
    cold = axis.errors(100, RATE, np.random.default_rng(6))
    warm = axis.errors(100, RATE, np.random.default_rng(6), start_s=6000.0)
    assert abs(warm[0]) == pytest.approx(abs(cold[0]) * math.exp(-10), rel=1e-6)


def test_every_term_of_every_preset_names_its_source() -> None:
    assert {"pure-gm", "composite"} <= set(truth.PRESETS)
    for preset in truth.PRESETS.values():
        assert set(preset.axes) >= {"accel_x", "accel_y", "gyro_z"}
        for axis in preset.axes.values():
            for term in axis.terms:
                assert term.source.startswith("[")
    kinds = {type(t) for t in truth.preset("composite").axes["accel_x"].terms}
    assert {truth.White, truth.Flicker, truth.GaussMarkov, truth.RateRandomWalk} <= kinds
    pure = {type(t) for t in truth.preset("pure-gm").axes["accel_x"].terms}
    assert pure == {truth.White, truth.GaussMarkov}  # the filter's own GM family
    with pytest.raises(ValueError, match="unknown truth preset"):
        truth.preset("nope")


def test_a_drive_draws_its_imu_errors_from_the_truth_preset() -> None:
    trajectory = scenario("paper", 1, duration_s=60.0)
    plain = simulate_drive(trajectory, seed=1)
    drawn = simulate_drive(trajectory, seed=1, imu_truth=truth.preset("composite-strong"))
    a = np.array([s.accel_x for s in plain.imu])
    b = np.array([s.accel_x for s in drawn.imu])
    assert a.shape == b.shape and not np.allclose(a, b)
    # same trajectory: the difference is the error process alone, a few mg
    assert 1e-4 < float(np.std(a - b)) < 0.2
