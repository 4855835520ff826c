"""The ``[filter]`` table: model set, aids, noise, gating, initialisation.

Built with ``drivers.tables.from_table(FilterConfig, table, "filter")``.  Switches that are
``None`` take the model set's default (see ``fusion.modelsets``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from drivers.tables import from_table

ModelSet = Literal["paper-rc", "paper-gm", "paper-ar", "full"]


@dataclass(frozen=True)
class StandstillConfig:
    """Standstill detector from the IMU (and GPS speed when a fix is fresh).

    The IMU test compares the spread of the yaw rate and of the specific-force magnitude
    over ``window_s`` with the spread measured during the initial static period (engine
    running), times ``factor``; it also needs the filter's own speed below
    ``max_speed_mps``.  A fresh GPS fix (younger than ``gps_max_age_s``) must agree: speed
    below ``max_gps_speed_mps``.
    """

    window_s: float = 0.5
    factor: float = 2.0
    max_speed_mps: float = 2.0
    max_gps_speed_mps: float = 0.3
    max_accel_mps2: float = 0.3  # mean levelled horizontal force over the window
    gps_max_age_s: float = 1.5
    min_duration_s: float = 0.5  # standstill must hold this long before ZUPT/ZARU apply


@dataclass(frozen=True)
class FilterConfig:
    model_set: ModelSet = "paper-ar"
    # magnetic declination, east positive (paper: 17.183); "wmm" (or None): the World
    # Magnetic Model's at the first GPS fix (fusion.magnetic; a date outside its life span
    # leaves the compass unused: configure the declination for such drives)
    declination_deg: float | Literal["wmm"] | None = "wmm"
    mounting_rpy_deg: tuple[float, ...] = (0.0, 0.0, 0.0)  # sensor -> body, Z-Y-X
    imu_time_offset_s: float = 0.0  # added to IMU times (negative: IMU stamps are late)
    # measurement switches (None: model-set default)
    gps_position: bool = True
    gps_velocity: bool | None = None
    compass: bool | None = None
    nhc: bool | None = None
    zupt: bool | None = None
    zaru: bool | None = None
    tilt: bool | None = None  # track roll/pitch with x/y gyros (3-axis IMUs only)
    # measurement noise
    gps_position_sigma_m: float | None = None  # None: the fix's sigma, else 5 m
    gps_position_sigma_floor_m: float = 0.05
    # time-correlated GPS position error (a low-cost receiver's multipath, atmosphere and
    # orbit errors wander for minutes): first-order Gauss-Markov states for north and east
    # with this stationary sigma and correlation time; the fix's sigma (or
    # gps_position_sigma_m) is then only its white part.  None: the fixes' errors are
    # taken as independent (the paper's model; right for RTK)
    gps_error_sigma_m: float | None = None
    gps_error_tau_s: float = 60.0
    # use the GPS / compass error states (where their sigma is set): None = the model
    # set's default (full: yes; the paper's sets: no, the paper takes both as white)
    error_states: bool | None = None
    gps_velocity_sigma_mps: float | None = None  # None: the fix's sigma, else 0.2 m/s
    gps_velocity_sigma_floor_mps: float = 0.05
    gps_velocity_min_speed_mps: float = 0.0
    gps_velocity_latency_s: float = 0.0  # the fix's velocity describes time - latency
    compass_sigma_deg: float = 1.0
    # time-correlated compass error (residual deviation, which changes only as the heading
    # does, and slow magnetic disturbances): a Gauss-Markov heading-error state;
    # compass_sigma_deg is then its white part.  None: readings taken as independent
    compass_error_sigma_deg: float | None = None
    compass_error_tau_s: float = 30.0
    nhc_sigma_mps: float = 0.1
    nhc_interval_s: float = 0.1
    zupt_sigma_mps: float = 0.01
    zaru_sigma_radps: float = 0.001
    zupt_interval_s: float = 0.1
    # gating: reject a measurement whose NIS exceeds the chi-square quantile
    gating: bool = True
    gate_probability: float = 0.9999
    gps_gate_probability: float = 0.999999  # GPS: only gross outliers (a multipath jump)
    gate_max_rejections: int = 1  # then re-acquire on a GPS fix: never lock the filter out
    # a refused GPS fix this long after the last used one is taken at once (re-acquired):
    # after a coast the prediction, not the receiver, is the suspect
    gps_reacquire_after_s: float = 5.0
    # kinds whose refusal means the filter is wrong (a car does not slide sideways):
    # re-acquired at once instead of refused
    trusted_constraints: tuple[str, ...] = ("nhc",)
    # divergence: innovation consistency of the GPS aids over their last nis_window
    # measurements (refused ones included) against the chi-square quantile of
    # nis_window_probability; a GPS fix refused with the filter to blame (see above) is
    # taken by inflating P, up to reset_inflation_limit; beyond, the state it measures is
    # reset to it (the reset ladder, docs/filter.md)
    nis_window: int = 10
    nis_window_probability: float = 0.99999
    reset_inflation_limit: float = 100.0
    # physical limits of a land vehicle's state: beyond them the estimate has diverged
    max_speed_mps: float = 90.0
    max_accel_bias_mps2: float = 2.0
    max_gyro_bias_radps: float = 0.1
    max_tilt_deg: float = 30.0  # roll or pitch of the body (roads: under 20 % grade, 11 deg)
    # this many resets within full_reset_window_s: re-initialise from the next GPS fix
    full_reset_after: int = 4
    full_reset_window_s: float = 30.0
    # integrity of the poses: "coasting" without a GPS position used for coasting_after_s,
    # "reset" for reset_hold_s after a reset
    coasting_after_s: float = 3.0
    # the poses' position sigma without roll/pitch tracking (the paper's sets, yaw-only IMUs)
    # adds 1/2 a t^2 of this acceleration over the time t since the last GPS position: the
    # gravity an unmodelled grade leaks in (the covariance, and so the gains, stay the model's)
    untracked_tilt_accel_mps2: float = 0.05
    reset_hold_s: float = 2.0
    # process noise extras
    velocity_noise_floor: float = 0.0  # m/s/sqrt(s), added to the accelerometer VRW
    tilt_gyro_bias_walk: float = 1e-4  # rad/s/sqrt(s), random walk of the x/y gyro biases
    # a gap in the IMU stream longer than this is coasted through on the samples either side
    # of it, with the motion it did not see added to P: up to gap_accel_mps2 of acceleration
    # and gap_yaw_rate_radps of turn, held through the gap (a land vehicle's)
    imu_gap_s: float = 0.5
    gap_accel_mps2: float = 2.0
    gap_yaw_rate_radps: float = 0.3
    # covariance propagation every N IMU samples (mechanization runs every sample)
    covariance_every_n: int = 10  # 1 = every sample (the paper's / FilterPy's discretisation)
    # initialisation
    init_static_s: float = 5.0
    # a start while driving: level and heading from init_in_motion_s of driving faster
    # than heading_init_speed_mps, the GPS velocity's change taken out (False: wait for a
    # standstill of init_static_s)
    init_in_motion: bool = True
    init_in_motion_s: float = 5.0
    init_in_motion_tilt_sigma_deg: float = 1.0
    heading_init: Literal["auto", "compass", "gps-course"] = "auto"
    heading_init_speed_mps: float = 3.0
    initial_position_sigma_m: float = 1.0
    initial_velocity_sigma_mps: float = 0.1
    initial_heading_sigma_deg: float = 2.0
    standstill: StandstillConfig = field(default_factory=StandstillConfig)

    def __post_init__(self) -> None:
        if len(self.mounting_rpy_deg) != 3:
            raise ValueError("mounting_rpy_deg must have 3 angles (roll, pitch, yaw)")
        if self.covariance_every_n < 1:
            raise ValueError("covariance_every_n must be >= 1")
        if self.imu_gap_s <= 0 or self.gap_accel_mps2 < 0 or self.gap_yaw_rate_radps < 0:
            raise ValueError("imu_gap_s must be > 0, gap_accel_mps2 and gap_yaw_rate_radps >= 0")
        if self.gps_error_sigma_m is not None and not (
            self.gps_error_sigma_m > 0 and self.gps_error_tau_s > 0
        ):
            raise ValueError("gps_error_sigma_m and gps_error_tau_s must be > 0")
        if self.compass_error_sigma_deg is not None and not (
            self.compass_error_sigma_deg > 0 and self.compass_error_tau_s > 0
        ):
            raise ValueError("compass_error_sigma_deg and compass_error_tau_s must be > 0")
        if self.nis_window < 1 or not 0.5 < self.nis_window_probability < 1.0:
            raise ValueError("nis_window must be >= 1, nis_window_probability in (0.5, 1)")
        if self.reset_inflation_limit < 1.0 or self.full_reset_after < 1:
            raise ValueError("reset_inflation_limit must be >= 1, full_reset_after >= 1")
        if not (self.max_speed_mps > 0 and self.max_accel_bias_mps2 > 0):
            raise ValueError("max_speed_mps and max_accel_bias_mps2 must be > 0")
        if not (self.max_gyro_bias_radps > 0 and 0 < self.max_tilt_deg < 90):
            raise ValueError("max_gyro_bias_radps must be > 0, max_tilt_deg in (0, 90)")
        if not (0.5 < self.gate_probability < 1.0 and 0.5 < self.gps_gate_probability < 1.0):
            raise ValueError("gate probabilities must be in (0.5, 1)")


def from_filter_table(table: Mapping[str, Any] | None, where: str = "filter") -> FilterConfig:
    return from_table(FilterConfig, table, where)
