"""The paper's model written plainly with FilterPy, as a reference for fusion.navigator.

Park & Gao (2008) eq. (11) mechanization and eq. (16)-(17) in the consistent 14-state form
(or 8 states for GM / random constant), one ``KalmanFilter.predict`` per IMU sample with
``Phi = I + F dt`` (eq. 14), ``KalmanFilter.update`` for each GPS position, the error state
fed back and zeroed after each update.  Same discretisation as ours with
``covariance_every_n = 1``; the initial state is handed over from our navigator at the
moment it starts running (initialisation is not part of the comparison).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import NDArray

from drivers.records import GpsFix, ImuSample
from fusion.geodesy import to_ne, wrap
from fusion.navigator import Navigator
from fusion.sensor_model import SensorModel

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class Start:
    """Everything the reference needs from the initialisation."""

    time_ns: int
    x: Matrix  # [n, e, vn, ve, psi, b_hat...]
    P: Matrix
    roll: float
    pitch: float
    yaw_bias: float
    origin: tuple[float, float]
    ar_t0_ns: int
    previous: tuple[float, ...]  # last calibrated sample: fx, fy, fz, wx, wy, wz

    @staticmethod
    def of(nav: Navigator) -> Start:
        assert nav.time_ns is not None and nav.origin is not None and not nav.tilt
        return Start(
            nav.time_ns, nav.state, nav.covariance, nav.roll, nav.pitch, nav.b_gz0, nav.origin,
            nav._ar_t0_ns, nav._prev,
        )  # fmt: skip


class PaperFilter:
    """Eq. (16)-(17) with FilterPy: accel x/y AR(p) (or GM/RC), yaw gyro white (or RC)."""

    def __init__(self, sensor_model: SensorModel, model_set: str, start: Start) -> None:
        self.sm = sensor_model
        ax, ay, gz = (sensor_model.axis(n) for n in ("accel_x", "accel_y", "gyro_z"))
        self.model_set = model_set
        self.p = len(ax.ar_coefficients) if model_set == "paper-ar" else 1
        self.dim = 5 + 2 * self.p + 1
        self.kf = KalmanFilter(dim_x=self.dim, dim_z=2)
        self.kf.x = np.zeros((self.dim, 1))
        self.kf.P = start.P.copy()
        self.x = start.x.copy()
        self.t = start.time_ns
        self.roll, self.pitch, self.yaw_bias = start.roll, start.pitch, start.yaw_bias
        self.origin = start.origin
        self.ar_t0 = start.ar_t0_ns
        self.ticks = 0
        self.prev_f, self.prev_w = start.previous[:3], start.previous[3:]
        self.ax, self.ay, self.gz = ax, ay, gz
        self.vrw2 = 0.5 * (ax.noise_density**2 + ay.noise_density**2)

    def _cal(self, name: str, value: float | None) -> float:
        axis = self.sm.axes.get(name)
        if value is None:
            return 0.0
        return (value - axis.bias) / (1.0 + axis.scale_factor) if axis else value

    def predict(self, imu: ImuSample) -> None:
        assert imu.stamp.time_ns is not None
        dt = (imu.stamp.time_ns - self.t) * 1e-9
        if dt <= 0.0:
            return
        dt = min(dt, 0.5)
        self.t = imu.stamp.time_ns
        p, x = self.p, self.x
        iu, iv, iw = 5, 5 + p, 5 + 2 * p  # first state of each bias block
        f = (
            self._cal("accel_x", imu.accel_x),
            self._cal("accel_y", imu.accel_y),
            self._cal("accel_z", imu.accel_z) if imu.accel_z is not None else -9.80665,
        )
        w = (0.0, 0.0, self._cal("gyro_z", imu.gyro_z))
        # the interval's mean: average of its two end samples
        fx, fy, fz = (0.5 * (a + b) for a, b in zip(f, self.prev_f, strict=True))
        wz = 0.5 * (w[2] + self.prev_w[2])
        self.prev_f, self.prev_w = f, w
        cr, sr, cp, sp = (math.cos(self.roll), math.sin(self.roll),
                          math.cos(self.pitch), math.sin(self.pitch))  # fmt: skip
        au = cp * fx + sp * (sr * fy + cr * fz) - x[iu]
        av = cr * fy - sr * fz - x[iv]
        wr = wz - self.yaw_bias - x[iw]
        psi = x[4] + 0.5 * wr * dt  # mid-interval heading
        c, s = math.cos(psi), math.sin(psi)
        an, ae = c * au - s * av, s * au + c * av
        # eq. (11): velocity Euler, position trapezoidal
        x[0] += (x[2] + 0.5 * an * dt) * dt
        x[1] += (x[3] + 0.5 * ae * dt) * dt
        x[2] += an * dt
        x[3] += ae * dt
        x[4] = wrap(x[4] + wr * dt)
        # eq. (16) in its consistent 14 x 14 form (our sign: bias states are b - b_hat)
        F = np.eye(self.dim)
        F[0, 2] = F[1, 3] = dt
        F[2, 4], F[3, 4] = -ae * dt, an * dt
        F[2, iu], F[2, iv] = -c * dt, s * dt
        F[3, iu], F[3, iv] = -s * dt, -c * dt
        F[4, iw] = -dt
        Q = np.zeros((self.dim, self.dim))
        Q[2, 2] = Q[3, 3] = self.vrw2 * dt
        if self.model_set == "paper-ar":
            assert self.ax.ar_rate_hz is not None  # one AR tick per sample at most (IMU faster)
            now = int((self.t - self.ar_t0) * self.ax.ar_rate_hz // 1_000_000_000)
            tick, self.ticks = now > self.ticks, now
            for i0, axis in ((iu, self.ax), (iv, self.ay)):
                if tick:
                    F[i0, i0 : i0 + p] = [-a for a in axis.ar_coefficients]
                    for k in range(1, p):
                        F[i0 + k, i0 + k - 1], F[i0 + k, i0 + k] = 1.0, 0.0
                    Q[i0, i0] = axis.ar_noise_variance
        elif self.model_set == "paper-gm":
            for i0, axis in ((iu, self.ax), (iv, self.ay)):
                assert axis.gm_beta_per_s is not None and axis.gm_sigma is not None
                phi = math.exp(-axis.gm_beta_per_s * dt)
                F[i0, i0], Q[i0, i0] = phi, axis.gm_sigma**2 * (1.0 - phi * phi)
        if self.model_set == "paper-rc":
            Q[4, 4] = self.gz.noise_density**2 * dt
        else:  # white yaw-rate error: re-drawn every step
            F[iw, iw], Q[iw, iw] = 0.0, self.gz.noise_density**2 / dt
        self.kf.predict(F=F, Q=Q)
        # the bias estimates follow the model's deterministic part
        self.x[5:] = F[5:, 5:] @ self.x[5:]

    def update(self, fix: GpsFix, sigma_floor_m: float) -> None:
        assert fix.lat_rad is not None and fix.lon_rad is not None and fix.stamp.time_ns
        north, east = to_ne(fix.lat_rad, fix.lon_rad, *self.origin)
        lead = (fix.stamp.time_ns - self.t) * 1e-9
        sn = max(fix.sigma_n_m or 5.0, sigma_floor_m)
        se = max(fix.sigma_e_m or 5.0, sigma_floor_m)
        H = np.zeros((2, self.dim))
        H[0, 0] = H[1, 1] = 1.0  # eq. (17)
        z = np.array([[north - self.x[2] * lead], [east - self.x[3] * lead]])
        # the error-state filter sees z - H x_nominal; the nominal is carried outside
        z -= np.array([[self.x[0]], [self.x[1]]])
        self.kf.update(z, R=np.diag([sn * sn, se * se]), H=H)
        self.x += self.kf.x[:, 0]
        self.x[4] = wrap(self.x[4])
        self.kf.x[:] = 0.0


def run(
    records: Iterable[object], sensor_model: SensorModel, model_set: str, start: Start,
    sigma_floor_m: float = 0.05,
) -> list[tuple[int, float, float]]:  # fmt: skip
    """(time_ns, north, east) after every IMU sample."""
    ref = PaperFilter(sensor_model, model_set, start)
    out: list[tuple[int, float, float]] = []
    for record in records:
        if isinstance(record, ImuSample):
            ref.predict(record)
            out.append((ref.t, float(ref.x[0]), float(ref.x[1])))
        elif isinstance(record, GpsFix) and record.lat_rad is not None:
            ref.update(record, sigma_floor_m)
    return out
