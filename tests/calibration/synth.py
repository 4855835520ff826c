"""Seeded synthetic sensor noise with known parameters, for the calibration tests."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import signal

FloatArray = NDArray[np.float64]

# the reference AR(4) of shared/reference/navigation.md 3.1, in the paper's sign
PAPER_SIGN_AR4 = np.array([-0.75, 0.5, -0.2, 0.1])


def ar_process(a: FloatArray, noise_std: float, n: int, seed: int, burn: int = 2000) -> FloatArray:
    """X_t + a_1 X_(t-1) + ... = e_t (paper sign), stationary (burn-in dropped)."""
    e = np.random.default_rng(seed).normal(0.0, noise_std, n + burn)
    x = signal.lfilter([1.0], np.concatenate(([1.0], a)), e)
    return np.asarray(x[burn:], dtype=np.float64)


def gauss_markov(sigma: float, beta: float, rate_hz: float, n: int, seed: int) -> FloatArray:
    """Exactly discretised first-order GM, started in its stationary distribution."""
    rng = np.random.default_rng(seed)
    phi = np.exp(-beta / rate_hz)
    w = rng.normal(0.0, sigma * np.sqrt(1.0 - phi * phi), n)
    w[0] = rng.normal(0.0, sigma)
    return np.asarray(signal.lfilter([1.0], [1.0, -phi], w), dtype=np.float64)


def white(density: float, rate_hz: float, n: int, seed: int) -> FloatArray:
    """White rate noise of density N (unit*sqrt(s)): per-sample sigma N*sqrt(rate)."""
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, density * np.sqrt(rate_hz), n)


def rate_random_walk(k: float, rate_hz: float, n: int, seed: int) -> FloatArray:
    """Random walk of the rate: AVAR = K^2 tau / 3."""
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0.0, k / np.sqrt(rate_hz), n))


def flicker(b: float, rate_hz: float, n: int, seed: int) -> FloatArray:
    """Flicker (bias-instability) rate noise: two-sided PSD B^2 / (2 pi f), AVAR floor
    (2 ln2 / pi) B^2 (IEEE 952).  Shaped white noise in the frequency domain."""
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n, 1.0 / rate_hz)
    spectrum = np.fft.rfft(rng.normal(0.0, 1.0, n))
    gain = np.zeros_like(f)
    # one-sided PSD B^2/(pi f); unit white noise has one-sided PSD 2/rate
    gain[1:] = np.sqrt(b**2 / (np.pi * f[1:]) * rate_hz / 2.0)
    return np.asarray(np.fft.irfft(spectrum * gain, n), dtype=np.float64)
