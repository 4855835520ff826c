"""Linear least squares with the parameter covariance (shared by the calibrations)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calibration.prepare import ModelInputError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LinearFit:
    params: FloatArray
    covariance: FloatArray  # s^2 (A^T A)^-1, s^2 = RSS / (n - p)
    residuals: FloatArray
    dof: int

    @property
    def sigmas(self) -> FloatArray:
        return np.asarray(np.sqrt(np.diag(self.covariance)), dtype=np.float64)

    @property
    def residual_rms(self) -> float:
        return float(np.sqrt(np.mean(self.residuals**2)))


def fit_linear(design: FloatArray, y: FloatArray) -> LinearFit:
    """Solve y = A p in the least-squares sense; the covariance assumes equal, white errors."""
    a = np.asarray(design, dtype=np.float64)
    obs = np.asarray(y, dtype=np.float64)
    n, p = a.shape
    if n < p:
        raise ModelInputError(f"{n} observations cannot determine {p} parameters")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(obs))):
        raise ModelInputError("least squares: observations contain NaN or infinite values")
    if np.linalg.matrix_rank(a) < p:
        raise ModelInputError(
            "least squares: the positions/rates do not separate bias from scale factor "
            "(need at least two different reference values)"
        )
    params, *_ = np.linalg.lstsq(a, obs, rcond=None)
    residuals = obs - a @ params
    dof = n - p
    s2 = float(residuals @ residuals) / dof if dof > 0 else 0.0
    covariance = s2 * np.linalg.inv(a.T @ a)
    return LinearFit(np.asarray(params), np.asarray(covariance), residuals, dof)
