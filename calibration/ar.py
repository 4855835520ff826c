"""AutoRegressive models of a sensor's stochastic variation (Park & Gao 2008, eq. 6-7).

Sign convention (the paper's, also ``spectrum.arburg``'s ``A``)::

    X_t + a_1 X_{t-1} + ... + a_p X_{t-p} = e_t,     Var(e_t) = noise_variance

so ``a_k = -phi_k`` where ``phi`` is what statsmodels (``burg``, ``yule_walker``,
``AutoReg``) returns for ``x_t = sum phi_k x_{t-k} + e_t``.  A filter puts
``-a`` (= phi) in the first row of its companion matrix.

Estimators (all demean first: Burg on data with a mean is badly wrong):

* :func:`burg` - reflection coefficients minimising forward + backward
  prediction error, Levinson-constrained, every order 1..p in one O(N p)
  pass.  ``residual_variance[m]`` is the mean square of the order-m forward
  and backward prediction errors over their N - m valid samples (the same
  number statsmodels' ``pacf_burg`` reports as ``sigma2``).
* :func:`yule_walker` - Levinson-Durbin on the sample autocovariance;
  ``"biased"`` (divide by N, always stable; statsmodels ``method="mle"``) or
  ``"adjusted"`` (divide by N - k; statsmodels' default).
* :func:`least_squares` - unconstrained forward-backward least squares
  (the "modified covariance" method), each order solved on its own.

Order selection over ``residual_variance`` sigma_k^2 (k = 0..p, N samples):
FPE_k = sigma_k^2 (N + k + 1) / (N - k - 1), AIC_k = N ln sigma_k^2 + 2k,
MDL_k = N ln sigma_k^2 + k ln N (minimum wins), and the paper's rule, the
order where the residual variance levels off (:func:`order_by_plateau`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import special

from calibration.prepare import ModelInputError

FloatArray = NDArray[np.float64]
Progress = Callable[[str, float], None]

METHODS = ("burg", "yule-walker", "ls")
DEFAULT_PLATEAU = 0.002  # residual variance levels off: < 0.2 % further reduction
# a further reduction white noise gives this rarely (per order k) is not taken for structure
CHANCE_LEVEL = 0.001


@dataclass(frozen=True, slots=True)
class ArOrders:
    """Every order 0..max_order of one estimator on one series."""

    method: str
    n: int  # samples used
    coefficients: tuple[FloatArray, ...]  # [m] = a_1..a_m of the order-m model (paper sign)
    residual_variance: FloatArray  # [m] = noise variance of the order-m model

    @property
    def max_order(self) -> int:
        return len(self.residual_variance) - 1


@dataclass(frozen=True, slots=True)
class OrderChoice:
    residual: int
    fpe: int
    aic: int
    mdl: int

    def as_dict(self) -> dict[str, int]:
        return {"residual": self.residual, "fpe": self.fpe, "aic": self.aic, "mdl": self.mdl}


def dot(a: FloatArray, b: FloatArray) -> float:
    """Inner product of two long vectors without BLAS.

    Multi-threaded OpenBLAS ``ddot`` is 20-40x slower than a single-threaded loop
    on a loaded machine (measured here with the load average at 9 on 2 cores);
    einsum's own SIMD loop is as fast as BLAS when idle and does not degrade.
    """
    return float(np.einsum("i,i->", a, b))


def _series(x: Sequence[float] | FloatArray, max_order: int, demean: bool) -> FloatArray:
    data = np.asarray(x, dtype=np.float64)
    if data.ndim != 1:
        raise ModelInputError("AR estimation needs a 1-D series")
    if max_order < 1:
        raise ModelInputError(f"max order must be >= 1, got {max_order}")
    if data.size < 2 * max_order + 2:
        raise ModelInputError(
            f"series of {data.size} samples is too short for AR order {max_order}"
        )
    if not np.all(np.isfinite(data)):
        raise ModelInputError("series contains NaN or infinite values")
    return data - data.mean() if demean else data.copy()


def _levinson_step(a: FloatArray, k: float) -> FloatArray:
    """Order m-1 -> m with reflection coefficient k (paper sign, a_0 = 1 implied)."""
    padded = np.concatenate((a, [0.0]))
    return padded + k * np.concatenate((a[::-1], [1.0]))


def burg(
    x: Sequence[float] | FloatArray,
    max_order: int,
    demean: bool = True,
    progress: Progress | None = None,
) -> ArOrders:
    """Burg estimates of every order 1..max_order."""
    data = _series(x, max_order, demean)
    n = data.size
    f = data.copy()  # forward prediction errors of the current order
    b = data.copy()  # backward prediction errors, one sample behind
    spare = np.empty(n)
    # den = sum over the next order's valid range of f^2 + b^2, kept by recursion
    energy0 = dot(data, data)
    den = 2.0 * energy0 - data[0] ** 2 - data[-1] ** 2
    coefficients: list[FloatArray] = [np.zeros(0)]
    variance = np.empty(max_order + 1)
    variance[0] = energy0 / n
    a = np.zeros(0)
    for m in range(1, max_order + 1):
        ff = f[1:]  # f_{m-1}[t], t = m..N-1
        bb = b[:-1]  # b_{m-1}[t-1]
        k = -2.0 * dot(ff, bb) / den
        old_f = spare[: ff.size]
        np.copyto(old_f, ff)
        ff += k * bb  # f_m
        bb += k * old_f  # b_m
        energy = (1.0 - k * k) * den  # sum of f_m^2 + b_m^2 over N - m samples
        variance[m] = energy / (2.0 * (n - m))
        den = energy - ff[0] ** 2 - bb[-1] ** 2
        f, b = ff, bb
        a = _levinson_step(a, k)
        coefficients.append(a)
        if progress is not None:
            progress(f"burg order {m}/{max_order}", m / max_order)
    return ArOrders("burg", n, tuple(coefficients), variance)


def autocovariance(x: FloatArray, max_lag: int, adjusted: bool = False) -> FloatArray:
    """Sample autocovariance r_0..r_max_lag of a demeaned series, by FFT."""
    n = x.size
    size = 1 << math.ceil(math.log2(2 * n - 1))
    spectrum = np.fft.rfft(x, size)
    acov = np.fft.irfft(spectrum * np.conj(spectrum), size)[: max_lag + 1]
    if adjusted:
        return np.asarray(acov / (n - np.arange(max_lag + 1)), dtype=np.float64)
    return np.asarray(acov / n, dtype=np.float64)


def levinson_durbin(acov: FloatArray, max_order: int, method: str, n: int) -> ArOrders:
    """All orders from autocovariances r_0..r_p (paper-sign coefficients)."""
    coefficients: list[FloatArray] = [np.zeros(0)]
    variance = np.empty(max_order + 1)
    variance[0] = acov[0]
    a = np.zeros(0)
    err = float(acov[0])
    for m in range(1, max_order + 1):
        k = -(acov[m] + float(a @ acov[m - 1 : 0 : -1])) / err
        a = _levinson_step(a, k)
        err *= 1.0 - k * k
        coefficients.append(a)
        variance[m] = err
    return ArOrders(method, n, tuple(coefficients), variance)


def yule_walker(
    x: Sequence[float] | FloatArray,
    max_order: int,
    adjusted: bool = False,
    demean: bool = True,
) -> ArOrders:
    """Yule-Walker estimates of every order 1..max_order."""
    data = _series(x, max_order, demean)
    acov = autocovariance(data, max_order, adjusted=adjusted)
    return levinson_durbin(acov, max_order, "yule-walker", data.size)


def least_squares(
    x: Sequence[float] | FloatArray,
    max_order: int,
    demean: bool = True,
    progress: Progress | None = None,
) -> ArOrders:
    """Unconstrained forward-backward least squares, each order on its own."""
    data = _series(x, max_order, demean)
    n = data.size
    coefficients: list[FloatArray] = [np.zeros(0)]
    variance = np.empty(max_order + 1)
    variance[0] = dot(data, data) / n
    for m in range(1, max_order + 1):
        # lags[i] = x[t - i] for t = m..N-1 (forward); backward uses x[t - m + i]
        lags = [data[m - i : n - i] for i in range(m + 1)]
        r = np.empty((m + 1, m + 1))
        for i in range(m + 1):
            for j in range(i, m + 1):
                r[i, j] = r[j, i] = dot(lags[i], lags[j])
        # the backward products are the forward ones with lags mirrored: i -> m - i
        total = r + r[::-1, ::-1]
        a = np.asarray(np.linalg.solve(total[1:, 1:], -total[1:, 0]), dtype=np.float64)
        coefficients.append(a)
        variance[m] = (total[0, 0] + float(a @ total[1:, 0])) / (2.0 * (n - m))
        if progress is not None:
            progress(f"least-squares order {m}/{max_order}", m / max_order)
    return ArOrders("ls", n, tuple(coefficients), variance)


def estimate(
    x: Sequence[float] | FloatArray,
    max_order: int,
    method: str = "burg",
    progress: Progress | None = None,
) -> ArOrders:
    if method == "burg":
        return burg(x, max_order, progress=progress)
    if method == "yule-walker":
        return yule_walker(x, max_order)
    if method == "ls":
        return least_squares(x, max_order, progress=progress)
    raise ModelInputError(f"unknown AR method {method!r} (one of {', '.join(METHODS)})")


def criteria(variance: FloatArray, n: int) -> dict[str, FloatArray]:
    """FPE, AIC and MDL for orders 0..p from residual variances."""
    k = np.arange(variance.size, dtype=np.float64)
    log_var = np.log(np.maximum(variance, np.finfo(float).tiny))
    return {
        "fpe": variance * (n + k + 1) / (n - k - 1),
        "aic": n * log_var + 2.0 * k,
        "mdl": n * log_var + k * math.log(n),
    }


def chance_reduction(orders_ahead: NDArray[np.int64], n: int) -> FloatArray:
    """Relative reductions of sigma^2 that m further orders give white noise only by chance.

    Past the true order the reflection coefficients k are about N(0, 1/N), and
    m more orders lower sigma^2 by sum k^2 ~ chi^2_m / N: the bound is its
    ``1 - CHANCE_LEVEL`` quantile.  (Those drops add up to about m/N, so
    without the bound 20 orders of 4000 white samples exceed a 0.2 % plateau.)
    """
    return np.asarray(special.chdtri(orders_ahead, CHANCE_LEVEL) / n, dtype=np.float64)


def order_by_plateau(
    variance: FloatArray, tolerance: float = DEFAULT_PLATEAU, n: int | None = None
) -> int:
    """Lowest order after which the residual variance falls by less than ``tolerance``.

    The paper's rule (Figures 12-13): pick the order where the plot of
    residual variance against order levels off.  "Levels off" is made
    explicit: every higher order reduces sigma^2 by less than ``tolerance``
    (a fraction) relative to the chosen one, or, given the number of samples
    ``n``, by no more than chance would on white noise
    (:func:`chance_reduction`), whichever is larger.  On long records (the
    paper's 8 h) the tolerance decides; on short ones the chance bound keeps
    white noise at order 0.
    """
    p = variance.size - 1
    ahead = np.arange(1, p + 1)
    allowed = np.full(p, tolerance)
    if n is not None:
        allowed = np.maximum(allowed, chance_reduction(ahead, n))
    for k in range(p + 1):
        if variance[k] <= 0:
            return k
        drops = (variance[k] - variance[k + 1 :]) / variance[k]  # to orders k+1..p
        if np.all(drops < allowed[: drops.size]):
            return k
    return p


def choose_order(orders: ArOrders, tolerance: float = DEFAULT_PLATEAU) -> OrderChoice:
    c = criteria(orders.residual_variance, orders.n)
    return OrderChoice(
        residual=order_by_plateau(orders.residual_variance, tolerance, orders.n),
        fpe=int(np.argmin(c["fpe"])),
        aic=int(np.argmin(c["aic"])),
        mdl=int(np.argmin(c["mdl"])),
    )


def poles(coefficients: Sequence[float] | FloatArray) -> FloatArray:
    """Poles of H(z) = 1 / (1 + sum a_k z^-k): roots of z^p + a_1 z^(p-1) + ... + a_p."""
    a = np.asarray(coefficients, dtype=np.float64)
    if a.size == 0:
        return np.zeros(0)
    return np.asarray(np.abs(np.roots(np.concatenate(([1.0], a)))), dtype=np.float64)


def is_stable(coefficients: Sequence[float] | FloatArray) -> bool:
    """Causal and stable: every pole strictly inside the unit circle."""
    return bool(np.all(poles(coefficients) < 1.0))


def standard_errors(x: FloatArray, coefficients: FloatArray, noise_variance: float) -> FloatArray:
    """Asymptotic standard errors: Cov(a) = sigma_e^2 Gamma_p^-1 / N."""
    p = coefficients.size
    if p == 0:
        return np.zeros(0)
    data = x - x.mean()
    acov = autocovariance(data, p)
    gamma = acov[np.abs(np.subtract.outer(np.arange(p), np.arange(p)))]
    cov = noise_variance * np.linalg.inv(gamma) / data.size
    variance = np.diag(cov)
    # a negative variance: Gamma_p is numerically singular (a near-deterministic series),
    # so the error is unknown: NaN, said once by the model's stability warning, not numpy's
    return np.where(variance >= 0.0, np.sqrt(np.abs(variance)), np.nan).astype(np.float64)


def gauss_markov_from_ar1(a1: float, noise_variance: float, rate_hz: float) -> tuple[float, float]:
    """(sigma, beta_per_s) of the GM process whose sampling is this AR(1) (paper sign)."""
    phi = -a1
    if not 0.0 < phi < 1.0:
        raise ModelInputError(
            f"AR(1) coefficient {a1} is not a Gauss-Markov process (need -1<a1<0)"
        )
    return math.sqrt(noise_variance / (1.0 - phi * phi)), -math.log(phi) * rate_hz
