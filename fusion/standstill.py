"""Standstill detector from the IMU (and GPS speed when a fresh fix is at hand).

A running engine shakes the IMU, so fixed thresholds on the raw spread do not work: the
spread of the yaw rate and of the specific-force magnitude over a window is compared with
the spread measured during the initial static period (engine on), times a factor.  The
filter's own speed must be low, the mean levelled horizontal force near zero (a car
driving off gently barely shakes more than one idling), and a fresh GPS fix must agree.
Truth is never used.
"""

from __future__ import annotations

import math
from collections import deque

from fusion.config import StandstillConfig


class RunningSpread:
    """Standard deviation of the last ``window_s`` seconds of a signal."""

    def __init__(self, window_s: float) -> None:
        self.window_ns = int(window_s * 1e9)
        self._values: deque[tuple[int, float]] = deque()
        self._sum = 0.0
        self._sum2 = 0.0

    def add(self, time_ns: int, value: float) -> None:
        self._values.append((time_ns, value))
        self._sum += value
        self._sum2 += value * value
        while self._values and self._values[0][0] < time_ns - self.window_ns:
            _, old = self._values.popleft()
            self._sum -= old
            self._sum2 -= old * old

    @property
    def mean(self) -> float:
        return self._sum / len(self._values) if self._values else 0.0

    @property
    def count(self) -> int:
        return len(self._values)

    @property
    def std(self) -> float:
        n = len(self._values)
        if n < 2:
            return math.inf
        mean = self._sum / n
        return math.sqrt(max(self._sum2 / n - mean * mean, 0.0))


class StandstillDetector:
    def __init__(self, config: StandstillConfig) -> None:
        self.config = config
        self.gyro = RunningSpread(config.window_s)
        self.accel = RunningSpread(config.window_s)
        self.forward = RunningSpread(config.window_s)
        self.lateral = RunningSpread(config.window_s)
        self.ref_gyro_std: float | None = None
        self.ref_accel_std: float | None = None
        self._since_ns: int | None = None
        self._gps_speed: float | None = None
        self._gps_time_ns: int | None = None
        self._blocked = False

    def calibrate(self, gyro_std: float, accel_std: float) -> None:
        """Spreads seen at standstill with the engine running (from the static init)."""
        self.ref_gyro_std = max(gyro_std, 1e-5)
        self.ref_accel_std = max(accel_std, 1e-4)

    def gps(self, time_ns: int, speed_mps: float | None) -> None:
        if speed_mps is not None:
            self._gps_speed, self._gps_time_ns = speed_mps, time_ns

    def moving(self) -> None:
        """A zero-velocity update was refused: the vehicle moves, start over."""
        self._since_ns = None
        self._blocked = True

    def add(
        self,
        time_ns: int,
        yaw_rate: float,
        accel_norm: float,
        horizontal: tuple[float, float],
        speed_mps: float,
    ) -> bool:
        """Feed one IMU sample (yaw rate, |f|, levelled horizontal force, filter speed);
        True when standing still for at least ``min_duration_s``."""
        self.gyro.add(time_ns, yaw_rate)
        self.accel.add(time_ns, accel_norm)
        self.forward.add(time_ns, horizontal[0])
        self.lateral.add(time_ns, horizontal[1])
        still = self._still_now(time_ns, speed_mps)
        if not still:
            self._since_ns = None
            self._blocked = False
            return False
        if self._blocked:
            return False
        if self._since_ns is None:
            self._since_ns = time_ns
        return time_ns - self._since_ns >= self.config.min_duration_s * 1e9

    def _still_now(self, time_ns: int, speed_mps: float) -> bool:
        c = self.config
        if self.ref_gyro_std is None or self.ref_accel_std is None or speed_mps > c.max_speed_mps:
            return False
        if (
            self._gps_time_ns is not None
            and self._gps_speed is not None
            and time_ns - self._gps_time_ns <= c.gps_max_age_s * 1e9
            and self._gps_speed > c.max_gps_speed_mps
        ):
            return False
        if math.hypot(self.forward.mean, self.lateral.mean) > c.max_accel_mps2:
            return False  # driving off or braking: the mean horizontal force is not zero
        return (
            self.gyro.std <= c.factor * self.ref_gyro_std
            and self.accel.std <= c.factor * self.ref_accel_std
        )
