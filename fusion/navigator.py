"""The real-time navigator: closed-loop error-state Kalman filter of Park & Gao (2008) 3.3/5.

Nominal state (plain floats, advanced every IMU sample, eq. 11): north, east, v_n, v_e,
heading psi, plus roll/pitch for 3-axis IMUs.  Error state ``dx = truth - estimate``:

    [dn, de, dv_n, dv_e, dpsi, (dpitch, droll, db_gyro_y, db_gyro_x)?, accel-x block,
     accel-y block, yaw-gyro block]

The bias blocks (fusion.blocks) hold ``b - b_hat`` of each sensor's bias.  After every
measurement update the error estimate is fed back into the nominal state and the bias
estimates and reset to zero (closed loop), so only the covariance is propagated: once every
``covariance_every_n`` IMU samples, with the transition ``Phi = I + F T`` (eq. 14) built from
the window's time-averaged F and the blocks' own exact transitions.

Sign convention: the sensor reads ``measured = (1 + sf) * true + bias``; our bias states are
``b - b_hat`` so ``dv_dot = -R(psi) db``.  The paper's states ``d alpha_u, d alpha_v,
d omega_r`` are the negatives (corrections to the measurement): same filter, flipped sign.
"""

from __future__ import annotations

import enum
import logging
import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.stats
from numpy.typing import NDArray

from drivers.records import CompassReading, GpsFix, ImuSample, TimeQuality
from fusion import kalman, measurements, modelsets
from fusion.blocks import AutoRegressive, Block, GaussMarkov, RandomConstant, White
from fusion.config import FilterConfig
from fusion.geodesy import from_ne, to_ne, wrap
from fusion.integrity import Limits, NisWindow, limits_exceeded
from fusion.magnetic import declination_deg_at
from fusion.mounting import rotation_rpy_deg
from fusion.pose import Integrity, Pose, new_pose
from fusion.sensor_model import AxisModel, SensorModel
from fusion.standstill import StandstillDetector
from fusion.startup import StartupAverage, gravity_while_moving, level

Matrix = NDArray[np.float64]
N, E, VN, VE, PSI = range(5)
G = 9.80665
TWO_PI = 2.0 * math.pi
AR_CACHE_SIZE = 64  # windows' distinct AR tick counts kept (see Navigator._ar_window)

log = logging.getLogger(__name__)
GPS_KINDS = ("gps-position", "gps-velocity")

MagneticModel = Callable[[float, float, float, int], float]
"""(lat_deg, lon_deg, alt_m, utc_ns) -> declination_deg, east positive."""


class Phase(enum.Enum):
    STATIC_INIT = "static-init"  # averaging the static period: biases and levelling
    WAIT_HEADING = "wait-heading"  # levelled, waiting for compass or GPS course
    RUNNING = "running"


# the phases as plain module names for the hot path: looking a member up on an Enum class
# (Phase.RUNNING) costs about 0.3 us in Python 3.11, a module global a tenth of that
STATIC_INIT, WAIT_HEADING, RUNNING = Phase.STATIC_INIT, Phase.WAIT_HEADING, Phase.RUNNING


class NisRecord(NamedTuple):
    time_ns: int
    kind: str
    nis: float
    dof: int
    accepted: bool
    inflation: float = 1.0  # > 1: refused by the gate, re-acquired with H P H^T scaled by this


@dataclass(frozen=True)
class Epoch:
    """One covariance epoch, kept for the RTS smoother when ``record=True``."""

    time_ns: int
    phi: Matrix  # transition from the previous epoch
    x_prior: Matrix
    P_prior: Matrix
    x_post: Matrix
    P_post: Matrix


class _Correction:
    """Nominal calibration of one axis: ``true = (measured - bias) / (1 + sf)``."""

    def __init__(self, axis: AxisModel | None) -> None:
        self.bias = axis.bias if axis else 0.0
        self.gain = 1.0 / (1.0 + axis.scale_factor) if axis else 1.0

    def __call__(self, value: float) -> float:
        return (value - self.bias) * self.gain


class Navigator:
    """Step-wise filter: ``predict(imu)``, ``update(gps fix | compass)``, ``pose()``."""

    def __init__(
        self,
        config: FilterConfig,
        sensor_model: SensorModel,
        record: bool = False,
        magnetic_model: MagneticModel | None = None,
    ):
        """``magnetic_model(lat_deg, lon_deg, alt_m, utc_ns) -> declination_deg`` (east
        positive; default the WMM, ``fusion.magnetic``) is asked once, at the first GPS
        fix, when ``declination_deg`` is ``"wmm"`` (or None).  Where it has no answer (a
        date outside its life span), ``declination_error`` says why and the compass goes
        unused: the heading then comes from the GPS course."""
        self.config = config
        self.sensor_model = sensor_model
        self.aids = modelsets.aids(config)
        self.record = record
        self.phase = STATIC_INIT
        axes = sensor_model.axes
        self._corr = {name: _Correction(axes.get(name)) for name in
                      ("accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z")}  # fmt: skip
        self._mount = rotation_rpy_deg(config.mounting_rpy_deg)
        self._magnetic_model = magnetic_model or declination_deg_at
        self._declination: float | None = (
            None
            if config.declination_deg is None or config.declination_deg == "wmm"
            else math.radians(config.declination_deg)
        )
        self.declination_error: str | None = None  # why the magnetic model gave none
        self._offset_ns = round(config.imu_time_offset_s * 1e9)
        self._calibration()
        ax, ay = sensor_model.axis("accel_x"), sensor_model.axis("accel_y")
        gz = sensor_model.axis("gyro_z")
        self.blocks: list[tuple[str, Block]] = [
            ("accel_x", modelsets.accel_block(config.model_set, ax, "accel_x")),
            ("accel_y", modelsets.accel_block(config.model_set, ay, "accel_y")),
            ("gyro_z", modelsets.gyro_block(config.model_set, gz)),
        ]
        # error states of the aiding sensors' time-correlated errors, after the sensor blocks
        # (their positions in the state and in the block estimates: _measurement_error)
        if self.aids.error_states and config.gps_error_sigma_m is not None:
            error = GaussMarkov(config.gps_error_sigma_m, 1.0 / config.gps_error_tau_s)
            self.blocks += [("gps_north", error), ("gps_east", error)]
        if self.aids.error_states and config.compass_error_sigma_deg is not None:
            sigma = math.radians(config.compass_error_sigma_deg)
            self.blocks.append(("compass", GaussMarkov(sigma, 1.0 / config.compass_error_tau_s)))
        self._error_blocks = {name: i for i, (name, _) in enumerate(self.blocks) if i >= 3}
        self._vrw2 = 0.5 * (ax.noise_density**2 + ay.noise_density**2)
        self._vrw2 += config.velocity_noise_floor**2
        self._arw2 = gz.noise_density**2
        self._yaw_white = isinstance(self.blocks[2][1], White)
        self._gx_noise = axes["gyro_x"].noise_density if "gyro_x" in axes else gz.noise_density
        self._gy_noise = axes["gyro_y"].noise_density if "gyro_y" in axes else gz.noise_density
        self._gate_cache: dict[tuple[int, bool], float] = {}
        # covariance window layout (fixed with the state layout, see _index_layout)
        self._phi_index: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._q_index: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._scalar_blocks: list[Block] = []
        self._scalar_at: list[tuple[int, int]] = []
        # (index in blocks, block, its rows in the state, its part of the b_hat vector)
        self._ar_blocks: list[tuple[int, AutoRegressive, slice, slice]] = []
        self._ar_cache: dict[tuple[int, ...], tuple[Matrix, NDArray[np.intp], list[float]]] = {}
        self._rejections: dict[str, int] = {}
        self._last_gps_used: dict[str, int] = {}  # filter time of the last used fix, by kind
        self.reacquisitions: dict[str, int] = {}  # refused by the gate, used with P inflated
        # divergence checks and the reset ladder (fusion.integrity, docs/filter.md)
        self.resets: Counter[str] = Counter()  # state resets by kind
        self.last_reset: str | None = None  # "kind: why" of the latest reset
        self.covariance_repairs = 0  # P found not positive definite and repaired
        # trusted constraints refused: re-acquiring them needed more than the inflation limit
        self.refused_constraints: Counter[str] = Counter()
        self._inflated = 1.0  # constraints' inflations since the last used GPS position
        self._levelled = (0.0, 0.0, 0.0, 0.0)  # roll, pitch, x/y gyro biases of the start
        self._windows = {
            kind: NisWindow(config.nis_window, config.nis_window_probability) for kind in GPS_KINDS
        }
        self._position_window = self._windows["gps-position"]
        self._velocity_window = self._windows["gps-velocity"]
        self._limits = Limits(
            config.max_speed_mps,
            config.max_accel_bias_mps2,
            config.max_gyro_bias_radps,
            math.radians(config.max_tilt_deg),
        )
        self._max_speed2 = config.max_speed_mps**2
        self._reset_times: deque[int] = deque()
        self._last_reset_ns: int | None = None
        self._reinitialising = False  # after a full reset, until the next start
        self._fix_velocity: measurements.Measurement | None = None  # of the fix being applied
        self.nis_log: list[NisRecord] = []
        self.epochs: list[Epoch] = []
        # layout is fixed once the IMU kind (3-axis or yaw-only) is known, at the first sample
        self.tilt: bool | None = None
        self.dim = 0
        self.P: Matrix = np.zeros((0, 0))
        self._xb: Matrix = np.zeros(0)  # bias-block estimates (b_hat), concatenated
        self._block_at: list[int] = []
        self._bias_at: list[int] = []
        # nominal state
        self.time_ns: int | None = None
        self.n = self.e = self.vn = self.ve = self.psi = 0.0
        self.roll = self.pitch = 0.0
        self.b_gx = self.b_gy = 0.0  # x/y gyro biases (3-axis IMUs)
        self.b_gz0 = 0.0  # yaw-gyro bias from the static period (added to the block's)
        self._bax = self._bay = self._bgz = 0.0  # element 0 of each block's b_hat
        self.origin: tuple[float, float] | None = None
        self.last_gps_ns: int | None = None
        self.standstill = False
        self._detector = StandstillDetector(config.standstill)
        self._imu_aids = self.aids.zupt or self.aids.zaru or self.aids.nhc
        self._startup = StartupAverage(config.standstill.window_s)  # before the filter runs
        # covariance window
        self._win = [0.0] * 9  # T, an, ae, c, s, dvn/dth, dve/dth, dvn/dph, dve/dph (x dt)
        self._win_count = 0
        self._flush_every = config.covariance_every_n
        self._imu_gap_s = config.imu_gap_s
        self.imu_gaps = 0  # gaps in the IMU stream coasted through (_coast)
        self.ahead_of_imu = 0  # measurements left out while the IMU stream had stopped
        self.repeated_fixes = 0  # GPS fixes of an epoch already applied, left out
        self._start_sigma_ne = (0.0, 0.0)  # of the fix the start position came from
        self._last_fix_ns: int | None = None
        self._unseen: Matrix | None = None  # the process noise a gap adds to its window
        self._ar_t0_ns = 0
        self._ar_ticks = [0] * len(self.blocks)
        self._last_nhc_ns = 0
        self._last_zupt_ns = 0
        self._yaw_sum = 0.0
        self._yaw_count = 0
        self._yaw_rate = self._an = self._ae = 0.0
        self._quality = TimeQuality.NONE  # of the latest IMU sample's time
        self._mean_dt = 0.01  # running mean IMU interval (s), for averaged measurements
        self._prev: tuple[float, ...] = (0.0, 0.0, -G, 0.0, 0.0, 0.0)
        self._level_trig = (1.0, 0.0, 1.0, 0.0)  # cos/sin of roll, pitch (yaw-only IMUs)

    # ------------------------------------------------------------------ layout
    def _layout(self, three_axis: bool) -> None:
        self.tilt = three_axis and self.aids.tilt
        nav = 5 + (4 if self.tilt else 0)
        self._block_at = []
        at = nav
        for _, block in self.blocks:
            self._block_at.append(at)
            at += block.size
        self.dim = at
        self._xb = np.zeros(at - nav)
        self._bias_at = [block_at - nav for block_at in self._block_at]  # element 0 of each in _xb
        self._index_layout()

    def _initial_covariance(self, tilt_sigma_rad: float = math.radians(0.3)) -> Matrix:
        c = self.config
        P = np.zeros((self.dim, self.dim))
        sn, se = self._start_sigma_ne  # the fix the position came from (_take_position)
        P[N, N] = max(c.initial_position_sigma_m, sn) ** 2
        P[E, E] = max(c.initial_position_sigma_m, se) ** 2
        P[VN, VN] = P[VE, VE] = c.initial_velocity_sigma_mps**2
        P[PSI, PSI] = math.radians(c.initial_heading_sigma_deg) ** 2
        if self.tilt:
            P[5, 5] = P[6, 6] = tilt_sigma_rad**2
            P[7, 7] = P[8, 8] = math.radians(0.05) ** 2
        for at, (_, block) in zip(self._block_at, self.blocks, strict=True):
            P[at : at + block.size, at : at + block.size] = block.initial_covariance()
        for axis, name in ((N, "gps_north"), (E, "gps_east")):
            i = self._error_blocks.get(name)
            if i is not None:
                # the position was taken from a fix, correlated error and all: its error is
                # minus that error (dx = truth - estimate), which no later fix can observe
                at = self._block_at[i]
                P[axis, axis] += P[at, at]
                P[axis, at] = P[at, axis] = -P[at, at]
        return 0.5 * (P + P.T)  # an AR block's stationary covariance is symmetric to round-off

    # ------------------------------------------------------------------ state access
    @property
    def state(self) -> Matrix:
        """Full estimate: [n, e, v_n, v_e, psi, (pitch, roll, b_gy, b_gx)?, b_hat blocks]."""
        nav = [self.n, self.e, self.vn, self.ve, self.psi]
        if self.tilt:
            nav += [self.pitch, self.roll, self.b_gy, self.b_gx]
        return np.concatenate([np.array(nav), self._xb])

    @property
    def covariance(self) -> Matrix:
        """Error covariance at the latest IMU sample (the open window propagated on the fly;
        ``P`` itself is updated once per window)."""
        if self._win_count == 0 or self.phase is not RUNNING:
            return self.P.copy()
        phi, Q, _ = self.transition()
        return kalman.propagate(self.P, phi, Q)

    def state_names(self) -> list[str]:
        names = ["north", "east", "v_n", "v_e", "heading"]
        if self.tilt:
            names += ["pitch", "roll", "b_gyro_y", "b_gyro_x"]
        for name, block in self.blocks:
            names += [f"b_{name}" if i == 0 else f"b_{name}[k-{i}]" for i in range(block.size)]
        return names

    def _set_state(self, x: Matrix) -> None:
        values = x.tolist()
        self.n, self.e, self.vn, self.ve = values[:4]
        self.psi = wrap(values[4])
        if self.tilt:
            self.pitch, self.roll, self.b_gy, self.b_gx = values[5:9]
        self._xb = np.array(x[self._block_at[0] :], dtype=np.float64)
        self._refresh_biases()

    def _refresh_biases(self) -> None:
        xb = self._xb.tolist()
        ax, ay, gz = self._bias_at[:3]  # the sensor blocks (then the error states', if any)
        self._bax, self._bay, self._bgz = xb[ax], xb[ay], xb[gz]

    # ------------------------------------------------------------------ IMU
    def _calibration(self) -> None:
        """Flatten the nominal corrections and the mounting into floats for the hot path."""
        c = self._corr
        names = ("accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z")
        self._cal = tuple(v for name in names for v in (c[name].bias, c[name].gain))
        self._m = tuple(v for row in self._mount for v in row)
        self._identity_mount = self._m == (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

    def _body(self, imu: ImuSample) -> tuple[float, float, float, float, float, float]:
        """Calibrated specific force and rates in the body frame (mounting applied)."""
        bax, kax, bay, kay, baz, kaz, bgx, kgx, bgy, kgy, bgz, kgz = self._cal
        fx = ((imu.accel_x or 0.0) - bax) * kax
        fy = ((imu.accel_y or 0.0) - bay) * kay
        fz = (imu.accel_z - baz) * kaz if imu.accel_z is not None else -G
        wx = ((imu.gyro_x or 0.0) - bgx) * kgx
        wy = ((imu.gyro_y or 0.0) - bgy) * kgy
        wz = ((imu.gyro_z or 0.0) - bgz) * kgz
        if self._identity_mount:
            return fx, fy, fz, wx, wy, wz
        m0, m1, m2, m3, m4, m5, m6, m7, m8 = self._m
        return (
            m0 * fx + m1 * fy + m2 * fz, m3 * fx + m4 * fy + m5 * fz, m6 * fx + m7 * fy + m8 * fz,
            m0 * wx + m1 * wy + m2 * wz, m3 * wx + m4 * wy + m5 * wz, m6 * wx + m7 * wy + m8 * wz,
        )  # fmt: skip

    def predict(self, imu: ImuSample) -> None:
        """Advance by one IMU sample (its ``stamp.time_ns`` plus the configured offset)."""
        stamp = imu.stamp
        if stamp.time_ns is None:
            raise ValueError("ImuSample.stamp.time_ns must be set (stamp records first)")
        t = stamp.time_ns + self._offset_ns
        self._quality = stamp.quality
        if self.tilt is None:
            self._layout(imu.gyro_x is not None and imu.gyro_y is not None)
        sample = self._body(imu)
        if self.phase is not RUNNING:
            self._prev = sample
            if self.phase is STATIC_INIT:
                self._static_sample(t, sample[:3], sample[3:])
            else:
                self.time_ns = t
            return
        assert self.time_ns is not None
        dt = (t - self.time_ns) * 1e-9
        if dt <= 0.0:
            return
        if dt > self._imu_gap_s:
            self._coast(t, dt, sample)
            return
        self.time_ns = t
        prev = self._prev
        self._prev = sample
        self._mechanize(t, dt, sample, prev)

    def _ahead_of_imu(self, lead_s: float) -> bool:
        """A measurement further ahead of the last IMU sample than an IMU gap: the IMU
        stream has stopped, and the state is not at the measurement's time.  It is counted
        and left out: applied from seconds back, it is refused by the gate, and every
        re-acquisition then scales P up, fix after fix, until P overflows."""
        # the IMU's configured time offset moves every measurement by as much against it
        if lead_s <= self._imu_gap_s + abs(self._offset_ns) * 1e-9:
            return False
        self.ahead_of_imu += 1
        return True

    def _coast(self, t: int, dt: float, sample: tuple[float, ...]) -> None:
        """Through a gap in the IMU stream: on at the last velocity and heading (one step
        of the end samples over seconds would turn a turn's rate into a spin, and a tilt
        rate into a tilt), with what the IMU did not see added to P: a constant unknown
        acceleration and turn rate over the gap, as their effect on velocity, position and
        heading.  The GPS fixes after it pull the state back."""
        self.imu_gaps += 1
        self._flush()  # the covariance up to the last sample before the gap
        self.n += self.vn * dt
        self.e += self.ve * dt
        self.time_ns = t
        self._prev = sample
        c = self.config
        accel, turn = c.gap_accel_mps2, c.gap_yaw_rate_radps
        unseen = np.zeros((self.dim, self.dim))
        for pos, vel in ((N, VN), (E, VE)):
            unseen[pos, pos] = (0.5 * accel * dt * dt) ** 2
            unseen[vel, vel] = (accel * dt) ** 2
            unseen[pos, vel] = unseen[vel, pos] = 0.5 * accel * accel * dt**3  # one accel
        unseen[PSI, PSI] = (turn * dt) ** 2
        self._unseen = unseen
        self._win = [dt] + [0.0] * 8  # no measured force or rate: only time couples
        self._win_count = 1
        self._flush()

    def _mechanize(
        self, t: int, dt: float, sample: tuple[float, ...], prev: tuple[float, ...]
    ) -> None:
        """Eq. (11) over one IMU interval with the interval's mean force and rates (the
        average of its two end samples); the rotation uses the mid-interval heading."""
        fx1, fy1, fz1, wx1, wy1, wz1 = sample
        fx0, fy0, fz0, wx0, wy0, wz0 = prev
        fx = 0.5 * (fx1 + fx0)
        fy = 0.5 * (fy1 + fy0)
        fz = 0.5 * (fz1 + fz0)
        self._mean_dt += 0.01 * (dt - self._mean_dt)
        r = 0.5 * (wz1 + wz0) - self.b_gz0 - self._bgz
        win = self._win
        tilt = self.tilt
        # roll/pitch from the static levelling, tracked with the x/y gyros on 3-axis IMUs
        if tilt:
            roll, pitch = self.roll, self.pitch
            cr, sr = math.cos(roll), math.sin(roll)
            cp, sp = math.cos(pitch), math.sin(pitch)
        else:
            cr, sr, cp, sp = self._level_trig
        fu = cp * fx + sp * (sr * fy + cr * fz)
        fv = cr * fy - sr * fz
        if tilt:
            p = 0.5 * (wx1 + wx0) - self.b_gx
            q = 0.5 * (wy1 + wy0) - self.b_gy
            yaw_rate = (q * sr + r * cr) / cp
        else:
            yaw_rate = r
        psi = self.psi
        psi_mid = psi + 0.5 * yaw_rate * dt
        cps, sps = math.cos(psi_mid), math.sin(psi_mid)
        if tilt:
            # partial derivatives of the levelled force w.r.t. pitch and roll
            du_dth = -sp * fx + cp * (sr * fy + cr * fz)
            du_dph = sp * (cr * fy - sr * fz)
            dv_dph = -sr * fy - cr * fz
            win[5] += cps * du_dth * dt
            win[6] += sps * du_dth * dt
            win[7] += (cps * du_dph - sps * dv_dph) * dt
            win[8] += (sps * du_dph + cps * dv_dph) * dt
            self.roll = roll + (p + (q * sr + r * cr) * sp / cp) * dt
            self.pitch = pitch + (q * cr - r * sr) * dt
        fu -= self._bax
        fv -= self._bay
        an = cps * fu - sps * fv
        ae = sps * fu + cps * fv
        vn, ve = self.vn, self.ve
        self.n += (vn + 0.5 * an * dt) * dt
        self.e += (ve + 0.5 * ae * dt) * dt
        self.vn = vn + an * dt
        self.ve = ve + ae * dt
        psi += yaw_rate * dt
        if psi > math.pi:
            psi -= TWO_PI
        elif psi <= -math.pi:
            psi += TWO_PI
        self.psi = psi
        self._yaw_rate, self._an, self._ae = yaw_rate, an, ae
        if not self.vn * self.vn + self.ve * self.ve <= self._max_speed2:  # NaN too
            self._reinitialise("speed", t)
            return
        win[0] += dt
        win[1] += an * dt
        win[2] += ae * dt
        win[3] += cps * dt
        win[4] += sps * dt
        self._win_count += 1
        if self._win_count >= self._flush_every:
            self._flush()
        if self._imu_aids:
            self._aids_after_sample(t, (fx, fy, fz), (fu, fv), r)

    # ------------------------------------------------------------------ covariance
    def transition(self) -> tuple[Matrix, Matrix, list[int]]:
        """Phi and Q of the current window (eq. 14 with the window's averaged F)."""
        phi, q_index, q_values, ticks = self._window()
        Q = np.zeros((self.dim, self.dim))
        Q.reshape(-1)[q_index] = q_values
        return phi, Q, list(ticks)

    def _window(self) -> tuple[Matrix, NDArray[np.intp], list[float], tuple[int, ...]]:
        """Phi of the window, Q's nonzero entries (flat indices and values: Q is kept sparse
        for speed) and the AR ticks of each AR block."""
        T, san, sae, sc, ss = self._win[:5]
        # A white yaw-rate error is not coupled through the state: as eq. (16)'s -dt it would
        # be drawn a window late with the previous window's 1/T, which overstates the heading
        # noise whenever windows differ in length (every update closes one); its effect,
        # ARW^2 T, goes into the heading's own Q as for the other yaw models.
        values = [T, T, -sae, san, -sc, ss, -ss, -sc, 0.0 if self._yaw_white else -T]
        q_values = [self._vrw2 * T, self._vrw2 * T, self._arw2 * T]
        if self.tilt:
            values += [*self._win[5:9], -T, -T]
            walk2 = self.config.tilt_gyro_bias_walk**2 * T
            q_values += [self._gy_noise**2 * T, self._gx_noise**2 * T, walk2, walk2]
        # scalar bias blocks: their exact transition over T, written with the others
        exp = math.exp
        for block in self._scalar_blocks:
            if isinstance(block, GaussMarkov):
                f = exp(-block.beta_per_s * T)
                values.append(f)
                q_values.append(block.sigma**2 * (1.0 - f * f))
            elif isinstance(block, White):
                values.append(0.0)
                q_values.append(block.density**2 / max(T, 1e-6))
            elif isinstance(block, RandomConstant):
                values.append(1.0)
                q_values.append(block.random_walk**2 * T)
        assert self.time_ns is not None
        t0, t, done = self._ar_t0_ns, self.time_ns, self._ar_ticks
        ticks = tuple([ar.ticks(t0, t) - done[i] for i, ar, _, _ in self._ar_blocks])
        ar_phi, q_index, ar_noise = self._ar_window(ticks)
        phi = ar_phi.copy()
        phi.reshape(-1)[self._phi_index] = values  # a fresh C-ordered copy: reshape is a view
        return phi, q_index, q_values + ar_noise, ticks

    def _ar_window(self, ticks: tuple[int, ...]) -> tuple[Matrix, NDArray[np.intp], list[float]]:
        """What depends only on the AR ticks of a window (a few distinct values in a drive,
        so cached): the identity with the ticked AR blocks' transitions in place, the flat
        indices of Q's entries (the window's sparse ones, then the ticked AR blocks') and the
        AR blocks' noise values in that order."""
        cached = self._ar_cache.get(ticks)
        if cached is not None:
            return cached
        phi = np.eye(self.dim)
        index = [self._q_index]
        noise: list[float] = []
        for (_, ar, rows, _), steps in zip(self._ar_blocks, ticks, strict=True):
            if steps:  # AR: identity unless the AR clock ticked
                pb, qb = ar.transition(0.0, steps)  # discrete: dt is not used
                phi[rows, rows] = pb
                cells = range(rows.start, rows.stop)
                index.append(np.array([i * self.dim + j for i in cells for j in cells]))
                noise += qb.ravel().tolist()
        if len(self._ar_cache) >= AR_CACHE_SIZE:  # gaps in the IMU stream: odd tick counts
            self._ar_cache.clear()
        cached = self._ar_cache[ticks] = (phi, np.concatenate(index), noise)
        return cached

    def _index_layout(self) -> None:
        """Flat indices of the entries of Phi and Q that change from window to window."""
        d = self.dim
        ax, ay, gz = self._block_at[:3]  # the error states' blocks couple to nothing
        pairs = [(N, VN), (E, VE), (VN, PSI), (VE, PSI), (VN, ax), (VN, ay), (VE, ax), (VE, ay)]
        pairs.append((PSI, gz))
        q_pairs = [(VN, VN), (VE, VE), (PSI, PSI)]
        if self.tilt:
            pairs += [(VN, 5), (VE, 5), (VN, 6), (VE, 6), (5, 7), (6, 8)]
            q_pairs += [(5, 5), (6, 6), (7, 7), (8, 8)]
        base = self._block_at[0]
        self._scalar_blocks, self._scalar_at, self._ar_blocks = [], [], []
        for i, (at, (_, block)) in enumerate(zip(self._block_at, self.blocks, strict=True)):
            if isinstance(block, AutoRegressive):
                rows = slice(at, at + block.size)
                self._ar_blocks.append((i, block, rows, slice(at - base, at - base + block.size)))
            else:
                self._scalar_blocks.append(block)
                self._scalar_at.append((at, at - base))
                pairs.append((at, at))
                q_pairs.append((at, at))
        self._phi_index = np.array([i * d + j for i, j in pairs])
        self._q_index = np.array([i * d + j for i, j in q_pairs])
        self._ar_cache = {}

    def _flush(self) -> None:
        """Propagate P over the accumulated window and the bias estimates with it."""
        if self._win_count == 0:
            return
        phi, q_index, q_values, ticks = self._window()
        P = phi @ self.P @ phi.T
        P.reshape(-1)[q_index] += q_values  # a new C-ordered array: reshape is a view
        if self._unseen is not None:  # an IMU gap's unmeasured motion (_coast)
            P += self._unseen
            self._unseen = None
        self.P = self._checked(0.5 * (P + P.T))
        xb = self._xb
        for (i, _, rows, part), steps in zip(self._ar_blocks, ticks, strict=True):
            if steps:
                self._ar_ticks[i] += steps
                xb[part] = phi[rows, rows] @ xb[part]
        for at, k in self._scalar_at:  # GM decays, white resets, RC holds
            xb[k] *= phi[at, at]
        self._refresh_biases()
        self._win = [0.0] * 9
        self._win_count = 0
        if self.record:
            assert self.time_ns is not None
            x = self.state
            self.epochs.append(Epoch(self.time_ns, phi, x, self.P.copy(), x, self.P.copy()))

    # ------------------------------------------------------------------ measurements
    def _gate(self, dof: int, gps: bool) -> float:
        key = (dof, gps)
        if key not in self._gate_cache:
            c = self.config
            p = c.gps_gate_probability if gps else c.gate_probability
            self._gate_cache[key] = float(scipy.stats.chi2.ppf(p, dof))
        return self._gate_cache[key]

    def _apply(self, kind: str, z: Matrix, H: Matrix, R: Matrix, gate: bool = True) -> bool:
        self._flush()
        S = kalman.innovation(self.P, H, R)
        value = kalman.nis(z, S)
        gps = kind.startswith("gps")
        limit = self._gate(len(z), gps)
        ok = not (gate and self.config.gating and value > limit)
        inflation = 1.0
        scale = 1.0
        window = self._windows.get(kind)
        if window is not None:
            window.add(value, len(z))
        if not ok and self._reacquire(kind, gps):
            # the prediction is wrong, not the measurement: scale P until the innovation
            # passes the gate (a fading-memory step), then use the measurement; a GPS aid
            # needing more than reset_inflation_limit resets what it measures instead
            inflation = kalman.inflation(self.P, z, H, R, limit)
            if gps and inflation > self.config.reset_inflation_limit:
                assert self.time_ns is not None
                self.nis_log.append(NisRecord(self.time_ns, kind, value, len(z), True, inflation))
                self._rejections[kind] = 0
                self._last_gps_used[kind] = self.time_ns
                self._reset_to(kind, z, R, f"inflation {inflation:.3g}")
                return True
            if not gps and self._inflated * inflation > self.config.reset_inflation_limit:
                # constraints this far off say the state is wrong, but scaling P up by
                # them, NHC after NHC 10 times a second, compounds into a covariance of
                # 1e9 m over a coast (and a state that follows it): at most by the limit
                # between two used GPS positions
                assert self.time_ns is not None
                self.nis_log.append(NisRecord(self.time_ns, kind, value, len(z), False))
                self.refused_constraints[kind] += 1
                return False
            scale = inflation
            self.P = self.P * inflation
            if not gps:
                self._inflated *= inflation
            S = kalman.innovation(self.P, H, R)
            ok = True
            self.reacquisitions[kind] = self.reacquisitions.get(kind, 0) + 1
        if gps:
            self._rejections[kind] = 0 if ok else self._rejections.get(kind, 0) + 1
        assert self.time_ns is not None
        self.nis_log.append(NisRecord(self.time_ns, kind, value, len(z), ok, inflation))
        if not ok:
            return False
        if gps:
            self._last_gps_used[kind] = self.time_ns
            if kind == "gps-position":
                self._inflated = 1.0
        dx, P = kalman.update(self.P, z, H, R, S)
        self.P = self._checked(P)
        if self.phase is not RUNNING:  # re-initialised: P was beyond repair
            return False
        self._set_state(self.state + dx)
        velocity, tilt = (self.vn, self.ve), (self.roll, self.pitch)
        beyond = limits_exceeded(self._limits, velocity, tilt, (self._bax, self._bay), self._bgz)
        if beyond is not None:
            self._limit_reset(beyond)
        if self.record and self.epochs:
            last = self.epochs[-1]
            if last.time_ns == self.time_ns:
                # a re-acquisition scaled the prior: the smoother sees the scaled one
                prior = last.P_prior * scale
                self.epochs[-1] = Epoch(
                    last.time_ns, last.phi, last.x_prior, prior, self.state, self.P.copy()
                )
        return True

    def _reacquire(self, kind: str, gps: bool) -> bool:
        """Whether a measurement refused by the gate is taken anyway (see FilterConfig)."""
        c = self.config
        if kind in c.trusted_constraints:
            return True
        if not gps:
            return False
        # consecutive refusals of GPS mean the filter, not the GPS, is wrong
        if self._rejections.get(kind, 0) >= c.gate_max_rejections:
            return True
        assert self.time_ns is not None
        last = self._last_gps_used.get(kind)
        return last is not None and self.time_ns - last >= c.gps_reacquire_after_s * 1e9

    def update(self, record: GpsFix | CompassReading) -> bool:
        """Apply a measurement; True when at least one part was used."""
        if record.stamp.time_ns is None:
            raise ValueError("record.stamp.time_ns must be set")
        if isinstance(record, CompassReading):
            return self._compass(record)
        return self._gps(record)

    def _gps(self, fix: GpsFix) -> bool:
        if fix.lat_rad is None or fix.lon_rad is None or fix.fix_mode < 2:
            return False
        assert fix.stamp.time_ns is not None
        if self.origin is None:
            self.origin = (fix.lat_rad, fix.lon_rad)
        if self._declination is None and self.declination_error is None:
            self._ask_magnetic_model(fix)
        north, east = to_ne(fix.lat_rad, fix.lon_rad, *self.origin)
        self._detector.gps(fix.stamp.time_ns, fix.speed_mps)
        if self.phase is STATIC_INIT:
            self._take_position(fix, north, east)
            if self._moving_start(fix):
                return self._try_gps_heading(fix, north, east)
            if self._startup.moving_from is None and (
                (fix.speed_mps or 0.0) > 2.0 * self.config.standstill.max_gps_speed_mps
            ):
                self._startup.restart()  # moving: the average would not be a levelling
            return True
        if self.phase is WAIT_HEADING:
            return self._try_gps_heading(fix, north, east)
        c = self.config
        used = False
        assert self.time_ns is not None
        lead = (fix.stamp.time_ns - self.time_ns) * 1e-9  # fix time relative to the filter
        if self._ahead_of_imu(lead):
            return False
        if fix.stamp.time_ns == self._last_fix_ns:  # the same epoch again (NMEA and SiRF)
            self.repeated_fixes += 1
            return False
        self._last_fix_ns = fix.stamp.time_ns
        velocity = self._velocity_measurement(fix, lead)
        self._fix_velocity = velocity  # a position reset takes the velocity too (_reset_to)
        if self.aids.gps_position:
            predicted = (self.n + self.vn * lead, self.e + self.ve * lead)
            z, H, R = measurements.gps_position(
                self.dim, predicted, (north, east), self._fix_sigma_ne(fix)
            )
            # the fix = truth + its correlated error (if modelled) + white noise
            self._measurement_error(z, H, ("gps_north", "gps_east"))
            if self._apply("gps-position", z, H, R):
                used = True
                self.last_gps_ns = fix.stamp.time_ns
        self._fix_velocity = None
        if self.aids.gps_velocity and velocity is not None and self.phase is RUNNING:
            speed = math.hypot(fix.vel_n or 0.0, fix.vel_e or 0.0)
            velocity = self._velocity_measurement(fix, lead)  # after the position's update
            if velocity is not None and speed >= c.gps_velocity_min_speed_mps:
                used |= self._apply("gps-velocity", *velocity)
        return used

    def _velocity_measurement(self, fix: GpsFix, lead: float) -> measurements.Measurement | None:
        """The fix's velocity as a measurement at the filter's time; None without one."""
        if fix.vel_n is None or fix.vel_e is None:
            return None
        if not (math.isfinite(fix.vel_n) and math.isfinite(fix.vel_e)):
            return None
        c = self.config
        sv = c.gps_velocity_sigma_mps
        s = sv if sv is not None else (fix.sigma_vel_mps or 0.2)
        s = max(s if math.isfinite(s) else 0.2, c.gps_velocity_sigma_floor_mps)
        back = lead - c.gps_velocity_latency_s  # the velocity's own time vs the filter
        predicted = (self.vn + self._an * back, self.ve + self._ae * back)
        return measurements.gps_velocity(self.dim, predicted, (fix.vel_n, fix.vel_e), s)

    def _ask_magnetic_model(self, fix: GpsFix) -> None:
        """The declination at the first fix, asked once: a refusal (a ValueError, such as
        fusion.magnetic.MagneticModelError) is kept, not raised at every later fix."""
        assert fix.lat_rad is not None and fix.lon_rad is not None
        assert fix.stamp.time_ns is not None
        lat, lon = math.degrees(fix.lat_rad), math.degrees(fix.lon_rad)
        try:
            degrees = self._magnetic_model(lat, lon, fix.alt_m or 0.0, fix.stamp.time_ns)
        except ValueError as e:
            self.declination_error = str(e) or type(e).__name__
            return
        self._declination = math.radians(degrees)

    @property
    def declination_deg(self) -> float | None:
        """The declination in use (east positive); None while not known."""
        return None if self._declination is None else math.degrees(self._declination)

    def _compass(self, reading: CompassReading) -> bool:
        if reading.heading_rad is None:
            return False
        if self.phase is STATIC_INIT:  # magnetic: the declination may come later
            self._startup.add_compass(reading.heading_rad)
            return True
        if self._declination is None:
            return False  # waiting for the first GPS fix (magnetic model)
        if self.phase is WAIT_HEADING:
            if self.config.heading_init == "gps-course":
                return False
            self.psi = wrap(reading.heading_rad + self._declination)
            assert reading.stamp.time_ns is not None
            self._start(reading.stamp.time_ns)
            return True
        assert reading.stamp.time_ns is not None and self.time_ns is not None
        if self._ahead_of_imu((reading.stamp.time_ns - self.time_ns) * 1e-9):
            return False
        if not self.aids.compass:
            return False
        heading = wrap(reading.heading_rad + self._declination)
        assert reading.stamp.time_ns is not None and self.time_ns is not None
        lead = (reading.stamp.time_ns - self.time_ns) * 1e-9  # reading time vs filter time
        sigma = math.radians(self.config.compass_sigma_deg)
        predicted = self.psi + self._yaw_rate * lead
        z, H, R = measurements.compass(self.dim, predicted, heading, sigma)
        self._measurement_error(z, H, ("compass",))
        return self._apply("compass", z, H, R)

    def _measurement_error(self, z: Matrix, H: Matrix, names: tuple[str, ...]) -> None:
        """Rows of z and H for a measurement whose error has states (``names``, one per
        row): its estimate comes off the innovation and the state enters H."""
        for row, name in enumerate(names):
            i = self._error_blocks.get(name)
            if i is not None:
                z[row] -= self._xb[self._bias_at[i]]
                H[row, self._block_at[i]] = 1.0

    def _aids_after_sample(
        self, t: int, fb: tuple[float, ...], horizontal: tuple[float, float], yaw_rate: float
    ) -> None:
        c = self.config
        speed = math.hypot(self.vn, self.ve)
        norm = math.sqrt(fb[0] ** 2 + fb[1] ** 2 + fb[2] ** 2)
        self.standstill = self._detector.add(t, yaw_rate, norm, horizontal, speed)
        if self.standstill:
            self._yaw_sum += yaw_rate
            self._yaw_count += 1
            if (
                self.aids.zupt or self.aids.zaru
            ) and t - self._last_zupt_ns >= c.zupt_interval_s * 1e9:
                self._last_zupt_ns = t
                self._zero_updates()
            return
        self._yaw_sum, self._yaw_count = 0.0, 0
        if self.aids.nhc and t - self._last_nhc_ns >= c.nhc_interval_s * 1e9:
            self._last_nhc_ns = t
            m = measurements.nhc(self.dim, self.vn, self.ve, self.psi, c.nhc_sigma_mps)
            self._apply("nhc", *m)

    def _zero_updates(self) -> None:
        c = self.config
        if self.aids.zupt:
            m = measurements.zupt(self.dim, self.vn, self.ve, c.zupt_sigma_mps)
            if not self._apply("zupt", *m):
                self._detector.moving()
                self.standstill = False
                return
        if self.aids.zaru and not self._yaw_white and self._yaw_count:
            mean_rate = self._yaw_sum / self._yaw_count
            # the mean of the window still carries the gyro's white noise
            span = max(self._yaw_count * self._mean_dt, 1e-3)
            r = c.zaru_sigma_radps**2 + self._arw2 / span
            self._apply("zaru", *measurements.zaru(self.dim, self._block_at[2], mean_rate, r))
            self._yaw_sum, self._yaw_count = 0.0, 0

    # ------------------------------------------------------------------ initialisation
    def _static_sample(self, t: int, fb: tuple[float, ...], wb: tuple[float, ...]) -> None:
        average = self._startup
        average.add(t, fb, wb)
        self.time_ns = t
        assert average.start_ns is not None
        # a window of driving (see _moving_start) is not a static period, however long
        if average.moving_from is None and t - average.start_ns >= self.config.init_static_s * 1e9:
            self._finish_static(t)

    def _moving_start(self, fix: GpsFix) -> bool:
        """A start while driving: True once ``init_in_motion_s`` of driving has been averaged.

        The window opens at a fix faster than ``heading_init_speed_mps`` (the IMU sums start
        again there) and closes at the first such fix ``init_in_motion_s`` later; a slower fix
        in between, or one without velocity, abandons it."""
        c = self.config
        if not c.init_in_motion or self.time_ns is None:
            return False
        assert fix.stamp.time_ns is not None
        moving = (
            fix.vel_n is not None
            and fix.vel_e is not None
            and math.hypot(fix.vel_n, fix.vel_e) >= c.heading_init_speed_mps
        )
        average = self._startup
        if not moving:
            if average.moving_from is not None:
                average.restart()
            return False
        assert fix.vel_n is not None and fix.vel_e is not None
        if average.moving_from is None:
            average.restart()
            average.moving_from = (fix.stamp.time_ns, fix.vel_n, fix.vel_e)
            return False
        t0, vn0, ve0 = average.moving_from
        span_s = (fix.stamp.time_ns - t0) * 1e-9
        if span_s < c.init_in_motion_s or average.count == 0:
            return False
        self._finish_moving(span_s, (vn0, ve0), (fix.vel_n, fix.vel_e))
        return True

    def _finish_moving(
        self, span_s: float, v0: tuple[float, float], v1: tuple[float, float]
    ) -> None:
        """Level from a window of driving: the mean specific force less the mean
        acceleration (the GPS velocity's change, in the body frame at the mean course) is
        gravity.  The gyro biases stay at the sensor model's (0 after its nominal
        calibration): the mean rate less the GPS course's rate was tried and is worse, a few
        degrees of course noise over the window outweigh a MEMS gyro's turn-on bias."""
        gravity = gravity_while_moving(self._startup.means(), span_s, v0, v1)
        self._level(gravity, (0.0, 0.0, 0.0))
        tilt_sigma = math.radians(self.config.init_in_motion_tilt_sigma_deg)
        self.P = self._initial_covariance(tilt_sigma)
        self._calibrate_detector_from_model(self._startup.count / span_s)
        self._ar_t0_ns = self.time_ns if self.time_ns is not None else 0
        self.phase = WAIT_HEADING

    def _calibrate_detector_from_model(self, rate_hz: float) -> None:
        """The standstill detector's reference spreads when no standstill was seen to
        measure them: the sensor model's white noise, per sample sigma = density *
        sqrt(rate).  Without them ZUPT and ZARU would stay off for the whole drive."""
        axes = self.sensor_model.axes
        root = math.sqrt(rate_hz)
        gyro = axes["gyro_z"].noise_density * root if "gyro_z" in axes else 0.0
        # |f| at standstill varies with the vertical axis; without one it is constant
        accel = axes["accel_z"].noise_density * root if "accel_z" in axes else 0.0
        self._detector.calibrate(gyro, accel)

    def _level(self, force: tuple[float, float, float], rates: tuple[float, float, float]) -> None:
        """Roll and pitch from gravity's specific force; the rates' means as the gyro biases."""
        wx, wy, wz = rates
        self.roll, self.pitch = level(force)
        self.b_gz0 = wz  # turn-on yaw-rate bias (includes the earth rate component)
        r, p = self.roll, self.pitch
        self._level_trig = (math.cos(r), math.sin(r), math.cos(p), math.sin(p))
        if self.tilt:
            self.b_gx, self.b_gy = wx, wy
        self._levelled = (self.roll, self.pitch, self.b_gx, self.b_gy)  # for a full reset

    def _finish_static(self, t: int) -> None:
        average = self._startup
        fx, fy, fz, wx, wy, wz = average.means()
        self._level((fx, fy, fz), (wx, wy, wz))
        spreads = average.spreads()
        if spreads is not None:
            self._detector.calibrate(*spreads)
        else:  # too short or too sparse to measure a spread: the model's white noise
            span_s = max((t - (average.start_ns or t)) * 1e-9, 1e-3)
            self._calibrate_detector_from_model(average.count / span_s)
        self.P = self._initial_covariance()
        self._ar_t0_ns = t
        self.time_ns = t
        self.phase = WAIT_HEADING
        heading = self.config.heading_init
        compass = average.compass_sum
        if heading != "gps-course" and any(compass) and self._declination is not None:
            magnetic = math.atan2(compass[1], compass[0])
            self.psi = wrap(magnetic + self._declination)
            self._start(t)

    def _fix_sigma_ne(self, fix: GpsFix) -> tuple[float, float]:
        """The north and east 1-sigma a fix's position is taken with."""
        c = self.config
        sigma = c.gps_position_sigma_m
        sn = sigma if sigma is not None else (fix.sigma_n_m or 5.0)
        se = sigma if sigma is not None else (fix.sigma_e_m or 5.0)
        return max(sn, c.gps_position_sigma_floor_m), max(se, c.gps_position_sigma_floor_m)

    def _take_position(self, fix: GpsFix, north: float, east: float) -> None:
        """The position of the filter's start is that fix's: so is its uncertainty (1 m
        whatever the fix was made the first poses look 3-4 sigma off)."""
        self.n, self.e = north, east
        self._start_sigma_ne = self._fix_sigma_ne(fix)
        if self.P.size:
            floor = self.config.initial_position_sigma_m
            self.P[N, N] = max(floor, self._start_sigma_ne[0]) ** 2
            self.P[E, E] = max(floor, self._start_sigma_ne[1]) ** 2

    def _try_gps_heading(self, fix: GpsFix, north: float, east: float) -> bool:
        if self.config.heading_init == "compass" and self.declination_error is None:
            self._take_position(fix, north, east)
            return True
        if fix.vel_n is None or fix.vel_e is None:
            self._take_position(fix, north, east)
            return True
        speed = math.hypot(fix.vel_n, fix.vel_e)
        self._take_position(fix, north, east)
        self.vn, self.ve = fix.vel_n, fix.vel_e
        if speed < self.config.heading_init_speed_mps:
            return True
        self.psi = math.atan2(fix.vel_e, fix.vel_n)
        sigma_v = (
            fix.sigma_vel_mps if fix.sigma_vel_mps and math.isfinite(fix.sigma_vel_mps) else 0.2
        )
        self.P[PSI, PSI] = max((sigma_v / speed) ** 2, math.radians(1.0) ** 2)
        assert fix.stamp.time_ns is not None
        self._start(fix.stamp.time_ns)
        return True

    def _start(self, t: int) -> None:
        self.phase = RUNNING
        self._reinitialising = False
        if self.time_ns is None or t > self.time_ns:
            self.time_ns = t

    # ------------------------------------------------------------------ resets
    def _checked(self, P: Matrix) -> Matrix:
        """``P`` if positive definite, else its nearest positive definite (counted); a
        non-finite one cannot be repaired: the filter re-initialises."""
        if kalman.is_positive_definite(P):
            return P
        if not np.isfinite(P).all():
            self.P = P
            self._reinitialise("covariance not finite")
            return self.P
        self.covariance_repairs += 1
        return kalman.nearest_positive_definite(P)

    def _counted_reset(self, kind: str, why: str) -> None:
        assert self.time_ns is not None
        self.resets[kind] += 1
        self.last_reset = f"{kind}: {why}"
        self._last_reset_ns = self.time_ns
        log.warning("filter reset (%s): %s", kind, why)

    def _isolate(self, rows: tuple[int, ...], variances: tuple[float, ...]) -> None:
        """P with ``rows`` made independent of the rest, with these variances."""
        P = self.P.copy()
        for i, var in zip(rows, variances, strict=True):
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = var
        self.P = P

    def _reset_to(self, kind: str, z: Matrix, R: Matrix, why: str) -> None:
        """Rung 1 and 2 of the ladder: the position or the velocity (and then the heading,
        from the GPS course) set to the measurement's, their covariance to its."""
        self._flush()
        x = self.state
        if kind == "gps-position":
            x[N] += z[0]
            x[E] += z[1]
            self._set_state(x)
            self._isolate((N, E), (R[0, 0], R[1, 1]))
            for axis, name in ((N, "gps_north"), (E, "gps_east")):
                i = self._error_blocks.get(name)
                if i is not None:  # the fix carries its correlated error (_initial_covariance)
                    at = self._block_at[i]
                    self.P[axis, axis] += self.P[at, at]
                    self.P[axis, at] = self.P[at, axis] = -self.P[at, at]
            self._counted_reset("position", why)
            velocity = self._fix_velocity  # PX4's order: the velocity with the position
            if velocity is not None:
                self._reset_velocity(velocity.z, velocity.R, "with the position")
        else:
            self._reset_velocity(z, R, why)
        # the NIS windows stay: the evidence that P understated the error is still evidence
        # (the stated sigmas stay inflated, the integrity degraded, until fixes agree again)
        self._rejections[kind] = 0
        self._storm_check()

    def _reset_velocity(self, z: Matrix, R: Matrix, why: str) -> None:
        x = self.state
        x[VN] += z[0]
        x[VE] += z[1]
        self._set_state(x)
        self._isolate((VN, VE), (R[0, 0], R[1, 1]))
        self._counted_reset("velocity", why)
        self._heading_from_course(math.sqrt(R[0, 0]))

    def _heading_from_course(self, sigma_v: float) -> None:
        """Rung 2: the heading to the GPS course (the reset velocity's direction) when fast
        enough to have one and far from it; not when the filter has the car reversing."""
        speed = math.hypot(self.vn, self.ve)
        if speed < self.config.heading_init_speed_mps:
            return
        course = math.atan2(self.ve, self.vn)
        off = abs(wrap(course - self.psi))
        sigma = max(sigma_v / speed, math.radians(2.0))
        if off < max(3.0 * math.sqrt(max(self.P[PSI, PSI], 0.0)), math.radians(10.0)):
            return
        if off > math.radians(150.0):  # backwards: reversing, not a wrong heading
            return
        self.psi = course
        self._isolate((PSI,), (sigma * sigma,))
        self._counted_reset("heading", f"{math.degrees(off):.0f} deg off the GPS course")

    def _limit_reset(self, beyond: str) -> None:
        """A bias estimate beyond any MEMS part's: the bias blocks back to their start; a
        speed or tilt beyond a land vehicle's: the full re-initialisation."""
        if beyond in ("speed", "tilt"):
            assert self.time_ns is not None
            self._reinitialise(beyond, self.time_ns)
            return
        self._xb[:] = 0.0
        self._refresh_biases()
        nav = self._block_at[0]
        P = self.P.copy()
        P[nav:, :] = 0.0
        P[:, nav:] = 0.0
        for at, (_, block) in zip(self._block_at, self.blocks, strict=True):
            P[at : at + block.size, at : at + block.size] = block.initial_covariance()
        self.P = P
        self._counted_reset("bias", f"{beyond} beyond its limit")
        self._storm_check()

    def _storm_check(self) -> None:
        """Rung 3: resets crowding into full_reset_window_s mean the state is lost."""
        assert self.time_ns is not None
        c = self.config
        times = self._reset_times
        if self.last_reset is not None and not self.last_reset.startswith("position"):
            times.append(self.time_ns)  # (a position reset alone is following the GPS)
        while times and times[0] < self.time_ns - c.full_reset_window_s * 1e9:
            times.popleft()
        if len(times) >= c.full_reset_after:
            self._reinitialise(f"{len(times)} resets in {c.full_reset_window_s:g} s", self.time_ns)

    def _reinitialise(self, why: str, t: int | None = None) -> None:
        """Rung 3: back to waiting for a heading, as after the static start: the biases and
        P at their start values, the position and velocity from the next GPS fix, the
        heading from its course (or the compass).  Poses meanwhile are ``invalid``."""
        if t is not None:
            self.time_ns = t
        finite = all(math.isfinite(v) for v in (self.n, self.e, self.psi))
        if not finite:
            self.n = self.e = self.psi = 0.0
        self.vn = self.ve = 0.0
        # the tilt as levelled at the start: the tracked one may be what ran away
        self.roll, self.pitch, self.b_gx, self.b_gy = self._levelled
        self._xb[:] = 0.0
        self._refresh_biases()
        self._win = [0.0] * 9
        self._win_count = 0
        self._unseen = None
        self.P = self._initial_covariance()
        self.P[PSI, PSI] = math.pi**2
        self._ar_t0_ns = self.time_ns or 0
        self._ar_ticks = [0] * len(self.blocks)
        for window in self._windows.values():
            window.clear()
        self._rejections.clear()
        self._last_gps_used.clear()
        self._reset_times.clear()
        self.phase = WAIT_HEADING
        self._reinitialising = True
        self._counted_reset("full", why)

    @property
    def integrity(self) -> Integrity:
        """Of the current state (see fusion.pose.Integrity)."""
        if self.phase is not RUNNING or self.time_ns is None:
            return Integrity.INVALID
        c = self.config
        t = self.time_ns
        if self._last_reset_ns is not None and t - self._last_reset_ns < c.reset_hold_s * 1e9:
            return Integrity.RESET
        if self._position_window.inconsistent or self._velocity_window.inconsistent:
            return Integrity.DEGRADED
        if self.last_gps_ns is None or t - self.last_gps_ns > c.coasting_after_s * 1e9:
            return Integrity.COASTING
        return Integrity.OK

    # ------------------------------------------------------------------ output
    def pose(self) -> Pose | None:
        """The latest state; None before the start.  After a full reset, until the filter
        runs again, the last fix's position with integrity ``invalid``.  The position and
        velocity sigmas are the covariance's times the square root of their GPS aid's
        recent NIS per degree of freedom where that is above 1 (the errors the fixes show)."""
        running = self.phase is RUNNING or self._reinitialising
        if not running or self.origin is None or self.time_ns is None:
            return None
        P = self.P
        var_n, var_e, var_vn, var_ve, var_psi = P[N, N], P[E, E], P[VN, VN], P[VE, VE], P[PSI, PSI]
        # written so that NaN fails: every variance positive, their sum and the state finite
        if not (
            var_n > 0.0 and var_e > 0.0 and var_vn > 0.0 and var_ve > 0.0 and var_psi > 0.0
            and var_n + var_e + var_vn + var_ve + var_psi < math.inf
            and math.isfinite(self.n + self.e + self.vn + self.ve + self.psi)
        ):  # fmt: skip
            self._reinitialise("the pose is not finite")
            P = self.P
            var_n, var_e, var_vn, var_ve = P[N, N], P[E, E], P[VN, VN], P[VE, VE]
            var_psi = P[PSI, PSI]
        lat, lon = from_ne(self.n, self.e, *self.origin)
        k_pos = self._position_window.ratio
        k_vel = self._velocity_window.ratio
        k_pos = math.sqrt(k_pos) if k_pos > 1.0 else 1.0
        k_vel = math.sqrt(k_vel) if k_vel > 1.0 else 1.0
        age = None if self.last_gps_ns is None else (self.time_ns - self.last_gps_ns) * 1e-9
        if age is not None and not self.tilt:
            # without roll/pitch tracking a road's grade leaks gravity into the force the
            # filter integrates, which its covariance does not know: stated, not fed back
            drift = 0.5 * self.config.untracked_tilt_accel_mps2 * age * age
            var_n += drift * drift
            var_e += drift * drift
        return new_pose(
            time_ns=self.time_ns,
            lat_rad=lat,
            lon_rad=lon,
            north_m=self.n,
            east_m=self.e,
            vel_n=self.vn,
            vel_e=self.ve,
            heading_rad=self.psi % TWO_PI,
            sigma_north_m=math.sqrt(var_n) * k_pos,
            sigma_east_m=math.sqrt(var_e) * k_pos,
            sigma_vel_n=math.sqrt(var_vn) * k_vel,
            sigma_vel_e=math.sqrt(var_ve) * k_vel,
            sigma_heading_rad=math.sqrt(var_psi),
            model_set=self.config.model_set,
            gps_age_s=age,
            time_quality=self._quality,
            origin_lat_rad=self.origin[0],
            origin_lon_rad=self.origin[1],
            integrity=self.integrity,
        )
