"""Sensor-error models as blocks of filter states (pure: every transition takes ``dt``).

Each block models one sensor axis's residual bias ``b - b_hat`` and contributes ``size``
states; element 0 is the bias that enters the sensor.  A block gives its transition over an
interval (``dt`` seconds, or ``steps`` ticks of its own clock for discrete AR models) as
``(phi, q)``, and its initial covariance.

* random constant: ``phi = 1``, ``q = rw^2 dt`` (``rw = 0``: the paper's eq. 13-15).
* first-order Gauss-Markov: exact, ``phi = exp(-beta dt)``, ``q = sigma^2 (1 - phi^2)``.
* AR(p), paper sign ``X_t + a_1 X_{t-1} + ... + a_p X_{t-p} = e_t``: companion form with
  first row ``[-a_1 ... -a_p]`` and identity below, stepping at ``rate_hz`` (m ticks give
  ``phi = C^m`` and the matching summed noise).
* white: the state is re-drawn every interval (``phi = 0``), ``q = density^2 / dt`` so that
  its integral through ``dt`` has the white noise's variance ``density^2 dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class RandomConstant:
    sigma0: float
    random_walk: float = 0.0  # unit/sqrt(s)
    size: int = 1
    kind: str = "random-constant"

    def transition(self, dt: float, steps: int = 0) -> tuple[Matrix, Matrix]:
        return np.ones((1, 1)), np.full((1, 1), self.random_walk**2 * dt)

    def initial_covariance(self) -> Matrix:
        return np.full((1, 1), self.sigma0**2)


@dataclass(frozen=True)
class GaussMarkov:
    sigma: float
    beta_per_s: float
    sigma0: float | None = None  # initial 1-sigma; default the stationary sigma
    size: int = 1
    kind: str = "gauss-markov"

    def transition(self, dt: float, steps: int = 0) -> tuple[Matrix, Matrix]:
        phi = math.exp(-self.beta_per_s * dt)
        return np.full((1, 1), phi), np.full((1, 1), self.sigma**2 * (1.0 - phi * phi))

    def initial_covariance(self) -> Matrix:
        s0 = self.sigma if self.sigma0 is None else self.sigma0
        return np.full((1, 1), s0**2)


def companion(coefficients: tuple[float, ...]) -> Matrix:
    """Companion matrix of ``X_t + a_1 X_{t-1} + ... = e_t`` (paper sign) for state
    ``[X_t, X_{t-1}, ..., X_{t-p+1}]``."""
    p = len(coefficients)
    c = np.zeros((p, p))
    c[0, :] = [-a for a in coefficients]
    c[1:, :-1] = np.eye(p - 1)
    return c


@dataclass(frozen=True)
class AutoRegressive:
    coefficients: tuple[float, ...]  # a_1..a_p, paper sign
    noise_variance: float  # variance of e_t per AR step
    rate_hz: float
    _powers: list[tuple[Matrix, Matrix]] = field(default_factory=list, compare=False, repr=False)
    kind: str = "ar"

    @property
    def size(self) -> int:
        return len(self.coefficients)

    def __post_init__(self) -> None:
        roots = np.roots([1.0, *self.coefficients])
        if np.any(np.abs(roots) >= 1.0):
            raise ValueError(f"AR coefficients {self.coefficients} are not stable")

    def transition(self, dt: float, steps: int = 0) -> tuple[Matrix, Matrix]:
        """Over ``steps`` AR ticks (``dt`` is not used: the AR model is discrete)."""
        powers = self._powers
        if len(powers) <= steps:
            if not powers:
                powers.append((np.eye(self.size), np.zeros((self.size, self.size))))
            c = companion(self.coefficients)
            q1 = np.zeros((self.size, self.size))
            q1[0, 0] = self.noise_variance
        while len(powers) <= steps:
            phi, q = powers[-1]
            powers.append((c @ phi, c @ q @ c.T + q1))
        return powers[steps]

    def initial_covariance(self) -> Matrix:
        c = companion(self.coefficients)
        q1 = np.zeros((self.size, self.size))
        q1[0, 0] = self.noise_variance
        p: Matrix = scipy.linalg.solve_discrete_lyapunov(c, q1)
        return p

    def ticks(self, t0_ns: int, time_ns: int) -> int:
        """AR ticks since ``t0_ns`` (integer arithmetic so every implementation agrees)."""
        return int((time_ns - t0_ns) * self.rate_hz // 1_000_000_000)


@dataclass(frozen=True)
class White:
    density: float  # unit*sqrt(s)
    size: int = 1
    kind: str = "white"

    def transition(self, dt: float, steps: int = 0) -> tuple[Matrix, Matrix]:
        return np.zeros((1, 1)), np.full((1, 1), self.density**2 / max(dt, 1e-6))

    def initial_covariance(self) -> Matrix:
        return np.full((1, 1), self.density**2 / 0.01)


Block = RandomConstant | GaussMarkov | AutoRegressive | White
