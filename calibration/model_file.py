"""Calibration and stochastic results -> the sensor-model TOML that fusion loads.

The file format and its keys are :mod:`fusion.sensor_model` (``SensorModel``,
``AxisModel``, ``dumps``/``load``).  What goes where:

============================  ===============================================
key                           from
============================  ===============================================
bias, scale_factor            lab calibration, mean over runs (Tables 2-3)
bias_sigma                    std of the bias over runs (turn-on repeatability)
noise_density                 Allan white-noise coefficient N (unit*sqrt(s))
gm_sigma, gm_beta_per_s       Gauss-Markov fit of the (averaged) static record
ar_coefficients (paper sign)  AR fit at the order chosen; ar_rate_hz = the
ar_noise_variance, ar_rate_hz modelled rate (after averaging to the bias scale)
kind                          "auto": "white" when the order chosen is 0 (the
                              paper's gyro), else "ar"; or as asked
============================  ===============================================

Calibration and modelling run separately; :func:`merge` lays the newer
results over an existing file so a field engineer can calibrate first and
model later (``memsnav model ... --base cal.toml --sensor-model out.toml``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path

from calibration.prepare import ModelInputError
from calibration.runs import AxisSummary
from calibration.stochastic import SeriesModel
from fusion.sensor_model import AXES, AxisModel, SensorModel, load

KINDS = ("auto", "ar", "gauss-markov", "white", "random-constant")


def unit_of(axis: str) -> str:
    if axis.startswith("accel_"):
        return "m/s^2"
    if axis.startswith("gyro_"):
        return "rad/s"
    raise ModelInputError(f"{axis!r} is not a sensor axis ({', '.join(AXES)})")


def from_calibration(summary: AxisSummary, base: AxisModel | None = None) -> AxisModel:
    axis = base or AxisModel(unit=summary.unit)
    # one run has no run-to-run spread (even a population std of 0 says nothing)
    spread = summary.bias.runs > 1 and math.isfinite(summary.bias.std)
    bias_sigma = summary.bias.std if spread else axis.bias_sigma
    return dataclasses.replace(
        axis,
        unit=summary.unit,
        bias=summary.bias.mean,
        bias_sigma=abs(bias_sigma),
        scale_factor=axis.scale_factor
        if summary.scale_factor is None
        else summary.scale_factor.mean,
    )


def from_series(model: SeriesModel, kind: str = "auto", base: AxisModel | None = None) -> AxisModel:
    """Stochastic parameters of one axis, on top of ``base`` (calibration) if given."""
    if kind not in KINDS:
        raise ModelInputError(f"kind {kind!r} is not one of {', '.join(KINDS)}")
    unit = unit_of(model.name)
    axis = base or AxisModel(unit=unit)
    if kind == "auto":
        kind = "white" if model.ar.order == 0 else "ar"
    p = model.prepared
    if model.allan_terms is not None and model.allan_terms.white > 0:
        density = model.allan_terms.white
    else:  # white noise of the sample variance: sigma^2 = N^2 * rate
        density = float(model.prepared.values.std()) / math.sqrt(p.rate_hz)
    updates: dict[str, object] = {"unit": unit, "kind": kind, "noise_density": density}
    gm = model.gauss_markov
    if gm is not None:
        updates.update(gm_sigma=gm.sigma, gm_beta_per_s=gm.beta_per_s)
    elif kind == "gauss-markov":
        raise ModelInputError(f"{model.name}: no Gauss-Markov fit ({model.gauss_markov_error})")
    if model.ar.order > 0:
        updates.update(
            ar_coefficients=tuple(float(a) for a in model.ar.coefficients),
            ar_noise_variance=model.ar.noise_variance,
            ar_rate_hz=model.ar.rate_hz,
        )
    elif kind == "ar":
        raise ModelInputError(
            f"{model.name}: the AR order chosen is 0 (white noise); use kind white"
        )
    result = dataclasses.replace(axis, **updates)  # type: ignore[arg-type]
    result.check(f"axes.{model.name}")
    return result


def load_base(path: str | Path) -> SensorModel:
    """The ``--base`` sensor-model file; a binary file is a one-line error, not a traceback."""
    try:
        return load(path)
    except UnicodeDecodeError:
        raise ModelInputError(f"{path}: not a sensor-model TOML file (not UTF-8 text)") from None


def merge(
    base: SensorModel | None, axes: Mapping[str, AxisModel], meta: Mapping[str, str]
) -> SensorModel:
    merged = dict(base.axes) if base else {}
    merged.update(axes)
    info = dict(base.meta) if base else {}
    info.update(meta)
    return SensorModel(axes={a: merged[a] for a in AXES if a in merged}, meta=info)
