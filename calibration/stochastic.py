"""Stochastic model of a static record: the one-call API.

For scripts and the simulator's self-checks::

    from calibration.stochastic import fit_ar, fit_gauss_markov, allan_deviation

    ar = fit_ar(x, rate_hz=20.0, max_order=20)          # Burg, order by residual plateau
    ar.order, ar.coefficients, ar.noise_variance         # paper sign: X_t + a1 X_t-1 + ... = e_t
    ar.order_by                                          # {"residual", "fpe", "aic", "mdl"}
    gm = fit_gauss_markov(x, rate_hz=20.0)               # gm.sigma, gm.beta_per_s, gm.method
    ad = allan_deviation(x, rate_hz=100.0)               # overlapping, rate data
    terms = fit_allan_terms(ad)                          # N, B (= floor/0.664), K ...

:func:`model_series` runs the whole chain the ``memsnav model`` command runs
(checks, warm-up cut, averaging to the bias time scale, detrending,
autocorrelation, PSD, AR, GM, Allan) and returns a :class:`SeriesModel`
whose :meth:`SeriesModel.to_json` is the command's ``--json`` entry.
:func:`average_models` averages the AR and GM parameters of several
records of the same axis (the paper used the mean of 10 static datasets).

Conventions: SI units of the input (rad/s, m/s^2); AR coefficients in the
paper's sign; ``noise_variance`` is the variance of e_t per AR step at the
modelled rate; the Allan deviation is taken on the *unaveraged* record (after
warm-up cut and detrending) so its short taus are the sensor's own.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from calibration import allan as _allan
from calibration import ar as _ar
from calibration.correlation import GaussMarkovFit, autocorrelation, psd
from calibration.correlation import fit_gauss_markov as _fit_gm
from calibration.prepare import ModelInputError, Prepared, linear_trend, prepare

FloatArray = NDArray[np.float64]
Progress = Callable[[str, float], None]

allan_deviation = _allan.allan_deviation
fit_allan_terms = _allan.fit_terms
fit_gauss_markov = _fit_gm

__all__ = [
    "ArFit",
    "ModelInputError",
    "SeriesModel",
    "allan_deviation",
    "average_models",
    "fit_allan_terms",
    "fit_ar",
    "fit_gauss_markov",
    "model_series",
]

ACF_PLOT_SECONDS = 30.0  # Figures 10-11 show the first seconds of the autocorrelation
# a pole whose time constant exceeds this fraction of the record cannot be told from a
# random walk within the record (a 60 s bias at 20 Hz, pole 0.99917, is fine in an hour)
UNIT_ROOT_FRACTION = 0.1


@dataclass(frozen=True, slots=True)
class ArFit:
    """One AR model, with how its order was chosen."""

    method: str
    order: int
    coefficients: FloatArray  # a_1..a_p, paper sign
    noise_variance: float  # Var(e_t) at rate_hz (unit^2)
    rate_hz: float
    residual_variance_by_order: FloatArray  # index = order, 0..max_order
    order_by: dict[str, int]
    std_errors: FloatArray
    pole_radius: float  # largest |pole|; < 1 is stable
    stable: bool
    n: int

    def to_json(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "order": self.order,
            "coefficients": [float(a) for a in self.coefficients],
            "noise_variance": self.noise_variance,
            "residual_variance_by_order": [float(v) for v in self.residual_variance_by_order],
            "order_by": dict(self.order_by),
            "std_errors": [float(s) for s in self.std_errors],
            "rate_hz": self.rate_hz,
            "max_pole_radius": self.pole_radius,
            "stable": self.stable,
            "samples": self.n,
        }


def fit_ar(
    x: Sequence[float] | FloatArray,
    rate_hz: float,
    max_order: int = 20,
    method: str = "burg",
    *,
    order: int | str = "residual",
    plateau: float = _ar.DEFAULT_PLATEAU,
    progress: Progress | None = None,
) -> ArFit:
    """Fit AR models of orders 0..max_order; keep the one ``order`` picks.

    ``order`` is an int, or the criterion to follow: "residual" (the paper's
    plateau rule), "fpe", "aic" or "mdl".  The series is demeaned here but not
    detrended: use :func:`model_series` or :func:`calibration.prepare.prepare`.
    """
    data = np.asarray(x, dtype=np.float64)
    orders = _ar.estimate(data, max_order, method, progress)
    chosen = _ar.choose_order(orders, plateau).as_dict()
    if isinstance(order, str):
        if order not in chosen:
            raise ModelInputError(f"order rule {order!r} is not one of {', '.join(chosen)}")
        p = chosen[order]
    else:
        p = int(order)
        if not 0 <= p <= max_order:
            raise ModelInputError(f"order {p} outside 0..{max_order}")
    coef = orders.coefficients[p]
    variance = float(orders.residual_variance[p])
    radius = float(_ar.poles(coef).max()) if p else 0.0
    return ArFit(
        method=method,
        order=p,
        coefficients=coef,
        noise_variance=variance,
        rate_hz=rate_hz,
        residual_variance_by_order=orders.residual_variance,
        order_by=chosen,
        std_errors=_ar.standard_errors(data, coef, variance),
        pole_radius=radius,
        stable=radius < 1.0,
        n=orders.n,
    )


def _pole_time_constant(fit: ArFit) -> float:
    """Time constant (s) of the slowest pole: radius r decays as r^k = exp(-k / (rate T))."""
    if fit.pole_radius >= 1.0:
        return math.inf
    if fit.pole_radius <= 0.0:
        return 0.0
    return -1.0 / (fit.rate_hz * math.log(fit.pole_radius))


@dataclass(frozen=True, slots=True)
class SeriesModel:
    name: str
    unit: str
    prepared: Prepared
    ar: ArFit
    gauss_markov: GaussMarkovFit | None
    gauss_markov_error: str | None
    allan: _allan.AllanDeviation
    allan_terms: _allan.AllanTerms | None
    allan_gm: _allan.GaussMarkovAllan | None
    allan_gm_error: str | None
    acf: FloatArray  # normalised autocorrelation, lags 0.. at prepared.rate_hz
    psd_freq: FloatArray
    psd: FloatArray
    warnings: tuple[str, ...] = field(default=())

    def to_json(self) -> dict[str, Any]:
        p = self.prepared
        gm: dict[str, Any]
        if self.gauss_markov is not None:
            g = self.gauss_markov
            gm = {
                "sigma": g.sigma,
                "beta_per_s": g.beta_per_s,
                "correlation_time_s": g.correlation_time_s,
                "white_variance": g.white_variance,
                "method": g.method,
            }
        else:
            gm = {"sigma": None, "beta_per_s": None, "error": self.gauss_markov_error}
        allan: dict[str, Any] = {
            "convention": "overlapping ADEV of rate data; B = ADEV floor / 0.664 (IEEE 952)",
            "rate_hz": p.input_rate_hz,
            "taus_s": [float(t) for t in self.allan.taus],
            "adev": [float(a) for a in self.allan.adev],
        }
        if self.allan_terms is not None:
            allan.update(self.allan_terms.as_dict())
        if self.allan_gm is not None:
            allan["gauss_markov"] = {
                "sigma": self.allan_gm.sigma,
                "beta_per_s": self.allan_gm.beta_per_s,
                "white_noise_density": self.allan_gm.white,
            }
        else:
            allan["gauss_markov"] = {
                "sigma": None,
                "beta_per_s": None,
                "error": self.allan_gm_error,
            }
        return {
            "name": self.name,
            "unit": self.unit,
            "samples": int(p.values.size),
            "input_rate_hz": p.input_rate_hz,
            "model_rate_hz": p.rate_hz,
            "averaging": p.averaging,
            "band_hz": p.band_hz,
            "warmup_s": p.warmup_s,
            "trend_removed_per_hour": p.trend_per_hour,
            "mean": p.mean,
            "ar": self.ar.to_json(),
            "gauss_markov": gm,
            "allan": allan,
            "warnings": list(self.warnings),
        }


def model_series(
    x: Sequence[float] | FloatArray,
    rate_hz: float,
    name: str = "series",
    unit: str = "",
    *,
    max_order: int = 20,
    method: str = "burg",
    order: int | str = "residual",
    plateau: float = _ar.DEFAULT_PLATEAU,
    warmup_s: float = 0.0,
    average_to_hz: float | None = None,
    detrend: bool = True,
    gm_method: str = "acf",
    allan_taus: str | Sequence[float] = "dense",
    progress: Progress | None = None,
) -> SeriesModel:
    """The whole modelling chain on one static record."""
    raw = np.asarray(x, dtype=np.float64)
    prepared = prepare(
        raw, rate_hz, name, unit, warmup_s=warmup_s, average_to_hz=average_to_hz, detrend=detrend
    )
    warnings = list(prepared.warnings)
    values = prepared.values

    def step(label: str) -> Progress | None:
        if progress is None:
            return None
        report = progress
        return lambda text, frac: report(f"{name}: {label} {text}", frac)

    fit = fit_ar(
        values,
        prepared.rate_hz,
        max_order,
        method,
        order=order,
        plateau=plateau,
        progress=step("AR"),
    )
    if not fit.stable:
        warnings.append(
            f"{name}: AR({fit.order}) by {method} is NOT stable (largest pole radius "
            f"{fit.pole_radius:.4f} >= 1): use burg or yule-walker, or a lower order"
        )
    elif fit.order and _pole_time_constant(fit) > UNIT_ROOT_FRACTION * values.size / fit.rate_hz:
        warnings.append(
            f"{name}: AR({fit.order}) has a pole at radius {fit.pole_radius:.6f} (time "
            f"constant {_pole_time_constant(fit):.3g} s, over a tenth of the "
            f"{values.size / fit.rate_hz:.0f} s record), next to a unit root: within this "
            "record it is a random walk (see the Allan rate random walk), not a stationary "
            "bias; record longer, remove the trend or cut the warm-up"
        )
    if fit.order == max_order:
        warnings.append(
            f"{name}: the order picked is the maximum ({max_order}): the residual variance "
            "has not levelled off; raise --max-order or average to a lower rate"
        )
    gm: GaussMarkovFit | None = None
    gm_error: str | None = None
    try:
        gm = _fit_gm(values, prepared.rate_hz, gm_method)
        if gm.beta_per_s > prepared.rate_hz / 2:
            warnings.append(
                f"{name}: Gauss-Markov correlation time {gm.correlation_time_s:.3g} s is "
                "shorter than two samples: not a useful bias model at this rate "
                "(average to a lower rate, or use the AR model)"
            )
    except ModelInputError as exc:
        gm_error = str(exc)
        warnings.append(f"{name}: {exc}")
    # Allan deviation on the full-rate record: warm-up cut and trend removed
    full = raw[round(prepared.warmup_s * rate_hz) :]
    if detrend:
        slope, _ = linear_trend(full, rate_hz)
        t = np.arange(full.size) / rate_hz
        full = full - slope * (t - t.mean())
    ad = allan_deviation(full, rate_hz, allan_taus, step("Allan"))
    terms: _allan.AllanTerms | None = None
    gm_allan: _allan.GaussMarkovAllan | None = None
    gm_allan_error: str | None = None
    try:
        terms = fit_allan_terms(ad)
    except ModelInputError as exc:
        warnings.append(f"{name}: Allan fit: {exc}")
    try:
        gm_allan = _allan.fit_gauss_markov_allan(ad)
    except ModelInputError as exc:  # a white series has no GM bump: not a warning
        gm_allan_error = str(exc)
    max_lag = min(values.size - 1, max(10, round(ACF_PLOT_SECONDS * prepared.rate_hz)))
    freq, power = psd(values, prepared.rate_hz)
    return SeriesModel(
        name=name,
        unit=unit,
        prepared=prepared,
        ar=fit,
        gauss_markov=gm,
        gauss_markov_error=gm_error,
        allan=ad,
        allan_terms=terms,
        allan_gm=gm_allan,
        allan_gm_error=gm_allan_error,
        acf=autocorrelation(values, max_lag),
        psd_freq=freq,
        psd=power,
        warnings=tuple(warnings),
    )


@dataclass(frozen=True, slots=True)
class AveragedModel:
    """Mean AR (at a common order) and GM parameters over several records of one axis."""

    name: str
    records: int
    order: int
    coefficients: FloatArray
    coefficients_std: FloatArray
    noise_variance: float
    stable: bool
    gm_sigma: float | None
    gm_beta_per_s: float | None


def average_models(
    records: Sequence[Sequence[float] | FloatArray],
    rate_hz: float,
    order: int,
    method: str = "burg",
    name: str = "series",
) -> AveragedModel:
    """Fit every record at the same ``order`` and average (the paper's 10 datasets)."""
    if not records:
        raise ModelInputError("average_models needs at least one record")
    coefs, variances, sigmas, betas = [], [], [], []
    for rec in records:
        data = np.asarray(rec, dtype=np.float64)
        fit = fit_ar(data, rate_hz, max(order, 1), method, order=order)
        coefs.append(fit.coefficients)
        variances.append(fit.noise_variance)
        try:
            gm = _fit_gm(data, rate_hz)
            sigmas.append(gm.sigma)
            betas.append(gm.beta_per_s)
        except ModelInputError:
            pass
    stack = np.array(coefs).reshape(len(records), order)
    mean = stack.mean(axis=0)
    spread = stack.std(axis=0, ddof=1) if len(records) > 1 else np.zeros(order)
    return AveragedModel(
        name=name,
        records=len(records),
        order=order,
        coefficients=mean,
        coefficients_std=spread,
        noise_variance=float(np.mean(variances)),
        stable=_ar.is_stable(mean),
        gm_sigma=float(np.mean(sigmas)) if sigmas else None,
        gm_beta_per_s=float(np.mean(betas)) if betas else None,
    )
