"""AR estimation: agreement with statsmodels, recovery of known models, order selection."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from statsmodels.regression.linear_model import burg as sm_burg
from statsmodels.regression.linear_model import yule_walker as sm_yule_walker
from statsmodels.tsa.stattools import pacf_burg

from calibration import ar
from calibration.stochastic import average_models, fit_ar
from tests.calibration.synth import PAPER_SIGN_AR4, ar_process, gauss_markov


@pytest.fixture(scope="module")
def series() -> np.ndarray:
    return ar_process(PAPER_SIGN_AR4, 0.3, 50_000, seed=11) + 5.0  # a mean, as real data has


def test_burg_matches_statsmodels_every_order(series: np.ndarray) -> None:
    ours = ar.burg(series, 12)
    for order in (1, 2, 4, 7, 12):
        phi, sigma2 = sm_burg(series, order=order, demean=True)
        # statsmodels phi: x_t = sum phi_k x_(t-k) + e; ours in the paper's sign a = -phi
        np.testing.assert_allclose(-ours.coefficients[order], phi, rtol=0, atol=1e-8)
        assert ours.residual_variance[order] == pytest.approx(sigma2, rel=1e-10)
    sm = pacf_burg(series, 12)
    np.testing.assert_allclose(ours.residual_variance, sm.sigma2, rtol=1e-10)


@pytest.mark.parametrize(("adjusted", "sm_method"), [(False, "mle"), (True, "adjusted")])
def test_yule_walker_matches_statsmodels(
    series: np.ndarray, adjusted: bool, sm_method: str
) -> None:
    ours = ar.yule_walker(series, 8, adjusted=adjusted)
    for order in (1, 4, 8):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # result_object deprecation
            phi, sigma = sm_yule_walker(series, order=order, method=sm_method)
        np.testing.assert_allclose(-ours.coefficients[order], phi, rtol=0, atol=1e-8)
        # statsmodels returns the std, not the variance
        assert ours.residual_variance[order] == pytest.approx(sigma**2, rel=1e-9)


@pytest.mark.parametrize("method", ar.METHODS)
def test_ar4_recovered_within_three_standard_errors(method: str) -> None:
    x = ar_process(PAPER_SIGN_AR4, 0.3, 100_000, seed=3)
    fit = fit_ar(x, 20.0, max_order=8, method=method, order=4)
    assert fit.order == 4
    assert np.all(np.abs(fit.coefficients - PAPER_SIGN_AR4) < 3 * fit.std_errors)
    assert fit.noise_variance == pytest.approx(0.09, rel=0.02)
    assert fit.stable


def test_order_selection_on_paper_sized_ar4() -> None:
    """8 h at 20 Hz, as the paper's static datasets: every rule lands on order 4.

    One seeded run.  Over seeds 0..29 the residual-plateau rule and MDL picked 4
    every time; AIC and FPE (not consistent estimators of the order) picked 4 in
    23 of 30 and over-fitted (5, 6 or 9) in the rest - seed 0 is one of those.
    """
    x = ar_process(PAPER_SIGN_AR4, 0.3, 8 * 3600 * 20, seed=1)
    fit = fit_ar(x, 20.0, max_order=20)
    assert fit.order_by["residual"] == 4
    assert fit.order_by["aic"] == 4
    assert fit.order_by["mdl"] == 4
    assert fit.order_by["fpe"] == 4
    assert fit.order == 4
    assert len(fit.residual_variance_by_order) == 21


@pytest.mark.parametrize("seed", [0, 2])
def test_residual_rule_and_mdl_do_not_overfit(seed: int) -> None:
    x = ar_process(PAPER_SIGN_AR4, 0.3, 8 * 3600 * 20, seed=seed)
    fit = fit_ar(x, 20.0, max_order=20)
    assert fit.order_by["residual"] == 4
    assert fit.order_by["mdl"] == 4
    assert fit.order_by["aic"] >= 4  # AIC may over-fit on these seeds, never under-fit


def test_white_noise_picks_order_zero() -> None:
    """The paper's gyro (Figure 13): white noise, nothing to model."""
    x = np.random.default_rng(5).normal(0, 0.01, 50_000)
    fit = fit_ar(x, 20.0, max_order=10)
    assert fit.order == 0
    assert fit.order_by["mdl"] == 0
    assert fit.coefficients.size == 0


def test_plateau_rule_is_explicit() -> None:
    v = np.array([1.0, 0.5, 0.3, 0.2999, 0.29985, 0.2998])
    assert ar.order_by_plateau(v, 0.002) == 2
    assert ar.order_by_plateau(v, 1e-6) == 5


def test_stability_check() -> None:
    assert ar.is_stable(PAPER_SIGN_AR4)
    assert not ar.is_stable([-1.0])  # random walk: pole on the unit circle
    assert not ar.is_stable([-2.5, 1.5])  # poles 1 and 1.5
    assert ar.poles([-0.5]).tolist() == [0.5]


def test_criteria_formulas() -> None:
    v = np.array([2.0, 1.0, 0.9])
    c = ar.criteria(v, 100)
    assert c["fpe"][1] == pytest.approx(1.0 * 102 / 98)
    assert c["aic"][2] == pytest.approx(100 * np.log(0.9) + 4)
    assert c["mdl"][2] == pytest.approx(100 * np.log(0.9) + 2 * np.log(100))


def test_ar1_is_gauss_markov() -> None:
    rate, beta, sigma = 20.0, 0.5, 0.02
    x = gauss_markov(sigma, beta, rate, 200_000, seed=9)
    fit = fit_ar(x, rate, max_order=5, order=1)
    s, b = ar.gauss_markov_from_ar1(float(fit.coefficients[0]), fit.noise_variance, rate)
    assert s == pytest.approx(sigma, rel=0.1)
    assert b == pytest.approx(beta, rel=0.1)
    with pytest.raises(ValueError, match="not a Gauss-Markov"):
        ar.gauss_markov_from_ar1(0.3, 1.0, rate)


def test_average_over_records() -> None:
    records = [ar_process(PAPER_SIGN_AR4, 0.3, 20_000, seed=s) for s in range(10)]
    avg = average_models(records, 20.0, order=4)
    assert avg.records == 10
    assert avg.stable
    assert np.all(np.abs(avg.coefficients - PAPER_SIGN_AR4) < 4 * avg.coefficients_std)
    np.testing.assert_allclose(avg.coefficients, PAPER_SIGN_AR4, atol=0.02)


def test_bad_input_errors() -> None:
    with pytest.raises(ValueError, match="too short"):
        ar.burg(np.arange(5.0), 4)
    with pytest.raises(ValueError, match="NaN"):
        ar.burg(np.array([1.0, np.nan] * 50), 2)
    with pytest.raises(ValueError, match="unknown AR method"):
        ar.estimate(np.random.default_rng(0).normal(size=100), 2, "magic")


def _orders_over_seeds(a: np.ndarray, n: int, seeds: range) -> tuple[list[int], list[int]]:
    """(rule's order, the old rule's order) per seed; the old rule ignored N."""
    new, old = [], []
    for seed in seeds:
        x = (
            ar_process(a, 1.0, n, seed=seed)
            if a.size
            else np.random.default_rng(seed).normal(size=n)
        )
        v = ar.burg(x, 20).residual_variance
        new.append(ar.order_by_plateau(v, ar.DEFAULT_PLATEAU, n))
        old.append(ar.order_by_plateau(v, ar.DEFAULT_PLATEAU))
    return new, old


def test_plateau_rule_does_not_overfit_short_white_records() -> None:
    """4000 white samples (200 s at 20 Hz): the old rule picked orders 1-20 in 189 of 200
    seeds, because 20 orders of chance reductions (about 1/N each) pass a 0.2 % plateau.
    The rule now also allows what chance gives (chi^2_m / N); over seeds 1000-1199 it
    picked 0 for white and 4 for the paper's AR(4) in 200 and 196 of 200 (old: 11 and 20).
    """
    new, old = _orders_over_seeds(np.zeros(0), 4000, range(30))
    assert new.count(0) >= 29
    assert old.count(0) <= 5
    new, old = _orders_over_seeds(PAPER_SIGN_AR4, 4000, range(30))
    assert new.count(4) >= 28
    assert old.count(4) <= 8
    assert all(a <= b for a, b in zip(new, old, strict=True))  # never a higher order


def test_fit_ar_picks_white_for_a_short_white_gyro() -> None:
    """--kind auto writes "white" only if the residual rule says 0 (reviewer's w4k_1)."""
    x = np.random.default_rng(1).normal(0, 3e-3, 4000)
    assert fit_ar(x, 20.0, max_order=20).order_by["residual"] == 0
