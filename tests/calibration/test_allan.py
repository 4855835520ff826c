"""Allan deviation: agreement with allantools, recovery of IEEE 952 noise terms."""

from __future__ import annotations

import math

import allantools
import numpy as np
import pytest

from calibration import allan
from tests.calibration.synth import flicker, gauss_markov, rate_random_walk, white

RATE = 20.0
N = 3600 * 20  # one hour at 20 Hz


@pytest.mark.parametrize("taus", ["octave", "decade", "dense"])
def test_matches_allantools_oadev_on_rate_data(taus: str) -> None:
    x = 0.3 + white(0.002, RATE, 40_000, seed=1) + rate_random_walk(1e-4, RATE, 40_000, seed=2)
    ours = allan.allan_deviation(x, RATE, taus)
    t2, ad, ade, n = allantools.oadev(x, rate=RATE, data_type="freq", taus=ours.taus)
    np.testing.assert_array_equal(t2, ours.taus)
    np.testing.assert_array_equal(n, ours.n)
    assert np.max(np.abs(ours.adev / ad - 1.0)) < 1e-9
    assert np.max(np.abs(ours.error / ade - 1.0)) < 1e-9


def test_first_point_is_the_sample_std() -> None:
    """The classic confusion (allantools #137): with rate data, ADEV(tau0) ~ std."""
    x = white(0.002, RATE, N, seed=3)
    ad = allan.allan_deviation(x, RATE, "octave")
    assert ad.taus[0] == pytest.approx(1 / RATE)
    assert ad.adev[0] == pytest.approx(float(np.std(x)), rel=0.01)


def test_white_noise_and_rate_random_walk_recovered() -> None:
    n_true, k_true = 0.002, 1e-3
    x = white(n_true, RATE, N, seed=4) + rate_random_walk(k_true, RATE, N, seed=5)
    terms = allan.fit_terms(allan.allan_deviation(x, RATE, "dense"))
    assert terms.white == pytest.approx(n_true, rel=0.15)
    assert terms.rate_random_walk == pytest.approx(k_true, rel=0.15)


def test_bias_instability_recovered_with_the_0664_convention() -> None:
    n_true, b_true = 0.002, 2e-3
    x = white(n_true, RATE, N, seed=6) + flicker(b_true, RATE, N, seed=7)
    terms = allan.fit_terms(allan.allan_deviation(x, RATE, "dense"))
    assert terms.white == pytest.approx(n_true, rel=0.15)
    assert terms.bias_instability == pytest.approx(b_true, rel=0.15)
    # the floor itself is 0.664 B, not B (allan_variance_ros reports the floor as B)
    assert pytest.approx(0.664, abs=5e-4) == allan.BIAS_INSTABILITY_FACTOR
    lines = terms.model(np.array([10.0]))
    assert lines["bias_instability"][0] == pytest.approx(0.6643 * terms.bias_instability, rel=1e-3)


def test_gauss_markov_curve_peak() -> None:
    """The GM AVAR formula peaks at tau = 1.8926 T with ADEV 0.6174 sigma."""
    taus = np.linspace(0.5, 5.0, 20001)
    adev = np.sqrt(allan.gauss_markov_avar(taus, 1.0, 1.0))
    assert taus[np.argmax(adev)] == pytest.approx(allan.GM_PEAK_TAU, abs=1e-3)
    assert adev.max() == pytest.approx(allan.GM_PEAK_ADEV, abs=1e-4)
    # tau << T: a random walk of K^2 = 2 sigma^2 / T; no cancellation noise
    small = allan.gauss_markov_avar(np.array([1e-6, 1e-3]), 1.0, 1.0)
    np.testing.assert_allclose(small, 2.0 * np.array([1e-6, 1e-3]) / 3.0, rtol=1e-3)


def test_gauss_markov_parameters_from_allan() -> None:
    sigma, beta = 0.01, 1.0 / 5.0
    n = 4 * 3600 * 20
    x = white(0.001, RATE, n, seed=8) + gauss_markov(sigma, beta, RATE, n, seed=9)
    gm = allan.fit_gauss_markov_allan(allan.allan_deviation(x, RATE, "dense"))
    assert gm.sigma == pytest.approx(sigma, rel=0.15)
    assert gm.beta_per_s == pytest.approx(beta, rel=0.25)
    assert gm.white == pytest.approx(0.001, rel=0.1)


def test_explicit_taus_and_errors() -> None:
    x = white(0.002, RATE, 1000, seed=1)
    ad = allan.allan_deviation(x, RATE, [0.05, 0.5, 1.0, 1e6])
    assert ad.taus.tolist() == [0.05, 0.5, 1.0]  # taus beyond the record are dropped
    with pytest.raises(ValueError, match="NaN"):
        allan.allan_deviation(np.array([1.0, math.nan, 2.0, 3.0]), RATE)
    with pytest.raises(ValueError, match="not octave"):
        allan.allan_deviation(x, RATE, "weekly")
    with pytest.raises(ValueError, match="too few"):
        allan.fit_terms(allan.allan_deviation(x[:30], RATE))
