"""Extra IMU error processes on top of the sensor model's own: the truth the filter is not told.

:func:`replay.sim.sensors.simulate_drive` draws each axis's error from its
:class:`~fusion.sensor_model.AxisModel` (bias, turn-on bias, correlated part, white noise)
and then adds, per axis, every :class:`ImuErrorTerm` it is given.  A term sees the axis
name, the sample times, the vehicle's speed at those times and a random generator, and
returns the error to add (SI units: m/s^2 or rad/s).  New "truth" processes (flicker, sums
of Gauss-Markov terms, rate random walk, warm-up drift) are new terms: nothing else
changes.

:class:`EngineVibration`: a running engine shakes the car body at its firing frequency
(a four-cylinder engine fires twice per crankshaft turn: 25-33 Hz at a 750-1000 rpm idle),
with a weaker first order at half of it, and the road adds broadband vibration that grows
with speed.  A consumer IMU samples this without a good anti-alias filter, so the
simulation evaluates the continuous vibration at the sample instants: a 31 Hz idle seen at
20 Hz appears at 9 Hz, an engine order near a multiple of the rate appears as a slowly
wandering offset, exactly as a real IMU aliases it.  Amplitudes from drive0708-part1 (TDK
ICM-45686 on a car roof, engine running): at idle the per-axis st.d. is 7-14 mg in the
accelerometers, 0.6-2.3 deg/s in the roll and pitch gyros and 0.09 deg/s in the yaw gyro,
with 70-85 % of the power at 30-32 Hz; while driving 55-80 mg and 2-7 deg/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
G0 = 9.80665


class ImuErrorTerm(Protocol):
    """One additive error process of the simulated IMU (see the module docstring)."""

    def sample(
        self, axis: str, t_s: FloatArray, speed_mps: FloatArray, rng: np.random.Generator
    ) -> FloatArray:
        """The error of ``axis`` ("accel_x".. "gyro_z") at the times ``t_s`` (s)."""
        ...


@dataclass(frozen=True, slots=True)
class EngineVibration:
    """Engine and road vibration, sampled (aliased) at the IMU's sample instants.

    Amplitudes are per-axis standard deviations: ``idle_*`` with the car standing, the
    engine idling; ``road_*`` added (broadband, in quadrature) at ``road_speed_mps``, in
    proportion to the speed.  The engine speed rises from ``idle_rpm`` with the vehicle's
    speed (``rpm_per_mps``) and wanders by ``rpm_wander`` (1 sigma, slow).
    """

    idle_rpm: float = 900.0
    rpm_per_mps: float = 60.0  # about 1,500 rpm at 10 m/s in a low gear
    rpm_wander: float = 15.0
    cylinders: int = 4
    idle_accel_mg: float = 10.0
    idle_gyro_xy_dps: float = 1.5
    idle_gyro_z_dps: float = 0.09
    road_accel_mg: float = 60.0
    road_gyro_xy_dps: float = 4.0
    road_gyro_z_dps: float = 0.5
    road_speed_mps: float = 10.0
    first_order_share: float = 0.3  # amplitude of the crank's own order against the firing one

    def _sigma(self, axis: str) -> tuple[float, float]:
        """(idle, road) st.d. of ``axis`` in SI units."""
        if axis.startswith("accel"):
            return self.idle_accel_mg * 1e-3 * G0, self.road_accel_mg * 1e-3 * G0
        if axis == "gyro_z":
            return math.radians(self.idle_gyro_z_dps), math.radians(self.road_gyro_z_dps)
        return math.radians(self.idle_gyro_xy_dps), math.radians(self.road_gyro_xy_dps)

    def sample(
        self, axis: str, t_s: FloatArray, speed_mps: FloatArray, rng: np.random.Generator
    ) -> FloatArray:
        n = len(t_s)
        if n == 0:
            return np.zeros(0)
        idle, road = self._sigma(axis)
        # engine speed: idle + speed-dependent part + a slow wander (GM, ~3 s); the phase
        # is its integral, so the frequency changes smoothly
        dt = np.diff(t_s, prepend=t_s[0])
        wander = _slow_noise(t_s, 3.0, self.rpm_wander, rng)
        rpm = self.idle_rpm + self.rpm_per_mps * np.abs(speed_mps) + wander
        crank_hz = rpm / 60.0
        crank_phase = 2.0 * math.pi * np.cumsum(crank_hz * dt) + rng.uniform(0.0, 2.0 * math.pi)
        firing = self.cylinders / 2.0
        first = self.first_order_share
        scale = idle * math.sqrt(2.0 / (1.0 + first * first))  # st.d. of the sum = idle
        tonal = scale * (
            np.sin(firing * crank_phase + rng.uniform(0.0, 2.0 * math.pi))
            + first * np.sin(crank_phase + rng.uniform(0.0, 2.0 * math.pi))
        )
        # amplitude breathes a little (mounts, load)
        tonal *= 1.0 + 0.2 * _slow_noise(t_s, 2.0, 1.0, rng)
        broadband = (
            rng.normal(0.0, 1.0, n)
            * road
            * np.minimum(np.abs(speed_mps) / self.road_speed_mps, 2.0)
        )
        out: FloatArray = tonal + broadband
        return out


def _slow_noise(
    t_s: FloatArray, tau_s: float, sigma: float, rng: np.random.Generator
) -> FloatArray:
    """A stationary first-order Gauss-Markov process on (possibly uneven) times."""
    out = np.empty(len(t_s))
    x = rng.normal(0.0, sigma)
    last = float(t_s[0]) if len(t_s) else 0.0
    w = rng.normal(0.0, 1.0, len(t_s))
    for i, t in enumerate(t_s):
        phi = math.exp(-max(float(t) - last, 0.0) / tau_s)
        x = phi * x + sigma * math.sqrt(1.0 - phi * phi) * w[i]
        out[i] = x
        last = float(t)
    return out
