"""The filter's start-up: what is averaged before it runs, and the levelling from it.

Two starts (fusion.navigator runs the phases): a static one, ``init_static_s`` of
standstill averaged for roll/pitch, the gyro biases and the standstill detector's reference
spreads; and one while driving, ``init_in_motion_s`` of driving whose mean specific force,
less the GPS velocity's change, is gravity.
"""

from __future__ import annotations

import math

import numpy as np

from fusion.standstill import RunningSpread


class StartupAverage:
    """Sums of calibrated body samples (and compass readings) since the average began."""

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s  # of the spreads (the standstill detector's window)
        self.start_ns: int | None = None
        self.sums = [0.0] * 6  # fx, fy, fz, wx, wy, wz
        self.count = 0
        self._gyro = RunningSpread(1e9)
        self._accel = RunningSpread(1e9)
        self.gyro_spreads: list[float] = []
        self.accel_spreads: list[float] = []
        self.compass_sum = [0.0, 0.0]  # cos, sin of the magnetic headings
        self.moving_from: tuple[int, float, float] | None = None  # (time, v_n, v_e) at start

    def restart(self) -> None:
        self.start_ns = None
        self.sums = [0.0] * 6
        self.count = 0
        self.compass_sum = [0.0, 0.0]
        self.gyro_spreads, self.accel_spreads = [], []
        self.moving_from = None

    def add(self, t: int, fb: tuple[float, ...], wb: tuple[float, ...]) -> None:
        if self.start_ns is None:
            self.start_ns = t
            self._gyro = RunningSpread(self.window_s)
            self._accel = RunningSpread(self.window_s)
        for i, v in enumerate((*fb, *wb)):
            self.sums[i] += v
        self.count += 1
        self._gyro.add(t, wb[2])
        self._accel.add(t, math.sqrt(fb[0] ** 2 + fb[1] ** 2 + fb[2] ** 2))
        # a spread once the window has filled (it held > 10 samples only above ~20 Hz: at
        # the paper's 20 Hz a slightly slow IMU clock left ZUPT and ZARU off for good)
        if t - self.start_ns >= self.window_s * 1e9 and self._gyro.count >= 3:
            self.gyro_spreads.append(self._gyro.std)
            self.accel_spreads.append(self._accel.std)

    def add_compass(self, heading_rad: float) -> None:
        self.compass_sum[0] += math.cos(heading_rad)
        self.compass_sum[1] += math.sin(heading_rad)

    def means(self) -> tuple[float, ...]:
        """Mean fx, fy, fz, wx, wy, wz."""
        k = 1.0 / self.count
        return tuple(s * k for s in self.sums)

    def spreads(self) -> tuple[float, float] | None:
        """Median gyro and |f| spreads over the windows seen, None if none filled."""
        if not self.gyro_spreads:
            return None
        return float(np.median(self.gyro_spreads)), float(np.median(self.accel_spreads))


def level(force: tuple[float, float, float]) -> tuple[float, float]:
    """(roll, pitch) from gravity's specific force in the body frame."""
    fx, fy, fz = force
    return math.atan2(-fy, -fz), math.atan2(fx, math.hypot(fy, fz))


def gravity_while_moving(
    mean_force: tuple[float, ...],
    span_s: float,
    v0: tuple[float, float],
    v1: tuple[float, float],
) -> tuple[float, float, float]:
    """The mean specific force of a window of driving less the mean acceleration (the GPS
    velocity's change, in the body frame at the mean course): gravity's part."""
    fx, fy, fz = mean_force[:3]
    a_n, a_e = (v1[0] - v0[0]) / span_s, (v1[1] - v0[1]) / span_s
    course = math.atan2(v0[1] + v1[1], v0[0] + v1[0])
    forward = a_n * math.cos(course) + a_e * math.sin(course)
    right = -a_n * math.sin(course) + a_e * math.cos(course)
    return fx - forward, fy - right, fz
