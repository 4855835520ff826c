"""Simulated sensor errors: deterministic per seed, with the statistics of their model."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from statsmodels.regression.linear_model import burg

from drivers.records import FixMode, TimeQuality
from fusion.models import load_default
from fusion.sensor_model import AxisModel, SensorModel
from replay.sim import sensors
from replay.sim.clock import NS, ClockStep, HostClock, PpsModel, pps_edges
from replay.sim.trajectory import paper_drive, static_trajectory


def test_same_seed_same_drive_other_seed_other_noise() -> None:
    traj = paper_drive(2, duration_s=120.0, static_start_s=10.0)
    a = sensors.simulate_drive(traj, seed=5)
    b = sensors.simulate_drive(traj, seed=5)
    c = sensors.simulate_drive(traj, seed=6)
    assert a.imu == b.imu and a.gps == b.gps and a.compass == b.compass and a.truth == b.truth
    assert a.pps == b.pps
    assert a.imu != c.imu and a.gps != c.gps


def test_records_are_stamped_and_sorted() -> None:
    traj = paper_drive(1, duration_s=60.0, static_start_s=5.0)
    drive = sensors.simulate_drive(traj, seed=1, gps_outages=((20.0, 30.0),))
    for records in (drive.imu, drive.gps, drive.compass):
        times = [r.stamp.time_ns for r in records]
        assert all(t is not None for t in times)
        assert times == sorted(times)  # type: ignore[type-var]
        assert all(r.stamp.quality is TimeQuality.PPS_LOCKED for r in records)
        # arrival is later than measurement on the host clock
        assert all(r.stamp.arrival_ns > drive.clock.host_ns(r.stamp.time_ns) for r in records)  # type: ignore[arg-type]
    imu_dt = np.diff([s.stamp.time_ns for s in drive.imu]) / NS
    assert np.median(imu_dt) == pytest.approx(0.05, rel=1e-4)
    compass_dt = np.diff([s.stamp.time_ns for s in drive.compass]) / NS
    assert np.median(compass_dt) == pytest.approx(0.125, rel=1e-4)
    fixes = drive.gps
    assert all(f.time_utc_ns is not None and f.time_utc_ns % NS == 0 for f in fixes)
    out = [f for f in fixes if f.fix_mode is FixMode.NO_FIX]
    assert len(out) == 10 and all(f.lat_rad is None for f in out)
    assert all(s.gyro_x is None and s.gyro_y is None for s in drive.imu)


def _model(**axes: AxisModel) -> SensorModel:
    return SensorModel(axes=dict(axes))


def test_white_noise_density_is_per_root_hertz_at_any_rate() -> None:
    axis = AxisModel(unit="rad/s", kind="white", noise_density=6.545e-4)
    rng = np.random.default_rng(1)
    for rate in (20.0, 100.0):
        x = sensors.axis_noise(axis, 200_000, rate, rng)
        # per-sample sigma = N / sqrt(dt) = N sqrt(rate)
        assert np.std(x) == pytest.approx(6.545e-4 * math.sqrt(rate), rel=0.01)
        # and it is white
        assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 0.01


def test_gauss_markov_sigma_and_correlation_time_do_not_depend_on_rate() -> None:
    axis = AxisModel(unit="m/s^2", kind="gauss-markov", gm_sigma=0.005, gm_beta_per_s=1.0 / 2.0)
    rng = np.random.default_rng(2)
    for rate in (20.0, 200.0):
        x = sensors.axis_noise(axis, int(3000 * rate), rate, rng)
        assert np.std(x) == pytest.approx(0.005, rel=0.05)
        lag = int(rate * 2.0)  # one correlation time: autocorrelation e^-1
        r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
        assert r == pytest.approx(math.exp(-1.0), abs=0.05)


def test_ar_noise_has_the_models_coefficients() -> None:
    ar = load_default().axis("accel_x")
    axis = replace(ar, noise_density=0.0, kind="ar")
    assert axis.ar_noise_variance is not None
    rng = np.random.default_rng(3)
    x = sensors.axis_noise(axis, 100_000, 20.0, rng)
    phi, sigma2 = burg(x, order=4, demean=True)
    # paper sign: a_k = -phi_k
    np.testing.assert_allclose(-phi, axis.ar_coefficients, atol=0.03)
    assert sigma2 == pytest.approx(axis.ar_noise_variance, rel=0.03)


def test_ar_at_its_own_rate_is_held_between_steps() -> None:
    axis = AxisModel(
        unit="m/s^2",
        kind="ar",
        ar_coefficients=(-0.9,),
        ar_noise_variance=1e-6,
        ar_rate_hz=20.0,
    )
    x = sensors.axis_noise(axis, 1000, 100.0, np.random.default_rng(4))
    # 100 Hz samples of a 20 Hz process: runs of 5 equal values
    assert np.all(x[0:5] == x[0]) and x[5] != x[4]


def test_imu_errors_bias_scale_factor_and_quantisation() -> None:
    model = load_default()
    traj = static_trajectory(300.0)
    drive = sensors.simulate_drive(traj, model, seed=11, earth_rate=False)
    gyro = np.array([s.gyro_z for s in drive.imu])
    accel_z = np.array([s.accel_z for s in drive.imu])
    q = sensors.ImuQuantisation()
    np.testing.assert_allclose(gyro / q.gyro_lsb_rps, np.round(gyro / q.gyro_lsb_rps), atol=1e-6)
    # static: gyro mean = nominal bias + turn-on bias; accel_z = -g (1 + sf) + biases
    expect = model.axis("gyro_z").bias + drive.turn_on_bias["gyro_z"]
    n = len(gyro)
    white = model.axis("gyro_z").noise_density * math.sqrt(20.0)
    assert np.mean(gyro) == pytest.approx(expect, abs=4 * white / math.sqrt(n))
    assert np.std(gyro) == pytest.approx(white, rel=0.03)
    az = model.axis("accel_z")
    expect_z = -9.8080 * (1 + az.scale_factor) + az.bias + drive.turn_on_bias["accel_z"]
    assert np.mean(accel_z) == pytest.approx(expect_z, abs=1e-4)
    # turn-on biases over many seeds have the model's bias_sigma
    draws = [
        sensors.simulate_drive(static_trajectory(2.0), model, seed=s).turn_on_bias["gyro_z"]
        for s in range(200)
    ]
    assert np.std(draws) == pytest.approx(model.axis("gyro_z").bias_sigma, rel=0.2)


def test_gps_error_is_time_correlated_about_ten_metres_2drms() -> None:
    traj = static_trajectory(7200.0, rate_hz=1.0)
    drive = sensors.simulate_drive(
        traj, seed=12, imu_rate_hz=1.0, compass_rate_hz=1.0, truth_rate_hz=1.0
    )
    err = drive.gps_errors_ne_m
    drms = math.sqrt(np.mean(np.sum(err**2, axis=1)))
    assert 7.0 < 2 * drms < 13.0
    north = err[:, 0]
    r30 = np.corrcoef(north[:-30], north[30:])[0, 1]  # 30 s apart: still correlated
    assert r30 > 0.4
    # the fixes carry these errors, around the origin
    lat0, lon0 = drive.origin_lat_rad, drive.origin_lon_rad
    n0, e0 = sensors.geodetic_to_local(drive.gps[100].lat_rad, drive.gps[100].lon_rad, lat0, lon0)  # type: ignore[arg-type]
    assert n0 == pytest.approx(err[100, 0], abs=0.01)
    assert e0 == pytest.approx(err[100, 1], abs=0.01)


def test_compass_is_magnetic_with_one_degree_accuracy() -> None:
    traj = paper_drive(4)
    drive = sensors.simulate_drive(traj, seed=4, declination_deg=17.183)
    t = (np.array([c.stamp.time_ns for c in drive.compass]) - traj.start_utc_ns) / NS
    true = traj.sample(t).heading_rad
    magnetic = np.array([c.heading_rad for c in drive.compass])
    # declination applied inversely: magnetic + declination = true
    diff = np.degrees(np.angle(np.exp(1j * (magnetic + math.radians(17.183) - true))))
    assert abs(np.mean(diff)) < 0.5
    assert 0.5 < np.sqrt(np.mean(diff**2)) < 1.2
    tenths = np.degrees(magnetic) * 10
    np.testing.assert_allclose(tenths, np.round(tenths), atol=1e-6)
    # the default declination comes from the WMM for the origin and date (Calgary: ~13 deg E)
    default = sensors.simulate_drive(static_trajectory(5.0), seed=1)
    assert 10.0 < math.degrees(default.declination_rad) < 17.0


def test_host_clock_drift_steps_and_pps() -> None:
    clock = HostClock(utc0_ns=10 * NS, host0_ns=5 * NS, drift_ppm=50.0)
    assert clock.host_ns(10 * NS + 1000 * NS) - clock.host_ns(10 * NS) == 1000 * NS + 50_000_000
    for utc in (10 * NS, 77 * NS + 123, 5000 * NS):
        assert abs(clock.utc_ns(clock.host_ns(utc)) - utc) <= 1
    stepped = replace(clock, steps=(ClockStep(at_utc_ns=100 * NS, step_ns=2_000_000),))
    assert stepped.host_ns(101 * NS) - clock.host_ns(101 * NS) == 2_000_000
    assert abs(stepped.utc_ns(stepped.host_ns(150 * NS)) - 150 * NS) <= 1

    rng = np.random.default_rng(0)
    model = PpsModel(jitter_ns=5_000.0, latency_ns=0, pauses=((100.0, 160.0),))
    edges = pps_edges(clock, 10 * NS, 610 * NS, model, rng)
    assert len(edges) == 601 - 60
    assert [e.sequence for e in edges] == list(range(1, len(edges) + 1))
    # a line fit of host time against the edge's second recovers the drift
    seconds = np.array([round(clock.utc_ns(e.host_ns) / NS) for e in edges], dtype=np.float64)
    host = np.array([e.host_ns for e in edges], dtype=np.float64)
    slope, _ = np.polyfit(seconds - seconds[0], host - host[0], 1)
    assert (slope / NS - 1.0) * 1e6 == pytest.approx(50.0, abs=0.1)
    resid = host - np.polyval(np.polyfit(seconds, host, 1), seconds)
    assert np.std(resid) == pytest.approx(5_000.0 * 1.00005, rel=0.1)


def test_body_motion_tilts_the_sensors_and_leaks_gravity() -> None:
    traj = paper_drive(2, duration_s=120.0, static_start_s=5.0)
    ideal = SensorModel(axes={})  # no sensor errors: the true specific force and rate
    level = sensors.simulate_drive(traj, ideal, seed=2, quantisation=None, earth_rate=False)
    tilted = sensors.simulate_drive(
        traj, ideal, seed=2, quantisation=None, earth_rate=False, body_motion=sensors.BodyMotion()
    )

    def f(drive: sensors.SimulatedDrive) -> np.ndarray:
        return np.array([[s.accel_x, s.accel_y, s.accel_z] for s in drive.imu])

    a, b = f(level), f(tilted)
    # a rotation of the same specific force: same magnitude, different axes
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1), rtol=1e-12)
    leak = b[:, 1] - a[:, 1]
    assert 0.005 < np.max(np.abs(leak)) < 0.5  # tens of mg at most
    # the body rolls out of the turn: more lateral specific force felt, not less
    lateral = a[:, 1]
    turning = np.abs(lateral) > 1.0
    assert np.mean(np.sign(leak[turning]) == np.sign(lateral[turning])) > 0.9
    # standing on the lot's slope at the start: gravity on the horizontal axes
    still = slice(0, 80)
    tilt = np.hypot(b[still, 0], b[still, 1]) / 9.808
    assert 0.0005 < np.mean(tilt) < 0.02
    # the compass reports the same tilt (its pitch and roll, to its noise)
    c_level = np.array([c.pitch_rad for c in level.compass])
    c_tilted = np.array([c.pitch_rad for c in tilted.compass])
    assert np.std(c_tilted - c_level) > 0.0
    gyro = np.array([s.gyro_z for s in tilted.imu]) - np.array([s.gyro_z for s in level.imu])
    assert np.max(np.abs(gyro)) < math.radians(0.5)  # the yaw rate barely changes


def test_pps_stops_with_the_fix_unless_asked_to_go_on() -> None:
    traj = paper_drive(1, duration_s=60.0, static_start_s=5.0)
    gated = sensors.simulate_drive(traj, seed=1, gps_outages=((20.0, 30.0),))
    free = sensors.simulate_drive(
        traj, seed=1, gps_outages=((20.0, 30.0),), pps_during_outages=True
    )
    assert len(free.pps) - len(gated.pps) == 10
    seconds = [(gated.clock.utc_ns(e.host_ns) - traj.start_utc_ns) / NS for e in gated.pps]
    assert not any(20.0 <= round(s) < 30.0 for s in seconds)
    assert [e.sequence for e in gated.pps] == list(range(1, len(gated.pps) + 1))


def test_kind_override_switches_the_axes_that_can() -> None:
    model = load_default()
    traj = static_trajectory(600.0, rate_hz=20.0)
    gm = sensors.simulate_drive(traj, model, seed=3, kind_override="gauss-markov")
    own = sensors.simulate_drive(traj, model, seed=3)
    # accel_x has GM parameters: its correlated part changes; accel_z (random constant) keeps
    assert not np.allclose(gm.imu_errors["accel_x"], own.imu_errors["accel_x"])
    z = gm.imu_errors["accel_z"]
    assert np.std(z) == pytest.approx(model.axis("accel_z").noise_density * math.sqrt(20), rel=0.05)
    with pytest.raises(ValueError, match="kind_override"):
        sensors.simulate_drive(traj, model, seed=3, kind_override="pink")
