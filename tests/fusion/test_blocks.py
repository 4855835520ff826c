"""Bias-model blocks: exact GM discretisation, AR companion form in the paper's sign."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion.blocks import AutoRegressive, GaussMarkov, RandomConstant, White, companion


def test_gauss_markov_exact_discretisation_keeps_stationary_variance() -> None:
    gm = GaussMarkov(sigma=0.005, beta_per_s=1 / 50)
    for dt in (0.001, 0.01, 0.05, 1.0, 7.3):
        phi, q = gm.transition(dt)
        assert phi[0, 0] == pytest.approx(math.exp(-dt / 50))
        assert q[0, 0] == pytest.approx(0.005**2 * (1 - math.exp(-2 * dt / 50)))
        # P = sigma^2 is a fixed point for any dt: the rate does not change the process
        assert phi[0, 0] ** 2 * 0.005**2 + q[0, 0] == pytest.approx(0.005**2)


def test_companion_matrix_uses_paper_sign() -> None:
    # X_t + a1 X_{t-1} + a2 X_{t-2} = e_t  ->  X_t = -a1 X_{t-1} - a2 X_{t-2} + e_t
    c = companion((-0.75, 0.5))
    assert c.tolist() == [[0.75, -0.5], [1.0, 0.0]]
    x = np.array([2.0, 1.0])
    assert (c @ x)[0] == pytest.approx(0.75 * 2 - 0.5 * 1)


def test_ar_steps_and_stationary_covariance_match_simulation() -> None:
    ar = AutoRegressive((-0.75, 0.5, -0.2, 0.1), noise_variance=0.09, rate_hz=20.0)
    phi2, q2 = ar.transition(0.1, steps=2)
    phi1, q1 = ar.transition(0.05, steps=1)
    np.testing.assert_allclose(phi2, phi1 @ phi1)
    np.testing.assert_allclose(q2, phi1 @ q1 @ phi1.T + q1)
    assert ar.transition(0.01, steps=0)[0].tolist() == np.eye(4).tolist()
    # stationary variance of element 0 equals a long simulation's
    rng = np.random.default_rng(4)
    x = np.zeros(4)
    values = []
    c = companion(ar.coefficients)
    for _ in range(60_000):
        x = c @ x
        x[0] += rng.normal(0, 0.3)
        values.append(x[0])
    assert np.var(values[1000:]) == pytest.approx(ar.initial_covariance()[0, 0], rel=0.05)
    assert ar.ticks(0, 1_000_000_000) == 20
    with pytest.raises(ValueError, match="not stable"):
        AutoRegressive((-1.5, 0.2), 1.0, 10.0)


def test_random_constant_and_white() -> None:
    phi, q = RandomConstant(0.01).transition(0.5)
    assert phi[0, 0] == 1.0 and q[0, 0] == 0.0
    phi, q = White(1e-3).transition(0.04)
    # integrated over dt, the white state has the density's variance density^2 * dt
    assert phi[0, 0] == 0.0 and q[0, 0] * 0.04**2 == pytest.approx(1e-6 * 0.04)
