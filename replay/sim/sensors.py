"""Sensor errors on a trajectory: what the RGA300CA, the SiRF receiver and the HMR3300 report.

:func:`simulate_drive` turns a :class:`~replay.sim.trajectory.Trajectory` into
the records the three devices would produce, each stamped with its true
measurement time (``stamp.time_ns``, quality ``PPS_LOCKED``) and an arrival
time on the simulated host clock (:mod:`replay.sim.clock`), plus the truth.

IMU (per axis, from a :class:`fusion.sensor_model.SensorModel`, units SI)::

    measured = (1 + scale_factor) * true + bias + b_turn_on + correlated + white, quantised

* ``bias``: the model's nominal zero-offset bias; ``b_turn_on`` ~ N(0, bias_sigma^2),
  one draw per run (the paper's run-to-run st.d., Tables 2-3);
* ``correlated`` by the axis ``kind``: ``gauss-markov`` exactly discretised
  (``b_k = e^{-beta dt} b_{k-1} + w``, ``Var w = sigma^2 (1 - e^{-2 beta dt})``, so the
  steady-state sigma does not depend on the rate: the gnss-ins-sim #19 mistake
  avoided); ``ar`` in the paper's sign (``X_t + a1 X_{t-1} + ... = e_t``, ``Var e =
  ar_noise_variance``) stepped at ``ar_rate_hz`` and held between steps when the
  IMU runs at another rate; ``random-constant`` and ``white``: none;
  started in steady state;
* ``white``: per-sample sigma = ``noise_density / sqrt(dt)`` (``noise_density`` is
  a density in unit*sqrt(s), i.e. ARW/VRW; a per-sample sigma would be wrong at
  any other rate);
* quantised to the wire LSB of the RGA300CA (1.5 x range / 2^15, range 100 deg/s and 2 g).

True inputs on flat ground in body forward-right-down: accel_x = forward
acceleration, accel_y = centripetal (right turn positive), accel_z = -g; gyro_z
= yaw rate minus the Earth's rotation seen on the down axis (omega_ie sin(lat))
when ``earth_rate`` is set.  The RGA300CA has no roll/pitch gyros: gyro_x/y None.

GPS (:class:`GpsModel`): horizontal error per axis = first-order Gauss-Markov
(sigma 3.5 m, 60 s) + white (1 m), so horizontal RMS ~ 5.1 m and 2DRMS ~ 10 m:
the GPS-9543's "10 m, 2D" (Table 1) read as 2DRMS; velocity white 0.1 m/s per
axis; fixes on whole UTC seconds at ``gps_rate_hz``; during ``gps_outages`` the
receiver reports NO_FIX (positions None).

Compass (:class:`CompassModel`): magnetic heading = true heading - declination
(east positive; the declination at the origin and date from pygeomag's WMM
unless given), plus a heading-dependent residual deviation (after hard-iron
calibration), a slow Gauss-Markov and white noise, about 0.9 deg RMS in all
(the HMR3300's "1 deg accuracy"), quantised to its 0.1 deg resolution, 8 Hz.

Deterministic per seed: every random draw comes from one numpy Generator
seeded with ``seed``, in a fixed order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from scipy.signal import lfilter

from drivers.gpstime import leap_seconds_at_utc, utc_to_gps
from drivers.records import (
    CompassReading,
    FixMode,
    GpsFix,
    ImuSample,
    ImuVariant,
    PpsEdge,
    Stamp,
    TimeQuality,
    TruthState,
)
from fusion.magnetic import declination_deg_at
from fusion.models import load_default
from fusion.mounting import Rotation, rotation_rpy_deg
from fusion.sensor_model import KINDS, AxisModel, SensorModel, SensorModelError
from replay.sim.clock import NS, HostClock, PpsModel, pps_edges
from replay.sim.imu_errors import ImuErrorTerm
from replay.sim.trajectory import Trajectory, TrajectorySample

if TYPE_CHECKING:
    from replay.sim.truth import TruthPreset

FloatArray = npt.NDArray[np.float64]

G0 = 9.80665  # standard gravity: the g of the wire formats (mg, g ranges)
OMEGA_IE = 7.292115e-5  # Earth rotation rate (rad/s), WGS-84
WGS84_A = 6_378_137.0
WGS84_E2 = 6.69437999014e-3


@dataclass(frozen=True, slots=True)
class ImuQuantisation:
    """The wire LSB of each quantity (the RGA300CA packet: 1.5 x range / 2^15)."""

    gyro_lsb_rps: float = math.radians(1.5 * 100.0 / 32768.0)
    accel_lsb_mps2: float = 1.5 * 2.0 * G0 / 32768.0


@dataclass(frozen=True, slots=True)
class GpsModel:
    horizontal_sigma_m: float = 3.5  # GM steady-state sigma, per axis (north, east)
    correlation_time_s: float = 60.0
    white_sigma_m: float = 1.0  # per axis
    vertical_sigma_m: float = 6.0  # GM, same correlation time
    velocity_sigma_mps: float = 0.1  # white, per axis
    num_sats: int = 8
    hdop: float = 1.1
    output_latency_s: float = 0.35  # epoch -> last byte of the cycle on the wire (approx.)
    # the 1-sigma a receiver states with each fix (SiRF EHPE, RTKLIB sd); None: states none
    reported_sigma_m: float | None = None
    reported_velocity_sigma_mps: float | None = None


# an RTK receiver (u-blox X20 class, RTKLIB fixed solution, as drive0708's truth): cm-level,
# and it says so (drive0708-part1: median sd 0.014 m)
RTK_GPS = GpsModel(
    horizontal_sigma_m=0.01,
    correlation_time_s=30.0,
    white_sigma_m=0.01,
    vertical_sigma_m=0.02,
    velocity_sigma_mps=0.02,
    num_sats=20,
    hdop=0.6,
    output_latency_s=0.137,
    reported_sigma_m=0.014,
    reported_velocity_sigma_mps=0.02,
)


@dataclass(frozen=True, slots=True)
class GpsJump:
    """A multipath jump: ``fixes`` fixes from ``start_s`` on are off by (north, east) m,
    with the receiver's usual stated sigma (it does not know)."""

    start_s: float
    fixes: int
    north_m: float
    east_m: float


@dataclass(frozen=True, slots=True)
class CompassModel:
    white_sigma_deg: float = 0.4
    deviation_deg: tuple[float, float, float, float] = (0.6, -0.4, 0.3, 0.2)
    # residual deviation: a1 sin(h) + b1 cos(h) + a2 sin(2h) + b2 cos(2h), deg
    gm_sigma_deg: float = 0.3
    gm_correlation_time_s: float = 30.0
    tilt_sigma_deg: float = 0.2  # pitch and roll, white
    resolution_deg: float = 0.1
    output_latency_s: float = 0.004  # sample -> last byte (about 20 bytes at 19200 baud)


@dataclass(frozen=True, slots=True)
class BodyMotion:
    """The vehicle body's attitude: suspension pitch and roll, and the lot's slope.

    Off by default (a level, rigid vehicle).  On, gravity leaks into the
    horizontal accelerometers as it does in a real car: pitch nose-down when
    braking, roll out of the turn, plus the ground's slope under the wheels
    (a mean slope and smooth undulations, fixed per seed: the same spot gives
    the same tilt on every lap).  Gradients are typical passenger-car values.
    """

    pitch_per_accel_deg: float = 0.25  # deg of nose-up per m/s^2 of forward acceleration
    roll_per_accel_deg: float = 0.45  # deg of roll out of the turn per m/s^2 lateral
    slope_pct: float = 0.5  # the lot's mean slope, rising towards a per-seed direction
    undulation_deg: float = 0.2  # 1-sigma of the ground's smooth undulation slope
    undulation_length_m: float = 40.0  # typical wavelength of the undulations


@dataclass(frozen=True, slots=True)
class SimulatedDrive:
    """Everything one simulated run produced (records sorted by measurement time)."""

    imu: list[ImuSample]
    gps: list[GpsFix]
    compass: list[CompassReading]
    truth: list[TruthState]
    pps: list[PpsEdge]
    trajectory: Trajectory
    sensor_model: SensorModel
    clock: HostClock
    seed: int
    declination_rad: float
    origin_lat_rad: float
    origin_lon_rad: float
    origin_alt_m: float
    imu_rate_hz: float
    gps_rate_hz: float
    compass_rate_hz: float
    turn_on_bias: dict[str, float] = field(default_factory=dict)  # b_turn_on per axis
    imu_errors: dict[str, FloatArray] = field(default_factory=dict)
    # per axis: measured - true at each IMU sample (bias + turn-on + correlated + white +
    # scale-factor x true, before quantisation)
    gps_errors_ne_m: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    gps_model: GpsModel = GpsModel()  # the error models the GPS and compass were drawn with
    compass_model: CompassModel = CompassModel()


def simulate_drive(
    trajectory: Trajectory,
    sensor_model: SensorModel | None = None,
    seed: int = 0,
    *,
    imu_rate_hz: float = 20.0,
    gps_rate_hz: float = 1.0,
    compass_rate_hz: float = 8.0,
    truth_rate_hz: float = 20.0,
    gps_outages: Sequence[tuple[float, float]] = (),
    origin_lat_deg: float = 51.08,
    origin_lon_deg: float = -114.13,
    origin_alt_m: float = 1111.0,
    declination_deg: float | None = None,
    gravity_mps2: float = 9.8080,
    earth_rate: bool = True,
    quantisation: ImuQuantisation | None = ImuQuantisation(),
    gps_model: GpsModel = GpsModel(),
    compass_model: CompassModel = CompassModel(),
    clock: HostClock | None = None,
    pps_model: PpsModel | None = None,
    imu_clock_ppm: float = 20.0,
    compass_clock_ppm: float = -35.0,
    imu_latency_s: float = 0.0075,
    kind_override: str | None = None,
    body_motion: BodyMotion | None = None,
    pps_during_outages: bool = False,
    imu_truth: TruthPreset | None = None,
    imu_truth_start_s: float = 1200.0,
    gyro_xy: bool = False,
    mounting_error_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0),
    imu_time_offset_s: float = 0.0,
    imu_gaps: Sequence[tuple[float, float]] = (),
    imu_error_terms: Sequence[ImuErrorTerm] = (),
    gps_jumps: Sequence[GpsJump] = (),
    imu_repeat_share: float = 0.0,
) -> SimulatedDrive:
    """Simulate the three devices on ``trajectory`` (see the module docstring).

    ``sensor_model`` defaults to ``fusion.models.load_default("rga300ca-paper")``.
    ``gps_outages`` are (start_s, end_s) from the trajectory's start.
    ``kind_override`` simulates every IMU axis that has the parameters of that
    kind with it instead of the model's own kind (e.g. ``"gauss-markov"`` for a
    GM-truth experiment); axes without them keep their own.
    ``imu_clock_ppm``/``compass_clock_ppm``: the devices' own oscillators.
    ``gravity_mps2``: local gravity (9.8080 is the paper's Calgary lab value).
    ``body_motion``: body pitch/roll and ground slope (None: a level, rigid vehicle).
    ``pps_during_outages``: a receiver without a fix keeps pulsing (False: the
    pulse stops with the fix, as receivers that gate 1PPS on a valid fix do).
    ``imu_truth``: draw the IMU errors of the axes it names from its composite processes
    (:mod:`replay.sim.truth`) instead of ``sensor_model``'s; the drive starts
    ``imu_truth_start_s`` after power-on (the paper's 20 min warm-up period).
    ``gyro_xy``: a 3-axis gyro (roll and pitch rates too: a consumer 6-axis IMU).
    ``mounting_error_rpy_deg``: the sensor's axes turned against the body's (Z-Y-X, as
    ``[filter] mounting_rpy_deg``), a mounting the filter is not told.
    ``imu_time_offset_s``: every IMU stamp this much later than the measurement (a
    negative value: earlier); the filter is not told.
    ``imu_gaps``: (start_s, end_s) with no IMU samples (a USB hiccup, a full buffer).
    ``imu_error_terms``: extra error processes per axis (:mod:`replay.sim.imu_errors`).
    ``gps_jumps``: multipath jumps of the reported position.
    ``imu_repeat_share``: this share of IMU samples repeats the previous sample's values
    under its own stamp (a logger that re-sends a stale register: drive0708-part1 has
    about 2 %).
    """
    if sensor_model is None:
        sensor_model = load_default("rga300ca-paper")
    pps_model = pps_model or PpsModel()
    rng = np.random.default_rng(seed)
    start = trajectory.start_utc_ns
    end = start + round(trajectory.duration_s * NS)
    clock = clock or HostClock(utc0_ns=start)
    lat0 = math.radians(origin_lat_deg)
    lon0 = math.radians(origin_lon_deg)
    if declination_deg is None:
        declination_deg = declination_deg_at(origin_lat_deg, origin_lon_deg, origin_alt_m, start)
    to_geo = _LocalToGeodetic(lat0, lon0, origin_alt_m)

    # --- IMU ------------------------------------------------------------------------------
    imu_dt = 1.0 / (imu_rate_hz * (1.0 + imu_clock_ppm * 1e-6))
    imu_t = np.arange(0.013, trajectory.duration_s, imu_dt)  # first sample 13 ms in
    for gap_start, gap_end in imu_gaps:
        imu_t = imu_t[(imu_t < gap_start) | (imu_t >= gap_end)]
    k = trajectory.sample(imu_t)
    attitude = _BodyAttitude(trajectory, body_motion, seed)
    true = _specific_force_and_rates(k, attitude.at(imu_t), gravity_mps2)
    if earth_rate:  # the Earth's rotation seen by a level body
        true["gyro_x"] = true["gyro_x"] + OMEGA_IE * math.cos(lat0) * np.cos(k.heading_rad)
        true["gyro_y"] = true["gyro_y"] - OMEGA_IE * math.cos(lat0) * np.sin(k.heading_rad)
        true["gyro_z"] = true["gyro_z"] - OMEGA_IE * math.sin(lat0)
    if any(mounting_error_rpy_deg):
        true = _into_sensor_axes(true, rotation_rpy_deg(mounting_error_rpy_deg))
    axes = _IMU_AXES if gyro_xy else _IMU_AXES_YAW_ONLY
    measured: dict[str, FloatArray] = {}
    errors: dict[str, FloatArray] = {}
    turn_on: dict[str, float] = {}
    for name in axes:
        axis = sensor_model.axes.get(name)
        axis_truth = imu_truth.axes.get(name) if imu_truth is not None else None
        err = np.zeros_like(imu_t)
        if axis_truth is not None:
            turn_on[name] = float(rng.normal(0.0, axis_truth.bias_sigma))
            err = (
                axis_truth.scale_factor * true[name]
                + axis_truth.bias
                + turn_on[name]
                + axis_truth.errors(len(imu_t), imu_rate_hz, rng, imu_truth_start_s)
            )
        elif axis is not None:
            if kind_override is not None:
                axis = _with_kind(axis, kind_override)
            turn_on[name] = float(rng.normal(0.0, axis.bias_sigma)) if axis.bias_sigma > 0 else 0.0
            err = (
                axis.scale_factor * true[name]
                + axis.bias
                + turn_on[name]
                + axis_noise(axis, len(imu_t), imu_rate_hz, rng)
            )
        for term in imu_error_terms:
            err = err + term.sample(name, imu_t, k.speed_mps, rng)
        errors[name] = err
        measured[name] = _quantised(name, true[name] + err, quantisation)
    if imu_repeat_share > 0 and len(imu_t) > 1:
        stale = np.nonzero(rng.random(len(imu_t) - 1) < imu_repeat_share)[0] + 1
        for name in axes:
            measured[name][stale] = measured[name][stale - 1]
    imu_t_stamped = imu_t + imu_time_offset_s
    imu_time_ns = start + np.round(imu_t_stamped * NS).astype(np.int64)
    measured_ns = start + np.round(imu_t * NS).astype(np.int64)
    imu_arrival = clock.host_ns_array(measured_ns + round(imu_latency_s * NS))
    imu: list[ImuSample] = []
    for i in range(len(imu_t)):
        imu.append(
            ImuSample(
                stamp=_stamp(int(imu_arrival[i]), int(imu_time_ns[i])),
                variant=ImuVariant.SIMULATED,
                gyro_x=float(measured["gyro_x"][i]) if gyro_xy else None,
                gyro_y=float(measured["gyro_y"][i]) if gyro_xy else None,
                gyro_z=float(measured["gyro_z"][i]),
                accel_x=float(measured["accel_x"][i]),
                accel_y=float(measured["accel_y"][i]),
                accel_z=float(measured["accel_z"][i]),
            )
        )

    # --- GPS ------------------------------------------------------------------------------
    gps_dt_ns = round(NS / gps_rate_hz)
    first_fix = -(-start // gps_dt_ns) * gps_dt_ns + gps_dt_ns  # first whole epoch after start
    fix_ns = np.arange(first_fix, end + 1, gps_dt_ns, dtype=np.int64)
    fix_t = (fix_ns - start) / NS
    g = trajectory.sample(fix_t)
    gm = gps_model
    phi = math.exp(-(1.0 / gps_rate_hz) / gm.correlation_time_s)
    err_ne = np.column_stack(
        [gauss_markov(len(fix_t), gm.horizontal_sigma_m, phi, rng) for _ in range(2)]
    ) + rng.normal(0.0, gm.white_sigma_m, (len(fix_t), 2))
    for jump in gps_jumps:
        first_jumped = int(np.searchsorted(fix_t, jump.start_s))
        err_ne[first_jumped : first_jumped + jump.fixes] += (jump.north_m, jump.east_m)
    err_d = gauss_markov(len(fix_t), gm.vertical_sigma_m, phi, rng)
    err_v = rng.normal(0.0, gm.velocity_sigma_mps, (len(fix_t), 2))
    gps_arrival = clock.host_ns_array(fix_ns + round(gm.output_latency_s * NS))
    leap = leap_seconds_at_utc(start)
    gps: list[GpsFix] = []
    for i in range(len(fix_t)):
        week, tow = utc_to_gps(int(fix_ns[i]), leap)
        stamp = _stamp(int(gps_arrival[i]), int(fix_ns[i]))
        if any(a <= fix_t[i] < b for a, b in gps_outages):
            gps.append(
                GpsFix(
                    stamp=stamp,
                    source="sim",
                    time_utc_ns=int(fix_ns[i]),
                    fix_mode=FixMode.NO_FIX,
                    num_sats=0,
                    gps_week=week,
                    gps_tow_s=tow,
                )
            )
            continue
        lat, lon, alt = to_geo(
            float(g.north_m[i] + err_ne[i, 0]),
            float(g.east_m[i] + err_ne[i, 1]),
            float(err_d[i]),
        )
        vn = float(g.vel_n[i] + err_v[i, 0])
        ve = float(g.vel_e[i] + err_v[i, 1])
        gps.append(
            GpsFix(
                stamp=stamp,
                source="sim",
                time_utc_ns=int(fix_ns[i]),
                fix_mode=FixMode.FIX_3D,
                lat_rad=lat,
                lon_rad=lon,
                alt_m=alt,
                speed_mps=math.hypot(vn, ve),
                track_rad=math.atan2(ve, vn) % (2.0 * math.pi),
                vel_n=vn,
                vel_e=ve,
                vel_d=0.0,
                num_sats=gm.num_sats,
                hdop=gm.hdop,
                gps_week=week,
                gps_tow_s=tow,
                sigma_n_m=gm.reported_sigma_m,
                sigma_e_m=gm.reported_sigma_m,
                sigma_vel_mps=gm.reported_velocity_sigma_mps,
            )
        )

    # --- compass --------------------------------------------------------------------------
    cm = compass_model
    c_dt = 1.0 / (compass_rate_hz * (1.0 + compass_clock_ppm * 1e-6))
    c_t = np.arange(0.071, trajectory.duration_s, c_dt)
    c = trajectory.sample(c_t)
    h = c.heading_rad
    a1, b1, a2, b2 = (math.radians(x) for x in cm.deviation_deg)
    deviation = a1 * np.sin(h) + b1 * np.cos(h) + a2 * np.sin(2 * h) + b2 * np.cos(2 * h)
    c_phi = math.exp(-c_dt / cm.gm_correlation_time_s)
    slow = gauss_markov(len(c_t), math.radians(cm.gm_sigma_deg), c_phi, rng)
    white = rng.normal(0.0, math.radians(cm.white_sigma_deg), len(c_t))
    tilt = rng.normal(0.0, math.radians(cm.tilt_sigma_deg), (len(c_t), 2))
    c_pitch, c_roll, _, _ = attitude.at(c_t)
    tilt += np.column_stack((c_pitch, c_roll))  # the HMR3300 reports its own tilt
    magnetic = h - math.radians(declination_deg) + deviation + slow + white
    heading_deg = _quantise(np.degrees(magnetic) % 360.0, cm.resolution_deg) % 360.0
    pitch_deg = _quantise(np.degrees(tilt[:, 0]), cm.resolution_deg)
    roll_deg = _quantise(np.degrees(tilt[:, 1]), cm.resolution_deg)
    c_ns = start + np.round(c_t * NS).astype(np.int64)
    c_arrival = clock.host_ns_array(c_ns + round(cm.output_latency_s * NS))
    compass = [
        CompassReading(
            stamp=_stamp(int(c_arrival[i]), int(c_ns[i])),
            heading_rad=math.radians(float(heading_deg[i])),
            pitch_rad=math.radians(float(pitch_deg[i])),
            roll_rad=math.radians(float(roll_deg[i])),
        )
        for i in range(len(c_t))
    ]

    # --- truth and PPS ----------------------------------------------------------------------
    t_dt_ns = round(NS / truth_rate_hz)
    truth_ns = np.arange(-(-start // t_dt_ns) * t_dt_ns, end + 1, t_dt_ns, dtype=np.int64)
    tr = trajectory.sample((truth_ns - start) / NS)
    truth: list[TruthState] = []
    for i in range(len(truth_ns)):
        lat, lon, alt = to_geo(float(tr.north_m[i]), float(tr.east_m[i]), 0.0)
        truth.append(
            TruthState(
                time_ns=int(truth_ns[i]),
                lat_rad=lat,
                lon_rad=lon,
                alt_m=alt,
                vel_n=float(tr.vel_n[i]),
                vel_e=float(tr.vel_e[i]),
                heading_rad=float(tr.heading_rad[i]) % (2.0 * math.pi),
            )
        )
    if not pps_during_outages and gps_outages:
        pps_model = replace(pps_model, pauses=(*pps_model.pauses, *gps_outages))
    pps = pps_edges(clock, start, end, pps_model, rng)

    return SimulatedDrive(
        imu=imu,
        gps=gps,
        compass=compass,
        truth=truth,
        pps=pps,
        trajectory=trajectory,
        sensor_model=sensor_model,
        clock=clock,
        seed=seed,
        declination_rad=math.radians(declination_deg),
        origin_lat_rad=lat0,
        origin_lon_rad=lon0,
        origin_alt_m=origin_alt_m,
        imu_rate_hz=imu_rate_hz,
        gps_rate_hz=gps_rate_hz,
        compass_rate_hz=compass_rate_hz,
        turn_on_bias=turn_on,
        imu_errors=errors,
        gps_errors_ne_m=err_ne,
        gps_model=gps_model,
        compass_model=compass_model,
    )


# ---------------------------------------------------------------------------------------------
# body attitude


class _BodyAttitude:
    """Pitch and roll of the body over time (zero without a BodyMotion)."""

    def __init__(self, trajectory: Trajectory, motion: BodyMotion | None, seed: int) -> None:
        g = trajectory.grid
        self.t = g.t_s
        if motion is None:
            self.pitch = self.roll = np.zeros_like(g.t_s)
        else:
            rng = np.random.default_rng([seed, 7177])  # its own stream: noise draws unchanged
            rise = rng.uniform(0.0, 2.0 * math.pi)  # direction the lot rises towards
            slope = math.atan(motion.slope_pct / 100.0)
            # undulations: a few plane waves of the ground height, gradient analytic
            grad_n = np.full_like(g.t_s, slope * math.cos(rise))
            grad_e = np.full_like(g.t_s, slope * math.sin(rise))
            waves = 6
            for _ in range(waves):
                wavelength = motion.undulation_length_m * rng.uniform(0.6, 1.6)
                direction = rng.uniform(0.0, 2.0 * math.pi)
                k = 2.0 * math.pi / wavelength
                amp = math.radians(motion.undulation_deg) * math.sqrt(2.0 / waves) / k
                phase = k * (g.north_m * math.cos(direction) + g.east_m * math.sin(direction))
                d = amp * k * np.cos(phase + rng.uniform(0.0, 2.0 * math.pi))
                grad_n += d * math.cos(direction)
                grad_e += d * math.sin(direction)
            h = g.heading_rad
            along = grad_n * np.cos(h) + grad_e * np.sin(h)  # ground rising ahead: nose up
            right = -grad_n * np.sin(h) + grad_e * np.cos(h)  # ground rising to the right
            self.pitch = (
                np.arctan(along) + math.radians(motion.pitch_per_accel_deg) * g.accel_fwd_mps2
            )
            # roll positive = right side down: ground falling to the right, or a left turn
            self.roll = (
                -np.arctan(right) - math.radians(motion.roll_per_accel_deg) * g.accel_lat_mps2
            )
        self.pitch_rate = np.gradient(self.pitch, self.t)
        self.roll_rate = np.gradient(self.roll, self.t)

    def at(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Pitch, roll, pitch rate and roll rate at ``t_s``."""
        return (
            np.interp(t_s, self.t, self.pitch),
            np.interp(t_s, self.t, self.roll),
            np.interp(t_s, self.t, self.pitch_rate),
            np.interp(t_s, self.t, self.roll_rate),
        )


def _specific_force_and_rates(
    k: TrajectorySample,
    attitude: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    gravity: float,
) -> dict[str, FloatArray]:
    """What the body-fixed sensors feel (forward-right-down) for a body pitched and rolled
    on a vehicle moving on the level: f_b = C_bh (a_h - g_h), C_bh = R1(roll) R2(pitch);
    the body rates from the Euler rates (Z-Y-X).  ``attitude``: pitch, roll and their rates."""
    pitch, roll, pitch_rate, roll_rate = attitude
    ax, ay = k.accel_fwd_mps2, k.accel_lat_mps2
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    f1 = ax * cp + gravity * sp
    f3 = ax * sp - gravity * cp
    yaw_rate = k.yaw_rate_rps
    return {
        "accel_x": f1,
        "accel_y": cr * ay + sr * f3,
        "accel_z": -sr * ay + cr * f3,
        "gyro_x": roll_rate - yaw_rate * sp,
        "gyro_y": pitch_rate * cr + yaw_rate * cp * sr,
        "gyro_z": yaw_rate * cr * cp - pitch_rate * sr,
    }


_IMU_AXES = ("accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z")
_IMU_AXES_YAW_ONLY = ("accel_x", "accel_y", "accel_z", "gyro_z")  # the RGA300CA's


def _into_sensor_axes(body: dict[str, FloatArray], c_bs: Rotation) -> dict[str, FloatArray]:
    """Body-frame force and rates seen by a sensor whose axes are turned by ``c_bs``
    (``v_body = C v_sensor``, so ``v_sensor = C^T v_body``)."""
    out: dict[str, FloatArray] = {}
    for kind in ("accel", "gyro"):
        v = [body[f"{kind}_{a}"] for a in "xyz"]
        for i, a in enumerate("xyz"):
            out[f"{kind}_{a}"] = c_bs[0][i] * v[0] + c_bs[1][i] * v[1] + c_bs[2][i] * v[2]
    return out


# ---------------------------------------------------------------------------------------------
# noise processes


def axis_noise(axis: AxisModel, n: int, rate_hz: float, rng: np.random.Generator) -> FloatArray:
    """Correlated part (by ``axis.kind``) plus white noise, ``n`` samples at ``rate_hz``."""
    dt = 1.0 / rate_hz
    out = np.zeros(n)
    if axis.kind == "gauss-markov":
        assert axis.gm_sigma is not None and axis.gm_beta_per_s is not None
        out += gauss_markov(n, axis.gm_sigma, math.exp(-axis.gm_beta_per_s * dt), rng)
    elif axis.kind == "ar":
        assert axis.ar_rate_hz is not None and axis.ar_noise_variance is not None
        # AR runs at its own rate; held between its steps when the IMU runs faster/slower
        steps = math.ceil(n * axis.ar_rate_hz / rate_hz) + 1
        series = autoregressive(steps, axis.ar_coefficients, axis.ar_noise_variance, rng)
        index = np.minimum((np.arange(n) * axis.ar_rate_hz / rate_hz).astype(np.int64), steps - 1)
        out += series[index]
    if axis.noise_density > 0:
        out += rng.normal(0.0, axis.noise_density / math.sqrt(dt), n)
    return out


def gauss_markov(n: int, sigma: float, phi: float, rng: np.random.Generator) -> FloatArray:
    """Stationary first-order GM: x_k = phi x_{k-1} + w_k, Var(w) = sigma^2 (1 - phi^2)."""
    if n == 0 or sigma == 0.0:
        return np.zeros(n)
    w = rng.normal(0.0, sigma * math.sqrt(max(1.0 - phi * phi, 0.0)), n)
    x0 = rng.normal(0.0, sigma)
    out, _ = lfilter([1.0], [1.0, -phi], w, zi=[phi * x0])
    result: FloatArray = np.asarray(out, dtype=np.float64)
    return result


def autoregressive(
    n: int, coefficients: Sequence[float], noise_variance: float, rng: np.random.Generator
) -> FloatArray:
    """AR(p) in the paper's sign: X_t + a1 X_{t-1} + ... + ap X_{t-p} = e_t, Var(e_t) given.

    Started in (close to) steady state: a burn-in of ten times the slowest
    pole's time constant is run and dropped.
    """
    a = np.concatenate(([1.0], np.asarray(coefficients, dtype=np.float64)))
    poles = np.roots(a)
    slowest = float(np.max(np.abs(poles))) if len(poles) else 0.0
    if slowest >= 1.0:
        raise ValueError(f"AR coefficients {list(coefficients)} are not stable (pole {slowest})")
    burn = min(int(10.0 / max(1.0 - slowest, 1e-9)) + 10, 500_000)
    e = rng.normal(0.0, math.sqrt(noise_variance), n + burn)
    out = lfilter([1.0], a, e)
    result: FloatArray = np.asarray(out[burn:], dtype=np.float64)
    return result


def _with_kind(axis: AxisModel, kind: str) -> AxisModel:
    if kind not in KINDS:
        raise SensorModelError(f"kind_override: {kind!r} is not one of {KINDS}")
    changed = replace(axis, kind=kind)
    try:
        changed.check("kind_override")
    except SensorModelError:
        return axis  # this axis has no parameters for that kind
    return changed


def _quantised(name: str, value: FloatArray, quantisation: ImuQuantisation | None) -> FloatArray:
    """``value`` rounded to the wire LSB of the axis (as sent), unless quantisation is off."""
    if quantisation is None:
        return value
    lsb = quantisation.gyro_lsb_rps if name.startswith("gyro") else quantisation.accel_lsb_mps2
    return _quantise(value, lsb)


def _quantise(x: FloatArray, step: float) -> FloatArray:
    out: FloatArray = np.round(x / step) * step
    return out


def _stamp(arrival_ns: int, time_ns: int) -> Stamp:
    return Stamp(arrival_ns=arrival_ns, time_ns=time_ns, quality=TimeQuality.PPS_LOCKED)


# ---------------------------------------------------------------------------------------------
# geodesy


class _LocalToGeodetic:
    """Local north/east/up offsets (m) around an origin -> (lat, lon, alt); small areas."""

    def __init__(self, lat0: float, lon0: float, alt0: float) -> None:
        s = math.sin(lat0)
        w = math.sqrt(1.0 - WGS84_E2 * s * s)
        self.r_n = WGS84_A * (1.0 - WGS84_E2) / w**3 + alt0  # meridian radius
        self.r_e = (WGS84_A / w + alt0) * math.cos(lat0)  # prime vertical x cos(lat)
        self.lat0 = lat0
        self.lon0 = lon0
        self.alt0 = alt0

    def __call__(self, north_m: float, east_m: float, up_m: float) -> tuple[float, float, float]:
        return self.lat0 + north_m / self.r_n, self.lon0 + east_m / self.r_e, self.alt0 + up_m


def geodetic_to_local(
    lat_rad: float, lon_rad: float, origin_lat_rad: float, origin_lon_rad: float, alt0: float = 0.0
) -> tuple[float, float]:
    """Inverse of the simulator's local -> geodetic mapping: (north_m, east_m)."""
    conv = _LocalToGeodetic(origin_lat_rad, origin_lon_rad, alt0)
    return (lat_rad - origin_lat_rad) * conv.r_n, (lon_rad - origin_lon_rad) * conv.r_e
