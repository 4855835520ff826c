"""Measurement models of the aids: each gives ``(z, H, R)`` for the error state.

The innovation ``z`` is the measurement less its prediction from the nominal state; ``H``
maps the error state ``dx = truth - estimate`` to it; ``R`` is the measurement's noise.
The functions are pure: the navigator passes its state in, checks whether the aid is on
and applies what they return (fusion.navigator).  State indices as fusion.navigator's.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from fusion.geodesy import wrap

Matrix = NDArray[np.float64]
N, E, VN, VE, PSI = range(5)


class Measurement(NamedTuple):
    z: Matrix
    H: Matrix
    R: Matrix


def gps_position(
    dim: int, predicted: tuple[float, float], fix: tuple[float, float], sigma: tuple[float, float]
) -> Measurement:
    """A fix's north/east against the position ``predicted`` at the fix's time."""
    z = np.array([fix[0] - predicted[0], fix[1] - predicted[1]])
    H = np.zeros((2, dim))
    H[0, N] = H[1, E] = 1.0
    sn, se = sigma
    return Measurement(z, H, np.diag([sn * sn, se * se]))


def gps_velocity(
    dim: int, predicted: tuple[float, float], fix: tuple[float, float], sigma: float
) -> Measurement:
    """A fix's north/east velocity against the velocity ``predicted`` at its time."""
    z = np.array([fix[0] - predicted[0], fix[1] - predicted[1]])
    H = np.zeros((2, dim))
    H[0, VN] = H[1, VE] = 1.0
    return Measurement(z, H, np.eye(2) * sigma * sigma)


def compass(dim: int, predicted_rad: float, heading_rad: float, sigma_rad: float) -> Measurement:
    """A true heading (declination applied) against the heading predicted at its time."""
    z = np.array([wrap(heading_rad - predicted_rad)])
    H = np.zeros((1, dim))
    H[0, PSI] = 1.0
    return Measurement(z, H, np.array([[sigma_rad**2]]))


def nhc(dim: int, vn: float, ve: float, psi: float, sigma_mps: float) -> Measurement:
    """Non-holonomic constraint: the body's lateral velocity is zero (a car does not slide)."""
    cps, sps = math.cos(psi), math.sin(psi)
    lateral = -sps * vn + cps * ve
    forward = cps * vn + sps * ve
    H = np.zeros((1, dim))
    H[0, VN], H[0, VE], H[0, PSI] = -sps, cps, -forward
    return Measurement(np.array([-lateral]), H, np.array([[sigma_mps**2]]))


def zupt(dim: int, vn: float, ve: float, sigma_mps: float) -> Measurement:
    """Zero velocity update at a standstill."""
    H = np.zeros((2, dim))
    H[0, VN] = H[1, VE] = 1.0
    return Measurement(np.array([-vn, -ve]), H, np.eye(2) * sigma_mps**2)


def zaru(dim: int, gyro_bias_at: int, mean_rate: float, variance: float) -> Measurement:
    """Zero angular rate update: the mean corrected yaw rate at a standstill is the yaw
    gyro's bias error (``gyro_bias_at``: its state; ``variance`` includes the mean's own
    white noise)."""
    H = np.zeros((1, dim))
    H[0, gyro_bias_at] = -1.0
    return Measurement(np.array([-mean_rate]), H, np.array([[variance]]))
