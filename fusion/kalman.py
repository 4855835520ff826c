"""Kalman engine: pure functions on numpy arrays (no state, ``dt`` lives in the caller's Phi/Q)."""

from __future__ import annotations

from functools import cache

import numpy as np
from numpy.typing import NDArray

Matrix = NDArray[np.float64]


@cache
def _identity(n: int) -> Matrix:
    """``np.eye(n)``, made once per size (read-only: it is shared)."""
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


def propagate(P: Matrix, phi: Matrix, q: Matrix) -> Matrix:
    """``Phi P Phi^T + Q``, symmetrised."""
    out = phi @ P @ phi.T + q
    return 0.5 * (out + out.T)


def innovation(P: Matrix, H: Matrix, R: Matrix) -> Matrix:
    """Innovation covariance ``S = H P H^T + R``."""
    return H @ P @ H.T + R


def nis(z: Matrix, S: Matrix) -> float:
    """Normalised innovation squared ``z^T S^-1 z``."""
    return float(z @ np.linalg.solve(S, z))


def update(P: Matrix, z: Matrix, H: Matrix, R: Matrix, S: Matrix) -> tuple[Matrix, Matrix]:
    """Error-state update from a zero prior: returns ``(dx, P+)`` (Joseph form)."""
    K = np.linalg.solve(S, H @ P).T  # P H^T S^-1, with S and P symmetric
    dx = K @ z
    ikh = _identity(P.shape[0]) - K @ H
    P_new = ikh @ P @ ikh.T + K @ R @ K.T
    return dx, 0.5 * (P_new + P_new.T)


def is_positive_definite(P: Matrix) -> bool:
    """Symmetric positive definite: a Cholesky factor exists (and every entry is finite)."""
    if not np.isfinite(P).all():
        return False
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return False
    return True


def nearest_positive_definite(P: Matrix, floor: float = 1e-12) -> Matrix:
    """``P`` symmetrised with its eigenvalues raised to at least ``floor`` times the
    largest (and ``floor`` absolute): a round-off casualty made usable again."""
    sym = 0.5 * (P + P.T)
    values, vectors = np.linalg.eigh(sym)
    least = max(floor * float(np.max(np.abs(values))), floor)
    values = np.maximum(values, least)
    out = (vectors * values) @ vectors.T
    return np.asarray(0.5 * (out + out.T), dtype=np.float64)


def rts_gain(P_post: Matrix, phi: Matrix, P_prior_next: Matrix) -> Matrix:
    """Rauch-Tung-Striebel gain ``C = P_k Phi^T (P_{k+1|k})^-1``."""
    return np.asarray(np.linalg.solve(P_prior_next, phi @ P_post).T, dtype=np.float64)


def inflation(P: Matrix, z: Matrix, H: Matrix, R: Matrix, limit: float) -> float:
    """The factor ``lam >= 1`` with ``z^T (lam H P H^T + R)^-1 z = limit`` (the NIS falls
    as ``lam`` grows; bisection in log space), capped at 1e6."""
    A = H @ P @ H.T
    if nis(z, A + R) <= limit:
        return 1.0
    lo, hi = 1.0, 1e6
    if nis(z, hi * A + R) > limit:
        return hi
    for _ in range(40):
        mid = (lo * hi) ** 0.5
        if nis(z, mid * A + R) > limit:
            lo = mid
        else:
            hi = mid
    return hi
