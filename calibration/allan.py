"""Overlapping Allan deviation of rate data, and the noise terms read from it.

Input is *rate* data (gyro rad/s, accelerometer m/s^2) sampled at ``rate_hz``:
what allantools calls ``data_type="freq"``.  The series is integrated to an
"angle" theta (mean removed first, theta_0 = 0), and for tau = m / rate::

    AVAR(tau) = sum_i (theta_{i+2m} - 2 theta_{i+m} + theta_i)^2 / (2 tau^2 (N + 1 - 2m))

(IEEE Std 952 / NIST SP 1065 eq. 11; the same numbers as ``allantools.oadev``).

Noise terms (IEEE Std 952 conventions; sigma is the Allan *deviation*):

==================  ==================  =====  ====================================
term                sigma(tau)          slope  unit (gyro / accelerometer)
==================  ==================  =====  ====================================
quantisation Q      sqrt(3) Q / tau     -1     rad / m/s
ARW / VRW  N        N / sqrt(tau)       -1/2   rad/s*sqrt(s) / m/s^2*sqrt(s)
bias instability B  0.664 B (floor)     0      rad/s / m/s^2
rate random walk K  K sqrt(tau / 3)     +1/2   rad/s/sqrt(s) / m/s^2/sqrt(s)
rate ramp R         R tau / sqrt(2)     +1     rad/s^2 / m/s^3
==================  ==================  =====  ====================================

**Bias instability convention**: B is the flicker-noise coefficient, so the
floor of the Allan deviation is sqrt(2 ln 2 / pi) B = 0.664 B and
B = sigma_min / 0.664.  (allan_variance_ros reports sigma_min itself as B;
we report both ``bias_instability`` = B and ``adev_min`` = sigma_min.)
N is numerically the ADEV at tau = 1 s of the -1/2 line, K that of the +1/2
line at tau = 3 s.  The terms are fitted together, as a non-negative sum
``AVAR = 3Q^2/tau^2 + N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2``,
weighted by the relative uncertainty of each point.

Gauss-Markov mapping: a first-order GM bias with steady-state sigma and
correlation time T = 1/beta has AVAR = (sigma^2 2T/tau)[1 - (T/2tau)(3 - 4
e^(-tau/T) + e^(-2tau/T))], peaking at tau = 1.8926 T with ADEV 0.6174 sigma.
:func:`fit_gauss_markov_allan` fits white noise plus that curve.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from calibration.ar import dot
from calibration.prepare import ModelInputError

FloatArray = NDArray[np.float64]
Progress = Callable[[str, float], None]

BIAS_INSTABILITY_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)  # 0.6643
GM_PEAK_TAU = 1.8926  # tau of the ADEV peak, in correlation times
GM_PEAK_ADEV = 0.6174  # ADEV at the peak, in units of the GM sigma
MIN_TERMS = 10  # fewer independent differences than this and the point is noise
WEIGHT_CAP = 10.0  # points with more than 100 independent differences weigh the same


@dataclass(frozen=True, slots=True)
class AllanDeviation:
    taus: FloatArray  # s
    adev: FloatArray  # unit of the rate data
    error: FloatArray  # adev / sqrt(n): allantools' simple error bar
    n: FloatArray  # number of second differences averaged
    rate_hz: float


@dataclass(frozen=True, slots=True)
class AllanTerms:
    """IEEE 952 noise coefficients fitted to an Allan deviation (SI units)."""

    quantization: float  # Q (unit*s)
    white: float  # N: ARW / VRW, unit*sqrt(s) (= unit/sqrt(Hz)); ADEV at 1 s
    bias_instability: float  # B = floor / 0.664, unit
    rate_random_walk: float  # K, unit/sqrt(s); ADEV at 3 s of the +1/2 line
    rate_ramp: float  # R, unit/s
    adev_min: float  # the floor sigma_min itself (= 0.664 B for pure flicker)
    tau_min: float  # where the minimum is (s)

    def as_dict(self) -> dict[str, float]:
        return {
            "quantization": self.quantization,
            "white_noise_density": self.white,
            "bias_instability": self.bias_instability,
            "rate_random_walk": self.rate_random_walk,
            "rate_ramp": self.rate_ramp,
            "adev_min": self.adev_min,
            "tau_min_s": self.tau_min,
        }

    def model(self, taus: FloatArray) -> dict[str, FloatArray]:
        """Each term's ADEV line, and their total, at ``taus``."""
        t = np.asarray(taus, dtype=np.float64)
        lines = {
            "quantization": math.sqrt(3.0) * self.quantization / t,
            "white": self.white / np.sqrt(t),
            "bias_instability": np.full_like(t, BIAS_INSTABILITY_FACTOR * self.bias_instability),
            "rate_random_walk": self.rate_random_walk * np.sqrt(t / 3.0),
            "rate_ramp": self.rate_ramp * t / math.sqrt(2.0),
        }
        lines["total"] = np.sqrt(sum(v**2 for v in lines.values()))
        return lines


def averaging_factors(n: int, taus: str | Sequence[float], rate_hz: float) -> NDArray[np.int64]:
    """Averaging factors m for ``taus``: "octave", "decade", "dense" or seconds."""
    top = (n - 1) // 2  # need at least one second difference
    if isinstance(taus, str):
        if taus == "octave":
            m = 2.0 ** np.arange(int(math.log2(max(top, 1))) + 1)
        elif taus == "decade":
            decades = 10.0 ** np.arange(int(math.log10(max(top, 1))) + 1)
            m = np.concatenate([decades, 2 * decades, 4 * decades])
        elif taus == "dense":  # ~10 per decade, for fitting
            m = np.unique(np.round(np.logspace(0, math.log10(max(top, 1)), 200)))
        else:
            raise ModelInputError(f"taus: {taus!r} is not octave, decade, dense or a list")
    else:
        m = np.round(np.asarray(taus, dtype=np.float64) * rate_hz)
    m = np.unique(m[(m >= 1) & (m <= top)])
    return m.astype(np.int64)


def allan_deviation(
    x: Sequence[float] | FloatArray,
    rate_hz: float,
    taus: str | Sequence[float] = "octave",
    progress: Progress | None = None,
) -> AllanDeviation:
    """Overlapping Allan deviation of rate data ``x`` sampled at ``rate_hz``."""
    data = np.asarray(x, dtype=np.float64)
    if data.ndim != 1 or data.size < 3:
        raise ModelInputError("Allan deviation needs a 1-D series of at least 3 samples")
    if not np.all(np.isfinite(data)):
        raise ModelInputError("Allan deviation: series contains NaN or infinite values")
    theta = np.empty(data.size + 1)
    theta[0] = 0.0
    np.cumsum(data - data.mean(), out=theta[1:])
    theta[1:] /= rate_hz
    factors = averaging_factors(data.size, taus, rate_hz)
    adev = np.empty(factors.size)
    count = np.empty(factors.size)
    first = np.empty(theta.size)
    second = np.empty(theta.size)
    for i, m in enumerate(factors):
        k = theta.size - 2 * m
        # theta_{i+2m} - 2 theta_{i+m} + theta_i, as a difference of m-sample differences
        step = first[: theta.size - m]
        np.subtract(theta[m:], theta[: theta.size - m], out=step)
        d = second[:k]
        np.subtract(step[m:], step[:k], out=d)
        s = dot(d, d)
        tau = m / rate_hz
        adev[i] = math.sqrt(s / (2.0 * k)) / tau
        count[i] = k
        if progress is not None:
            progress(f"tau {tau:g} s", (i + 1) / factors.size)
    return AllanDeviation(factors / rate_hz, adev, adev / np.sqrt(count), count, rate_hz)


def _reliable(result: AllanDeviation) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Points with enough independent terms; the overlapping differences at one tau are
    correlated over m samples, so about n / m of them are independent."""
    m = np.round(result.taus * result.rate_hz)
    independent = result.n / np.maximum(m, 1.0)
    keep = independent >= MIN_TERMS
    return result.taus[keep], result.adev[keep], independent[keep]


def fit_terms(result: AllanDeviation) -> AllanTerms:
    """Non-negative weighted fit of the five IEEE 952 terms to the ADEV curve."""
    taus, adev, n = _reliable(result)
    # an ADEV of exactly 0 (a periodic signal cancelling at that tau) has no relative error
    # to weight it by: it would be an infinite weight (and numpy's warnings), so it is left out
    positive = adev > 0.0
    taus, adev, n = taus[positive], adev[positive], n[positive]
    if taus.size < 3:
        raise ModelInputError("too few Allan deviation points to fit noise terms")
    avar = adev**2
    design = np.column_stack(
        [
            3.0 / taus**2,
            1.0 / taus,
            np.full_like(taus, 2 * math.log(2) / math.pi),
            taus / 3.0,
            taus**2 / 2.0,
        ]
    )
    # relative weighting: an AVAR point's relative sigma is about 1/sqrt(independent terms);
    # capped, so the many precise short-tau points do not outvote the rest of the curve
    # where the five-term model does not fit exactly (coloured noise, filters)
    weight = np.minimum(np.sqrt(n), WEIGHT_CAP) / avar
    coef, _ = optimize.nnls(design * weight[:, None], avar * weight)
    q2, n2, b2, k2, r2 = (float(c) for c in coef)
    i_min = int(np.argmin(adev))
    return AllanTerms(
        quantization=math.sqrt(q2),
        white=math.sqrt(n2),
        bias_instability=math.sqrt(b2),
        rate_random_walk=math.sqrt(k2),
        rate_ramp=math.sqrt(r2),
        adev_min=float(adev[i_min]),
        tau_min=float(taus[i_min]),
    )


def gauss_markov_avar(taus: FloatArray, sigma: float, corr_time_s: float) -> FloatArray:
    """AVAR of a first-order Gauss-Markov process (steady-state sigma, time constant T)."""
    r = np.asarray(taus, dtype=np.float64) / corr_time_s
    small = r < 1e-2
    rs = np.where(small, 1.0, r)  # keeps the closed form away from its cancellation
    closed = 1.0 - (-4.0 * np.expm1(-rs) + np.expm1(-2.0 * rs)) / (2.0 * rs)
    series = r**2 / 3.0 - r**3 / 4.0 + 7.0 * r**4 / 60.0  # the same, expanded for tau << T
    shape = np.where(small, series, closed)
    return np.asarray(2.0 * sigma**2 / r * shape, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class GaussMarkovAllan:
    sigma: float  # steady-state 1-sigma (unit)
    beta_per_s: float  # 1 / correlation time
    white: float  # white-noise density fitted alongside (unit*sqrt(s))


def fit_gauss_markov_allan(result: AllanDeviation) -> GaussMarkovAllan:
    """White noise + first-order GM fitted to the ADEV curve (log residuals)."""
    taus, adev, n = _reliable(result)
    if taus.size < 4:
        raise ModelInputError("too few Allan deviation points for a Gauss-Markov fit")
    weight = np.sqrt(n)
    start_white = float(adev[0] * math.sqrt(taus[0]))
    i_top = int(np.argmax(adev * np.sqrt(taus)))  # where the GM bump lifts the -1/2 line
    start_t = max(float(taus[i_top]) / GM_PEAK_TAU, float(taus[0]))
    start_sigma = max(float(np.max(adev)) / GM_PEAK_ADEV, 1e-30)

    def residual(p: FloatArray) -> FloatArray:
        white, sigma, t = np.exp(p)
        model = white**2 / taus + gauss_markov_avar(taus, sigma, t)
        return np.asarray(weight * 0.5 * np.log(model / adev**2), dtype=np.float64)

    fit = optimize.least_squares(
        residual, np.log([start_white, start_sigma, start_t]), method="lm", max_nfev=2000
    )
    white, sigma, t = (float(v) for v in np.exp(fit.x))
    # the curve can only show a correlation time between a few samples and the record
    shortest, longest = 2.0 / result.rate_hz, float(taus[-1]) / GM_PEAK_TAU
    if not (fit.success and shortest <= t <= longest):
        raise ModelInputError(
            f"no Gauss-Markov bump in the Allan deviation (fitted correlation time {t:.3g} s "
            f"outside {shortest:.3g}..{longest:.3g} s)"
        )
    return GaussMarkovAllan(sigma=sigma, beta_per_s=1.0 / t, white=white)
