"""First-order Gauss-Markov fit and autocorrelation."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.correlation import autocorrelation, fit_gauss_markov, psd
from tests.calibration.synth import gauss_markov, white

RATE = 20.0
N = 2 * 3600 * 20


@pytest.mark.parametrize("method", ["acf", "ar1"])
def test_sigma_and_beta_within_ten_percent(method: str) -> None:
    sigma, beta = 0.01, 1.0
    x = gauss_markov(sigma, beta, RATE, N, seed=21)
    fit = fit_gauss_markov(x, RATE, method)
    assert fit.sigma == pytest.approx(sigma, rel=0.1)
    assert fit.beta_per_s == pytest.approx(beta, rel=0.1)
    assert fit.method  # stated in words


def test_acf_fit_is_not_biased_by_white_noise() -> None:
    sigma, beta = 0.01, 1.0
    x = gauss_markov(sigma, beta, RATE, N, seed=22) + white(0.005 / np.sqrt(RATE), RATE, N, 23)
    fit = fit_gauss_markov(x, RATE, "acf")
    assert fit.sigma == pytest.approx(sigma, rel=0.1)
    assert fit.beta_per_s == pytest.approx(beta, rel=0.1)
    assert fit.white_variance == pytest.approx(0.005**2, rel=0.2)
    assert "lag 0 excluded" in fit.method
    # the AR(1) shortcut is biased by the white noise: sigma absorbs it
    naive = fit_gauss_markov(x, RATE, "ar1")
    assert naive.sigma > 1.05 * sigma


def test_discretisation_is_exact() -> None:
    fit = fit_gauss_markov(gauss_markov(0.005, 1 / 50, 100.0, 50_000, 1), 100.0, "ar1")
    phi, q = fit.discrete(0.01)
    assert phi == pytest.approx(np.exp(-0.01 * fit.beta_per_s))
    assert q == pytest.approx(fit.sigma**2 * (1 - phi**2))


def test_white_series_is_refused() -> None:
    with pytest.raises(ValueError, match="white"):
        # differenced white noise: lag-1 correlation -0.5
        fit_gauss_markov(np.diff(np.random.default_rng(0).normal(size=20_001)), RATE)


def test_autocorrelation_and_psd() -> None:
    x = gauss_markov(1.0, 2.0, RATE, 100_000, seed=4)
    rho = autocorrelation(x, 40)
    assert rho[0] == 1.0
    lags = np.arange(41) / RATE
    np.testing.assert_allclose(rho, np.exp(-2.0 * lags), atol=0.03)
    # agrees with the direct sum
    d = x - x.mean()
    assert rho[7] == pytest.approx(float(d[:-7] @ d[7:]) / float(d @ d), rel=1e-9)
    f, p = psd(x, RATE)
    # one-sided GM PSD 4 sigma^2 beta / (omega^2 + beta^2) near f = 0.1 Hz
    k = int(np.argmin(np.abs(f - 0.1)))
    expected = 4 * 2.0 / ((2 * np.pi * f[k]) ** 2 + 4.0)
    assert p[k] == pytest.approx(expected, rel=0.25)
