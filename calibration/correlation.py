"""Autocorrelation, power spectral density and the first-order Gauss-Markov fit.

* :func:`autocorrelation`: the biased sample autocovariance by FFT
  (r_k = sum_t x_t x_{t+k} / N, demeaned), normalised by r_0 as in the
  paper's Figures 10-11.
* :func:`psd`: Welch estimate, one-sided, unit^2/Hz.
* :func:`fit_gauss_markov`: R(tau) = sigma^2 exp(-beta |tau|) (paper eq. 5).
  Method ``"acf"`` (the default) is a least-squares fit of that curve to the
  sample autocovariance at lags 1..L, where L is about three correlation
  times (the first lag where r_k < r_1 e^-3, at most N/10).  Lag 0 is left
  out so white noise on top of the GM process does not bias sigma; the
  white part is reported as ``white_variance = r_0 - sigma^2``.  Method
  ``"ar1"`` reads the same parameters off the lag-1 correlation (exact for a
  sampled GM process with no white noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, signal

from calibration.ar import autocovariance
from calibration.prepare import ModelInputError

FloatArray = NDArray[np.float64]

GM_METHODS = ("acf", "ar1")


def autocorrelation(x: FloatArray, max_lag: int | None = None) -> FloatArray:
    """Normalised autocorrelation rho_0..rho_max_lag (rho_0 = 1) of a series."""
    data = np.asarray(x, dtype=np.float64)
    data = data - data.mean()
    lag = data.size - 1 if max_lag is None else min(max_lag, data.size - 1)
    acov = autocovariance(data, lag)
    if acov[0] <= 0:
        raise ModelInputError("autocorrelation of a constant series is undefined")
    return np.asarray(acov / acov[0], dtype=np.float64)


def psd(x: FloatArray, rate_hz: float) -> tuple[FloatArray, FloatArray]:
    """(frequency Hz, one-sided PSD unit^2/Hz) by Welch's method (Hann, 50 % overlap)."""
    data = np.asarray(x, dtype=np.float64)
    segment = min(data.size, max(256, 1 << int(math.log2(max(data.size // 16, 1)))))
    freq, power = signal.welch(data, fs=rate_hz, nperseg=segment, detrend="constant")
    return np.asarray(freq, dtype=np.float64), np.asarray(power, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class GaussMarkovFit:
    sigma: float  # steady-state 1-sigma (unit)
    beta_per_s: float  # 1 / correlation time (1/s)
    white_variance: float  # lag-0 excess: white noise on top of the GM process (unit^2)
    method: str  # how it was fitted, in words
    lags_used: int

    @property
    def correlation_time_s(self) -> float:
        return 1.0 / self.beta_per_s

    def discrete(self, dt_s: float) -> tuple[float, float]:
        """Exact discretisation: b_k = phi b_(k-1) + w_k, returns (phi, Var(w))."""
        phi = math.exp(-self.beta_per_s * dt_s)
        return phi, self.sigma**2 * (1.0 - phi * phi)


def fit_gauss_markov(x: FloatArray, rate_hz: float, method: str = "acf") -> GaussMarkovFit:
    """First-order Gauss-Markov parameters of a (prepared) series."""
    data = np.asarray(x, dtype=np.float64)
    data = data - data.mean()
    if data.size < 20:
        raise ModelInputError("Gauss-Markov fit needs at least 20 samples")
    dt = 1.0 / rate_hz
    cap = max(2, data.size // 10)
    acov = autocovariance(data, cap)
    r0 = float(acov[0])
    if r0 <= 0:
        raise ModelInputError("Gauss-Markov fit: series is constant")
    if acov[1] <= 0:
        raise ModelInputError(
            "Gauss-Markov fit: lag-1 correlation is not positive, the series is white "
            "(or anti-correlated) at this rate: model it as white noise, or average "
            "to a lower rate first"
        )
    if method == "ar1":
        phi = float(acov[1] / r0)
        if phi >= 1.0:
            raise ModelInputError("Gauss-Markov fit: lag-1 correlation is 1 (a random walk?)")
        return GaussMarkovFit(
            sigma=math.sqrt(r0),
            beta_per_s=-math.log(phi) * rate_hz,
            white_variance=0.0,
            method="AR(1): beta = -ln(r_1 / r_0) * rate, sigma^2 = r_0",
            lags_used=1,
        )
    if method != "acf":
        raise ModelInputError(f"unknown Gauss-Markov method {method!r} ({', '.join(GM_METHODS)})")
    below = np.nonzero(acov[1:] < acov[1] * math.exp(-3.0))[0]
    last = int(below[0]) + 1 if below.size else cap
    last = max(last, 3)
    lags = np.arange(1, last + 1)
    tau = lags * dt
    r = acov[1 : last + 1]
    # start values: sigma^2 from r_1, beta from where r falls to r_1/e
    crossing = np.nonzero(r < r[0] / math.e)[0]
    beta0 = 1.0 / (tau[crossing[0]] - tau[0]) if crossing.size and crossing[0] > 0 else rate_hz
    beta0 = min(max(beta0, 1e-6), 10 * rate_hz)

    def model(t: FloatArray, s2: float, beta: float) -> FloatArray:
        return np.asarray(s2 * np.exp(-beta * t), dtype=np.float64)

    try:
        (s2, beta), _ = optimize.curve_fit(
            model,
            tau,
            r,
            p0=(min(float(r[0]) * math.exp(beta0 * tau[0]), 0.999 * r0), beta0),
            # sigma^2 <= r_0: lag 0 holds the GM variance plus any white noise
            bounds=([0.0, 1e-9], [r0, np.inf]),
            maxfev=5000,
        )
    except RuntimeError as exc:
        raise ModelInputError(f"Gauss-Markov fit did not converge: {exc}") from None
    return GaussMarkovFit(
        sigma=math.sqrt(float(s2)),
        beta_per_s=float(beta),
        white_variance=max(0.0, r0 - float(s2)),
        method=(
            f"least-squares fit of sigma^2 exp(-beta tau) to the autocovariance at lags "
            f"1..{last} ({last * dt:g} s; lag 0 excluded so white noise does not bias sigma)"
        ),
        lags_used=last,
    )
