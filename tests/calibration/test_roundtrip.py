"""Round trip with the filter's shipped model: its AR(4) -> synthetic record -> our fit."""

from __future__ import annotations

import numpy as np

from calibration.stochastic import fit_ar, model_series
from fusion.models import load_default
from tests.calibration.synth import ar_process


def test_shipped_paper_ar4_is_recovered() -> None:
    axis = load_default("rga300ca-paper").axis("accel_x")
    assert axis.ar_noise_variance is not None
    a = np.array(axis.ar_coefficients)
    rate = float(axis.ar_rate_hz or 20.0)
    x = ar_process(
        a, float(np.sqrt(axis.ar_noise_variance)), 3600 * 20, seed=5, burn=200_000
    )  # the slow pole (60 s) needs a long burn-in
    model = model_series(x, rate, "accel_x", "m/s^2", max_order=10)
    assert model.ar.order_by["mdl"] == 4
    assert model.ar.stable
    assert model.warnings == ()  # a 60 s pole in an hour is not a unit root
    fit = fit_ar(x, rate, max_order=10, order=4)
    assert np.all(np.abs(fit.coefficients - a) < 3 * fit.std_errors)
    assert abs(fit.noise_variance / axis.ar_noise_variance - 1) < 0.02
