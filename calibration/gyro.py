"""Gyro zero-offset bias and first-order scale factor from a stepped rate table.

Error model (paper eq. 4): ``measured = (1 + S) * rate + B + noise``.

The paper's schedule (section 4): 0 -> 80 -> -80 -> 0 deg/s in 10 deg/s
steps, 33 steps, each dwell about 10 s to settle and 10 s to sample.  Each
step's *sample* window is averaged; the 33 means against the table rates
give B and S by least squares.  The Earth's rate along the table axis is
"nominal" in the paper; pass ``earth_rate_rad_s`` (e.g. -Omega sin(lat) for
a down-pointing axis) to include it in the reference.

When the log's start is not aligned to the schedule (``start_s=None``), the
offset is searched within one dwell for the least residual.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calibration.accel import AxisCalibration, fit_scale_and_bias
from calibration.prepare import ModelInputError

FloatArray = NDArray[np.float64]

PAPER_SETTLE_S = 10.0
PAPER_SAMPLE_S = 10.0
EARTH_RATE_RAD_S = 7.2921151467e-5


def paper_schedule_deg_s() -> tuple[float, ...]:
    """0, 10, ..., 80, 70, ..., -80, -70, ..., 0 deg/s: the paper's 33 steps."""
    up = list(range(0, 81, 10))
    down = list(range(70, -81, -10))
    back = list(range(-70, 1, 10))
    return tuple(float(v) for v in up + down + back)


@dataclass(frozen=True, slots=True)
class StepMeans:
    rates_rad_s: FloatArray
    means: FloatArray
    stds: FloatArray
    counts: NDArray[np.int64]
    start_s: float


def step_means(
    t_s: FloatArray,
    x: FloatArray,
    rates_rad_s: Sequence[float],
    *,
    settle_s: float = PAPER_SETTLE_S,
    sample_s: float = PAPER_SAMPLE_S,
    start_s: float = 0.0,
) -> StepMeans:
    """Mean of each step's sample window [start + k dwell + settle, ... + sample)."""
    _check_schedule(settle_s, sample_s, start_s)
    t = np.asarray(t_s, dtype=np.float64)
    data = np.asarray(x, dtype=np.float64)
    if t.shape != data.shape or t.ndim != 1:
        raise ModelInputError("time and rate series must be 1-D and the same length")
    if not np.all(np.isfinite(data)):
        raise ModelInputError("rate-table run contains NaN or infinite values")
    dwell = settle_s + sample_s
    k = np.arange(len(rates_rad_s))
    lo = np.searchsorted(t, start_s + k * dwell + settle_s)
    hi = np.searchsorted(t, start_s + k * dwell + dwell)
    counts = hi - lo
    if np.any(counts < 2):
        bad = int(np.argmax(counts < 2))
        raise ModelInputError(
            f"step {bad + 1} of {len(rates_rad_s)} has {counts[bad]} samples in its window: "
            f"the run ({t[0]:.1f}..{t[-1]:.1f} s) is shorter than the schedule "
            f"({len(rates_rad_s)} x {dwell:g} s from {start_s:g} s)?"
        )
    csum = np.concatenate(([0.0], np.cumsum(data)))
    csum2 = np.concatenate(([0.0], np.cumsum((data - data.mean()) ** 2)))
    means = (csum[hi] - csum[lo]) / counts
    var = (csum2[hi] - csum2[lo]) / counts - (means - data.mean()) ** 2
    return StepMeans(
        np.asarray(rates_rad_s, dtype=np.float64),
        means,
        np.sqrt(np.maximum(var, 0.0)),
        counts.astype(np.int64),
        start_s,
    )


def _check_schedule(settle_s: float, sample_s: float, start_s: float | None) -> None:
    if not (math.isfinite(settle_s) and settle_s >= 0):
        raise ModelInputError(f"settle time must be >= 0 s, got {settle_s:g}")
    if not (math.isfinite(sample_s) and sample_s > 0):
        raise ModelInputError(f"sample window must be > 0 s, got {sample_s:g}")
    if start_s is not None and not math.isfinite(start_s):
        raise ModelInputError(f"start must be a number of seconds, got {start_s:g}")


def _fit(steps: StepMeans, earth_rate_rad_s: float, axis: str) -> AxisCalibration:
    reference = steps.rates_rad_s + earth_rate_rad_s
    return fit_scale_and_bias(axis, "rad/s", steps.means, reference)


@dataclass(frozen=True, slots=True)
class RateTableResult:
    calibration: AxisCalibration
    steps: StepMeans


def calibrate_rate_table(
    t_s: FloatArray,
    x: FloatArray,
    rates_rad_s: Sequence[float] | None = None,
    *,
    settle_s: float = PAPER_SETTLE_S,
    sample_s: float = PAPER_SAMPLE_S,
    start_s: float | None = 0.0,
    earth_rate_rad_s: float = 0.0,
    axis: str = "gyro_z",
) -> RateTableResult:
    """Bias and scale factor of one gyro axis from one stepped rate-table run."""
    rates = (
        [math.radians(r) for r in paper_schedule_deg_s()]
        if rates_rad_s is None
        else list(rates_rad_s)
    )
    _check_schedule(settle_s, sample_s, start_s)
    t = np.asarray(t_s, dtype=np.float64)
    if start_s is None:
        dwell = settle_s + sample_s
        best: tuple[float, float] | None = None
        for offset in np.arange(0.0, dwell, min(0.1, dwell / 50)):
            start = float(t[0] + offset)
            try:
                steps = step_means(t, x, rates, settle_s=settle_s, sample_s=sample_s, start_s=start)
                trial = _fit(steps, 0.0, axis)
            except ModelInputError:
                continue
            if best is None or trial.residual_rms < best[0]:
                best = (trial.residual_rms, start)
        if best is None:
            raise ModelInputError("no start offset fits the schedule: is the run complete?")
        start_s = best[1]
    steps = step_means(t, x, rates, settle_s=settle_s, sample_s=sample_s, start_s=start_s)
    return RateTableResult(_fit(steps, earth_rate_rad_s, axis), steps)
