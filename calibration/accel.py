"""Accelerometer zero-offset bias and first-order scale factor (Park & Gao 2008, section 4).

Error model per axis (paper eq. 2)::

    measured = (1 + S) * reference + B + noise

with ``reference`` the specific force along the axis (m/s^2) that the table's
known orientation implies, S dimensionless (-0.00093 = -0.093 %) and B in
m/s^2.  Corrected output is ``(measured - B) / (1 + S)`` - the ``bias`` and
``scale_factor`` of the sensor-model file.

Specific force at rest, body frame forward-right-down, roll phi and pitch
theta (:func:`gravity_reference`)::

    f_b = (g sin(theta), -g sin(phi) cos(theta), -g cos(phi) cos(theta))

so a level axis pointing *down* reads -g.  Local gravity is an argument;
the paper used 9.8080 m/s^2 (Multi-Sensor Lab, University of Calgary).

Two ways to collect:

* static positions (:func:`calibrate_static`): each position's mean against
  its reference; six faces up/down is the classic set, any set with at
  least two distinct references per axis works;
* a table rotating at constant rate about a horizontal axis
  (:func:`calibrate_rotating`): the two axes in the plane of rotation see
  g cos(w t + phase); the rate w is estimated from every run (the paper:
  "the angular velocity should be calculated for every run"), then bias and
  amplitude (1 + S) g by least squares.  The axis along the rotation axis
  sees only its bias.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from calibration.lsq import fit_linear
from calibration.prepare import ModelInputError, unit_for_gain

FloatArray = NDArray[np.float64]

PAPER_GRAVITY = 9.8080  # m/s^2, Park & Gao 2008 section 4
ACCEL_AXES = ("accel_x", "accel_y", "accel_z")
# a MEMS scale-factor error is a few % at most (RGA300CA: < 1 %); beyond 50 % the
# values are in another unit or the axis is reversed, and the "calibration" is garbage
MAX_SCALE_FACTOR = 0.5


@dataclass(frozen=True, slots=True)
class AxisCalibration:
    """Bias and scale factor of one axis, with 1-sigma uncertainties from the fit."""

    axis: str
    unit: str  # of bias and residuals: "m/s^2" or "rad/s"
    bias: float
    bias_sigma: float
    scale_factor: float | None  # None: the axis saw no varying reference
    scale_factor_sigma: float | None
    residual_rms: float
    observations: int

    def correct(self, measured: FloatArray) -> FloatArray:
        sf = 0.0 if self.scale_factor is None else self.scale_factor
        return np.asarray((measured - self.bias) / (1.0 + sf), dtype=np.float64)


def implausible_scale_factor(cal: AxisCalibration, given: str | None = None) -> str | None:
    """Why a fitted scale factor cannot be a sensor's, naming the ``--unit`` to use; or None.

    ``given`` is the unit the values were converted from (None: read as SI).
    """
    sf = cal.scale_factor
    if sf is None or abs(sf) <= MAX_SCALE_FACTOR:
        return None
    gain = 1.0 + sf
    head = (
        f"{cal.axis}: scale factor {sf * 100:+.4g} % (output {gain:.4g} x the reference) "
        f"is not a sensor error (a MEMS sensor's is under {MAX_SCALE_FACTOR * 100:.0f} %)"
    )
    hint = unit_for_gain(gain, cal.unit, given)
    if hint is not None and hint != (given or cal.unit):
        sign = "; the axis also reads against its reference" if gain < 0 else ""
        return f"{head}: the values look like {hint}{sign}; use --unit {hint}"
    if gain < 0:
        return f"{head}: the axis reads against its reference (axis or reference sign reversed)"
    return f"{head}: wrong --unit, or a reference that does not belong to the data"


def gravity_reference(
    roll_rad: float, pitch_rad: float, gravity: float = PAPER_GRAVITY
) -> FloatArray:
    """Specific force (x, y, z) at rest for a forward-right-down sensor at roll, pitch."""
    return np.array(
        [
            gravity * math.sin(pitch_rad),
            -gravity * math.sin(roll_rad) * math.cos(pitch_rad),
            -gravity * math.cos(roll_rad) * math.cos(pitch_rad),
        ]
    )


def face_reference(up: str, gravity: float = PAPER_GRAVITY) -> FloatArray:
    """Reference for a six-position test: ``up`` is the axis pointing up, e.g. "+x", "-z".

    An axis pointing up reads +g (the specific force opposes gravity).
    """
    if len(up) != 2 or up[0] not in "+-" or up[1] not in "xyz":
        raise ModelInputError(f"position {up!r}: expected +x, -x, +y, -y, +z or -z")
    ref = np.zeros(3)
    ref["xyz".index(up[1])] = gravity if up[0] == "+" else -gravity
    return ref


def fit_scale_and_bias(
    axis: str, unit: str, measured: FloatArray, reference: FloatArray
) -> AxisCalibration:
    """``measured = (1 + S) * reference + B`` by least squares (eq. 2, and eq. 4 for gyros)."""
    design = np.column_stack([reference, np.ones_like(reference)])
    fit = fit_linear(design, measured)
    gain, bias = fit.params
    gain_sigma, bias_sigma = fit.sigmas
    return AxisCalibration(
        axis=axis,
        unit=unit,
        bias=float(bias),
        bias_sigma=float(bias_sigma),
        scale_factor=float(gain) - 1.0,
        scale_factor_sigma=float(gain_sigma),
        residual_rms=fit.residual_rms,
        observations=measured.size,
    )


def calibrate_static(
    measured: FloatArray,
    reference: FloatArray,
    axes: Sequence[str] = ACCEL_AXES,
) -> dict[str, AxisCalibration]:
    """Bias and scale factor per axis from P static positions.

    ``measured`` and ``reference`` are (P, len(axes)): each position's mean
    output and its reference specific force, m/s^2.
    """
    meas = np.asarray(measured, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if meas.shape != ref.shape or meas.ndim != 2 or meas.shape[1] != len(axes):
        raise ModelInputError(
            f"measured {meas.shape} and reference {ref.shape} must both be (positions, {len(axes)})"
        )
    if meas.shape[0] < 2:
        raise ModelInputError(
            f"{meas.shape[0]} position(s): bias and scale factor need at least two "
            "positions with different references per axis"
        )
    out: dict[str, AxisCalibration] = {}
    for i, axis in enumerate(axes):
        try:
            out[axis] = fit_scale_and_bias(axis, "m/s^2", meas[:, i], ref[:, i])
        except ModelInputError as exc:
            raise ModelInputError(f"{axis}: {exc}") from None
    return out


def position_means(
    samples: FloatArray, reference: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Group samples by identical reference rows: (means, references, counts)."""
    samples = np.asarray(samples, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    refs, index = np.unique(reference, axis=0, return_inverse=True)
    index = index.reshape(-1)
    counts = np.bincount(index)
    # weighted bincounts: one pass per axis (a mask per position is quadratic in positions)
    sums = np.stack([np.bincount(index, weights=col) for col in samples.T], axis=1)
    means = sums / counts[:, None]
    return means, refs, counts


@dataclass(frozen=True, slots=True)
class RotatingResult:
    axes: dict[str, AxisCalibration]
    rate_rad_s: float  # the table's rotation rate, estimated from this run
    phase_rad: dict[str, float]


def _design(t: FloatArray, omega: float) -> FloatArray:
    return np.column_stack([np.cos(omega * t), np.sin(omega * t), np.ones_like(t)])


def calibrate_rotating(
    t_s: FloatArray,
    samples: FloatArray,
    axes: Sequence[str],
    gravity: float = PAPER_GRAVITY,
    rate_guess_rad_s: float | None = None,
) -> RotatingResult:
    """Bias and scale factor from a constant-rate rotation about a horizontal axis.

    ``samples`` is (N, len(axes)) in m/s^2.  Axes whose sinusoid amplitude is
    below 0.1 g are taken to lie along the rotation axis: bias only.
    """
    t = np.asarray(t_s, dtype=np.float64)
    data = np.asarray(samples, dtype=np.float64).reshape(t.size, -1)
    if data.shape[1] != len(axes):
        raise ModelInputError(f"samples have {data.shape[1]} columns for {len(axes)} axes")
    if t.size < 20 or not np.all(np.diff(t) > 0):
        raise ModelInputError("rotating-table run needs >= 20 samples with increasing time")
    if not np.all(np.isfinite(data)):
        raise ModelInputError("rotating-table run contains NaN or infinite values")
    t = t - t[0]
    span = t[-1]
    swing = data.std(axis=0)
    main = int(np.argmax(swing))
    # a sinusoid of amplitude A has std A / sqrt(2); an axis in the plane of rotation swings by g
    moving = [i for i in range(len(axes)) if swing[i] > 0.1 * gravity / math.sqrt(2)]
    if not moving:
        raise ModelInputError(
            f"no axis swings by 0.1 g (the most, {axes[main]}, by "
            f"{swing[main] * math.sqrt(2):.3g} m/s^2): the table did not rotate"
        )
    if rate_guess_rad_s is None:
        # FFT peak of the axis that swings most (uniform resampling is not needed for a guess)
        spectrum = np.abs(np.fft.rfft(data[:, main] - data[:, main].mean()))
        freqs = np.fft.rfftfreq(t.size, span / (t.size - 1))
        k = int(np.argmax(spectrum[1:])) + 1
        rate_guess_rad_s = 2 * math.pi * float(freqs[k])
    if rate_guess_rad_s * span < 2 * math.pi:
        raise ModelInputError(
            f"the run covers less than one revolution ({span:.1f} s at "
            f"{math.degrees(rate_guess_rad_s):.2f} deg/s): record at least one full turn"
        )

    def rss(omega: float) -> float:
        a = _design(t, omega)
        total = 0.0
        for i in moving:
            coef, *_ = np.linalg.lstsq(a, data[:, i], rcond=None)
            r = data[:, i] - a @ coef
            total += float(r @ r)
        return total

    step = 2 * math.pi / span  # one FFT bin
    best = optimize.minimize_scalar(
        rss,
        bounds=(max(rate_guess_rad_s - step, step / 4), rate_guess_rad_s + step),
        method="bounded",
        options={"xatol": 1e-12 * rate_guess_rad_s},
    )
    omega = float(best.x)
    design = _design(t, omega)
    result: dict[str, AxisCalibration] = {}
    phases: dict[str, float] = {}
    for i, axis in enumerate(axes):
        if i not in moving:
            fit = fit_linear(np.ones((t.size, 1)), data[:, i])
            result[axis] = AxisCalibration(
                axis,
                "m/s^2",
                float(fit.params[0]),
                float(fit.sigmas[0]),
                None,
                None,
                fit.residual_rms,
                t.size,
            )
            continue
        fit = fit_linear(design, data[:, i])
        c, s, bias = fit.params
        amp = math.hypot(c, s)
        cov = fit.covariance[:2, :2]
        grad = np.array([c, s]) / amp
        amp_sigma = math.sqrt(float(grad @ cov @ grad))
        result[axis] = AxisCalibration(
            axis=axis,
            unit="m/s^2",
            bias=float(bias),
            bias_sigma=float(fit.sigmas[2]),
            scale_factor=amp / gravity - 1.0,
            scale_factor_sigma=amp_sigma / gravity,
            residual_rms=fit.residual_rms,
            observations=t.size,
        )
        phases[axis] = math.atan2(-s, c)
    return RotatingResult(result, omega, phases)
