"""A covariance that stays positive definite, and divergence caught and reset."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fusion import kalman, models, stage
from fusion.config import FilterConfig
from fusion.integrity import NisWindow
from fusion.navigator import Navigator, Phase
from fusion.pose import Integrity, Pose
from replay.sim.sensors import SimulatedDrive, simulate_drive
from replay.sim.trajectory import paper_drive, static_trajectory

SM = models.load_default("rga300ca-paper")


def assert_spd(P: np.ndarray) -> None:
    assert np.isfinite(P).all()
    assert float(np.abs(P - P.T).max()) <= 1e-12 * float(np.abs(P).max())  # round-off only
    assert float(np.linalg.eigvalsh(P).min()) > 0.0


def config(drive: SimulatedDrive, **kw: object) -> FilterConfig:
    base = FilterConfig(
        model_set="full",
        declination_deg=math.degrees(drive.declination_rad),
        init_static_s=20.0,
    )
    return replace(base, **kw)  # type: ignore[arg-type]


def finite(pose: Pose) -> bool:
    return all(
        math.isfinite(v)
        for v in (pose.north_m, pose.east_m, pose.vel_n, pose.vel_e, pose.sigma_north_m,
                  pose.sigma_east_m, pose.sigma_vel_n, pose.sigma_heading_rad)
    )  # fmt: skip


@pytest.fixture(scope="module")
def rtk_drive() -> SimulatedDrive:
    # 10 Hz fixes with a 1 cm sigma, and a 120 s outage in the middle
    return simulate_drive(
        paper_drive(5, duration_s=400, static_start_s=30),
        SM,
        seed=5,
        gps_rate_hz=10.0,
        gps_outages=[(150.0, 270.0)],
    )


def test_covariance_stays_spd_with_1_cm_fixes_at_10_hz_and_a_long_outage(
    rtk_drive: SimulatedDrive,
) -> None:
    cfg = config(rtk_drive, gps_position_sigma_m=0.01, gps_position_sigma_floor_m=0.01)
    nav = Navigator(cfg, SM)
    checked = 0
    for i, record in enumerate(stage.merge(rtk_drive.imu, rtk_drive.gps, rtk_drive.compass)):
        if hasattr(record, "accel_x"):
            nav.predict(record)  # type: ignore[arg-type]
        elif hasattr(record, "fix_mode") or hasattr(record, "heading_rad"):
            nav.update(record)  # type: ignore[arg-type]
        if i % 50 == 0 and nav.P.size:
            assert_spd(nav.P)
            assert_spd(nav.covariance)
            checked += 1
        pose = nav.pose()
        assert pose is None or finite(pose)
    assert checked > 100 and nav.phase is Phase.RUNNING
    assert nav.covariance_repairs == 0  # Joseph form and symmetric propagation sufficed


def test_covariance_stays_spd_through_an_hour_of_standstill() -> None:
    drive = simulate_drive(static_trajectory(3600.0, rate_hz=10.0), SM, seed=2, imu_rate_hz=10.0)
    nav = Navigator(config(drive, init_static_s=10.0), SM)
    for record in stage.merge(drive.imu, drive.gps, drive.compass):
        if hasattr(record, "accel_x"):
            nav.predict(record)  # type: ignore[arg-type]
        else:
            nav.update(record)  # type: ignore[arg-type]
    assert_spd(nav.P)
    pose = nav.pose()
    assert pose is not None and finite(pose) and pose.integrity is Integrity.OK
    assert not nav.resets


def test_update_keeps_float64_round_off_positive_definite() -> None:
    # variances 1e6 m^2 next to 1e-10: the textbook (I - KH) P loses definiteness here
    rng = np.random.default_rng(1)
    dim = 9
    P = np.diag([1e6, 1e6, 1e2, 1e2, 1.0, 1e-10, 1e-10, 1e-8, 1e-8])
    H = np.zeros((2, dim))
    H[0, 0] = H[1, 1] = 1.0
    R = np.eye(2) * 1e-4  # 1 cm
    for _ in range(2000):
        z = rng.normal(size=2) * 0.01
        _, P = kalman.update(P, z, H, R, kalman.innovation(P, H, R))
        phi = np.eye(dim)
        phi[0, 2] = phi[1, 3] = 0.1
        P = kalman.propagate(P, phi, np.eye(dim) * 1e-12)
        assert kalman.is_positive_definite(P)


def test_nearest_positive_definite_repairs_an_indefinite_matrix() -> None:
    P = np.array([[1.0, 2.0], [2.0, 1.0]])  # eigenvalues 3 and -1
    assert not kalman.is_positive_definite(P)
    fixed = kalman.nearest_positive_definite(P)
    assert kalman.is_positive_definite(fixed)
    assert not kalman.is_positive_definite(np.array([[math.nan]]))


def test_nis_window_flags_inconsistency_only_when_full() -> None:
    window = NisWindow(5, 0.999)
    for _ in range(4):
        window.add(100.0, 2)
    assert not window.inconsistent and window.ratio == pytest.approx(50.0)
    window.add(100.0, 2)
    assert window.inconsistent
    window.clear()
    for _ in range(5):
        window.add(2.0, 2)
    assert not window.inconsistent and window.ratio == 1.0


@pytest.fixture(scope="module")
def city_drive() -> SimulatedDrive:
    return simulate_drive(paper_drive(7, duration_s=300, static_start_s=30), SM, seed=7)


def run_with(drive: SimulatedDrive, nav: Navigator, at_s: float, spoil: object) -> list[Pose]:
    """The drive through ``nav``, with ``spoil(nav)`` called once at ``at_s``."""
    poses: list[Pose] = []
    start = drive.imu[0].stamp.time_ns or 0
    spoiled = False
    for record in stage.merge(drive.imu, drive.gps, drive.compass):
        if hasattr(record, "accel_x"):
            nav.predict(record)  # type: ignore[arg-type]
            t = (record.stamp.time_ns - start) * 1e-9  # type: ignore[attr-defined]
            if not spoiled and t >= at_s:
                spoil(nav)  # type: ignore[operator]
                spoiled = True
            pose = nav.pose()
            if pose is not None:
                assert finite(pose)
                poses.append(pose)
        else:
            nav.update(record)  # type: ignore[arg-type]
    return poses


def errors_after(drive: SimulatedDrive, poses: list[Pose], from_s: float) -> np.ndarray:
    from replay.metrics import pose_track, position_errors, truth_track

    e = position_errors(pose_track(poses), truth_track(drive.truth))
    keep = e.time_s >= from_s
    return np.asarray(np.hypot(e.north_m[keep], e.east_m[keep]))


def test_a_runaway_velocity_and_heading_are_reset_to_gps(city_drive: SimulatedDrive) -> None:
    def spoil(nav: Navigator) -> None:  # the estimate has run off, P still claims little
        nav.vn += 40.0
        nav.psi += 2.0
        nav.n += 300.0

    nav = Navigator(config(city_drive), SM)
    poses = run_with(city_drive, nav, 120.0, spoil)
    assert sum(nav.resets.values()) >= 1, nav.resets  # the ladder: bias resets, then full
    assert nav.last_reset is not None
    states = {p.integrity for p in poses if p.time_ns > poses[0].time_ns + 90e9}
    assert states & {Integrity.RESET, Integrity.INVALID}
    assert float(errors_after(city_drive, poses, 150.0).max()) < 10.0  # back on the road


def test_a_speed_no_car_reaches_reinitialises_the_filter(city_drive: SimulatedDrive) -> None:
    def spoil(nav: Navigator) -> None:
        nav.vn = 1e11

    nav = Navigator(config(city_drive), SM)
    poses = run_with(city_drive, nav, 120.0, spoil)
    assert nav.resets["full"] == 1 and nav.last_reset == "full: speed"
    assert any(p.integrity is Integrity.INVALID for p in poses)
    assert nav.phase is Phase.RUNNING  # started again from the GPS course
    assert float(errors_after(city_drive, poses, 160.0).max()) < 10.0


def test_a_nan_in_the_covariance_reinitialises_the_filter(city_drive: SimulatedDrive) -> None:
    def spoil(nav: Navigator) -> None:
        nav.P[2, 2] = math.nan

    nav = Navigator(config(city_drive), SM)
    poses = run_with(city_drive, nav, 120.0, spoil)
    assert nav.resets["full"] == 1
    assert nav.phase is Phase.RUNNING
    assert float(errors_after(city_drive, poses, 160.0).max()) < 10.0


def test_a_bias_estimate_beyond_any_mems_part_is_reset(city_drive: SimulatedDrive) -> None:
    def spoil(nav: Navigator) -> None:
        nav._xb[nav._bias_at[0]] = 5.0  # m/s^2 of accelerometer bias
        nav._refresh_biases()

    nav = Navigator(config(city_drive), SM)
    run_with(city_drive, nav, 120.0, spoil)
    assert nav.resets["bias"] >= 1


def test_a_tilt_no_road_has_reinitialises_to_the_start_levelling(
    city_drive: SimulatedDrive,
) -> None:
    levelled: list[float] = []

    def spoil(nav: Navigator) -> None:
        levelled.append(nav.pitch)
        nav.pitch = 1.0  # 57 deg

    nav = Navigator(config(city_drive), SM)
    poses = run_with(city_drive, nav, 120.0, spoil)
    assert nav.resets["full"] == 1 and nav.last_reset == "full: tilt"
    assert nav.pitch == levelled[0]
    assert float(errors_after(city_drive, poses, 160.0).max()) < 10.0
