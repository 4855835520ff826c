"""Estimate the IMU's time offset against GPS from the drive itself (no truth needed).

Between two GPS fixes the course over ground turns by the integral of the yaw rate (a car
does not slide sideways).  For a candidate offset ``tau`` added to the IMU times, the
yaw-rate integral over each fix interval is read off the cumulative integral; the offset
that best matches the GPS course changes (least squares, fixes faster than
``min_speed_mps``) is the estimate.  Works with any fix rate (1 Hz GPS is enough).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def estimate_imu_time_offset(
    imu_time_s: Array,
    yaw_rate_down: Array,
    fix_time_s: Array,
    course_rad: Array,
    speed_mps: Array,
    *,
    search_s: float = 0.3,
    step_s: float = 0.001,
    min_speed_mps: float = 3.0,
) -> tuple[float, float]:
    """(offset to add to IMU times in s, RMS course-change residual in rad at that offset)."""
    dt = np.diff(imu_time_s)
    mid = 0.5 * (yaw_rate_down[1:] + yaw_rate_down[:-1])
    integral = np.concatenate([[0.0], np.cumsum(mid * dt)])
    turn = np.angle(np.exp(1j * np.diff(course_rad)))
    fast = (speed_mps[1:] > min_speed_mps) & (speed_mps[:-1] > min_speed_mps)
    t0, t1 = fix_time_s[:-1][fast], fix_time_s[1:][fast]
    turn = turn[fast]

    def misfit(tau: float) -> float:
        shifted = imu_time_s + tau
        predicted = np.interp(t1, shifted, integral) - np.interp(t0, shifted, integral)
        return float(np.sqrt(np.mean((turn - predicted) ** 2)))

    return _grid_minimum(misfit, search_s, step_s)


def estimate_velocity_latency(
    fix_time_s: Array,
    north_m: Array,
    east_m: Array,
    vel_n: Array,
    vel_e: Array,
    *,
    search_s: float = 0.5,
    step_s: float = 0.005,
) -> float:
    """How late (s) the receiver's velocity is against its own positions.

    Receivers often report a velocity filtered over the last epochs: the velocity stamped
    ``t`` describes ``t - latency``.  Compared with the central difference of the
    positions (which carry no such lag); the latency minimising the RMS difference wins.
    """
    dn = np.gradient(north_m, fix_time_s)
    de = np.gradient(east_m, fix_time_s)
    inner = slice(3, -3)

    def misfit(lag: float) -> float:
        vn = np.interp(fix_time_s + lag, fix_time_s, vel_n)
        ve = np.interp(fix_time_s + lag, fix_time_s, vel_e)
        return float(np.sqrt(np.mean(((vn - dn) ** 2 + (ve - de) ** 2)[inner])))

    return _grid_minimum(misfit, search_s, step_s)[0]


def _grid_minimum(
    misfit: Callable[[float], float], search_s: float, step_s: float
) -> tuple[float, float]:
    """(argument, value) of the smallest misfit on a grid over [-search_s, search_s]."""
    best = (0.0, float("inf"))
    for x in np.arange(-search_s, search_s + step_s / 2, step_s):
        value = misfit(float(x))
        if value < best[1]:
            best = (float(x), value)
    return best
