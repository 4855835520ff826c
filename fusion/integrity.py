"""Divergence checks: innovation consistency over sliding windows, and physical limits.

A filter whose estimate has drifted refuses good fixes (their innovations fail the gate),
coasts and drifts further: the single-measurement gate cannot tell a bad fix from a bad
estimate.  Two kinds of evidence can:

* ``NisWindow``: the normalised innovations squared of one aid over its last ``size``
  measurements (refused ones included).  For a consistent filter their sum is chi-square
  with the summed degrees of freedom; a sum above its ``probability`` quantile says the
  covariance understates the error.  ``ratio`` (mean NIS per degree of freedom, >= 1) is
  what the pose's sigmas are inflated by (its square root) while that lasts.
* ``limits_exceeded``: a nominal state no land vehicle reaches (speed, tilt, bias estimates
  far outside any MEMS part's), or a non-finite one.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from functools import cache

import scipy.stats


@cache
def _chi2_quantile(probability: float, dof: int) -> float:
    return float(scipy.stats.chi2.ppf(probability, dof))


class NisWindow:
    """The last ``size`` NIS values of one aid."""

    def __init__(self, size: int, probability: float) -> None:
        self.probability = probability
        self._values: deque[tuple[float, int]] = deque(maxlen=size)
        # kept as plain attributes, read for every pose: they change only at add/clear
        self.inconsistent = False  # the NIS sum above its chi-square quantile (when full)
        self.ratio = 1.0  # mean NIS per degree of freedom, at least 1

    def add(self, nis: float, dof: int) -> None:
        self._values.append((nis if math.isfinite(nis) else 1e12, dof))
        total = sum(v for v, _ in self._values)  # recomputed: the window is short
        dofs = sum(d for _, d in self._values)
        full = len(self._values) == self._values.maxlen
        self.inconsistent = full and total > _chi2_quantile(self.probability, dofs)
        self.ratio = max(1.0, total / dofs) if dofs else 1.0

    def clear(self) -> None:
        self._values.clear()
        self.inconsistent, self.ratio = False, 1.0


@dataclass(frozen=True, slots=True)
class Limits:
    """What no land vehicle's state reaches; beyond them the estimate has diverged."""

    speed_mps: float
    accel_bias_mps2: float
    gyro_bias_radps: float
    tilt_rad: float


def limits_exceeded(
    limits: Limits,
    velocity: tuple[float, float],
    tilt: tuple[float, float],
    accel_bias: tuple[float, float],
    gyro_bias: float,
) -> str | None:
    """Which limit the state is beyond ("speed", "tilt", "accel-bias", "gyro-bias"), or
    None; a non-finite value is beyond every limit (the comparisons are written so NaN
    fails).  ``tilt``: roll and pitch of the body (the mounting taken out)."""
    vn, ve = velocity
    if not vn * vn + ve * ve <= limits.speed_mps**2:
        return "speed"
    if not max(abs(tilt[0]), abs(tilt[1])) <= limits.tilt_rad:
        return "tilt"
    if not (
        abs(accel_bias[0]) <= limits.accel_bias_mps2
        and abs(accel_bias[1]) <= limits.accel_bias_mps2
    ):
        return "accel-bias"
    if not abs(gyro_bias) <= limits.gyro_bias_radps:
        return "gyro-bias"
    return None
