"""Navigator on simulated drives: model sets, API, config table, stage.run, smoother."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest

from bench import filter_consistency
from drivers.records import ImuSample, ImuVariant, Stamp
from drivers.tables import ConfigError
from fusion import models, smoother, stage
from fusion.config import FilterConfig, from_filter_table
from fusion.magnetic import MagneticModelError
from fusion.navigator import Navigator, Phase
from fusion.pose import Pose
from replay.sim.sensors import SimulatedDrive, simulate_drive
from replay.sim.trajectory import paper_drive

SM = models.load_default("rga300ca-paper")


@pytest.fixture(scope="module")
def drive() -> SimulatedDrive:
    return simulate_drive(paper_drive(5, duration_s=150, static_start_s=30), SM, seed=5)


def horizontal_rms(poses: list[Pose], drive: SimulatedDrive) -> float:
    return filter_consistency.horizontal_rms(poses, drive.truth)


def config(drive: SimulatedDrive, model_set: str, **kw: object) -> FilterConfig:
    base = FilterConfig(
        model_set=model_set,  # type: ignore[arg-type]
        declination_deg=math.degrees(drive.declination_rad),
        init_static_s=20.0,
    )
    return replace(base, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("model_set", "states"), [("paper-rc", 8), ("paper-gm", 8), ("paper-ar", 14), ("full", 14)]
)
def test_model_sets_navigate_with_gps(drive: SimulatedDrive, model_set: str, states: int) -> None:
    cfg = config(drive, model_set)
    nav = Navigator(cfg, SM)
    poses = stage.run(stage.merge(drive.imu, drive.gps, drive.compass), cfg, SM, navigator=nav)
    assert nav.phase is Phase.RUNNING and nav.dim == states
    assert nav.state.shape == (states,) and nav.covariance.shape == (states, states)
    assert len(nav.state_names()) == states
    assert np.all(np.linalg.eigvalsh(nav.covariance) > 0)
    # GPS-9543-like errors (~5 m horizontal RMS, time-correlated): about as good as the GPS
    gps_rms = math.sqrt(float(np.mean(np.sum(drive.gps_errors_ne_m**2, axis=1))))
    assert horizontal_rms(poses, drive) < 1.25 * gps_rms
    assert poses[-1].model_set == model_set and poses[-1].gps_age_s is not None


def test_withheld_gps_coasts_and_aids_help(drive: SimulatedDrive) -> None:
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    nav = Navigator(config(drive, "paper-ar"), SM)
    coast = stage.run(records, nav.config, SM, gps_interval_s=60, navigator=nav)
    used = [r for r in nav.nis_log if r.kind == "gps-position"]
    running_s = (coast[-1].time_ns - coast[0].time_ns) / 1e9
    assert len(used) <= running_s / 60 + 2
    full = stage.run(records, config(drive, "full"), SM, gps_interval_s=60)
    assert horizontal_rms(full, drive) < horizontal_rms(coast, drive)


def test_smoother_beats_filter_with_sparse_gps(drive: SimulatedDrive) -> None:
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    cfg = config(drive, "paper-ar")
    filtered = stage.run(records, cfg, SM, gps_interval_s=10)
    smoothed = smoother.run(records, cfg, SM, gps_interval_s=10)
    assert horizontal_rms(smoothed, drive) < horizontal_rms(filtered, drive)


def test_covariance_decimation_changes_little(drive: SimulatedDrive) -> None:
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    every = stage.run(records, config(drive, "paper-ar"), SM, gps_interval_s=10)
    fifth = stage.run(records, config(drive, "paper-ar", covariance_every_n=5), SM, 10)
    a = np.array([(p.north_m, p.east_m) for p in every])
    b = np.array([(p.north_m, p.east_m) for p in fifth])
    assert np.max(np.abs(a - b)) < 2.0


def test_config_table_is_strict() -> None:
    cfg = from_filter_table(
        {"model_set": "paper-gm", "declination_deg": 17.183, "standstill": {"factor": 3}}
    )
    assert cfg.model_set == "paper-gm" and cfg.standstill.factor == 3.0
    with pytest.raises(ConfigError, match=r"filter\.model_set"):
        from_filter_table({"model_set": "kalman"})
    with pytest.raises(ConfigError, match=r"filter\.nope"):
        from_filter_table({"nope": 1})
    with pytest.raises(ConfigError, match="mounting"):
        from_filter_table({"mounting_rpy_deg": [1.0]})


def test_records_need_measurement_time() -> None:
    nav = Navigator(FilterConfig(), SM)
    with pytest.raises(ValueError, match="time_ns"):
        nav.predict(ImuSample(stamp=Stamp(arrival_ns=1), variant=ImuVariant.SIMULATED))
    assert nav.pose() is None


def test_covariance_at_any_time_matches_a_flush(drive: SimulatedDrive) -> None:
    cfg = config(drive, "paper-ar", covariance_every_n=10)
    nav = Navigator(cfg, SM)
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    stage.run(records[:2500], cfg, SM, navigator=nav)
    assert nav.phase is Phase.RUNNING and nav._win_count > 0
    on_the_fly = nav.covariance
    nav._flush()  # what the next window boundary would commit
    np.testing.assert_allclose(on_the_fly, nav.P, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("model_set", ["paper-rc", "paper-gm", "paper-ar"])
def test_heading_noise_does_not_depend_on_how_windows_fall(
    drive: SimulatedDrive, model_set: str
) -> None:
    """White yaw-rate noise integrates to ARW^2 t in the heading, however the covariance
    windows are cut (every update closes one, so their lengths vary). Eq. (16)'s coupling
    of a white state drew it a window late with the previous window's 1/T: 8x the heading
    noise for windows of 1 and 9 samples."""
    cfg = config(drive, model_set, covariance_every_n=10_000)
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    started = Navigator(cfg, SM)
    stage.run(records[:2500], cfg, SM, navigator=started)
    assert started.phase is Phase.RUNNING
    after = [r for r in drive.imu if r.stamp.time_ns > (started.time_ns or 0)][:400]
    growth = []
    for pattern in ([10], [1, 9], [1, 99], [7, 3, 13]):
        nav = copy.deepcopy(started)
        nav._flush()
        before = nav.P[4, 4]
        cut, k = 0, 0
        while cut < len(after):
            for sample in after[cut : cut + pattern[k % len(pattern)]]:
                nav.predict(sample)
            cut += pattern[k % len(pattern)]
            k += 1
            nav._flush()
        growth.append(nav.P[4, 4] - before)
    # the heading also takes the bias states' growth (for GM, AR: identical across patterns
    # to far below 1 %), so all patterns agree closely
    np.testing.assert_allclose(growth, growth[0], rtol=2e-3)


@pytest.mark.parametrize("model_set", ["paper-ar", "full"])
@pytest.mark.parametrize("gap_s", [2.0, 10.0])
def test_a_gap_in_the_imu_stream_is_coasted_through(
    drive: SimulatedDrive, model_set: str, gap_s: float
) -> None:
    # IMU samples lost for seconds while driving (a stalled adapter): the filter coasts,
    # leaves out the fixes it cannot reach, and the fixes after the gap pull it back. A
    # 10 s gap crashed `full` (fixes refused, P re-scaled at each, until it overflowed).
    cut_from = drive.imu[0].stamp.time_ns + round(90e9)  # driving (static for 30 s)
    cut_to = cut_from + round(gap_s * 1e9)
    imu = [s for s in drive.imu if not cut_from <= (s.stamp.time_ns or 0) < cut_to]
    cfg = config(drive, model_set)
    nav = Navigator(cfg, SM)
    poses = stage.run(stage.merge(imu, drive.gps, drive.compass), cfg, SM, navigator=nav)
    assert nav.imu_gaps == 1
    assert nav.ahead_of_imu >= gap_s - 1.5  # the fixes inside the gap, at 1 Hz
    assert np.all(np.linalg.eigvalsh(nav.covariance) > 0)
    after = [p for p in poses if p.time_ns > cut_to + round(10e9)]
    assert after and all(math.isfinite(p.north_m) and math.isfinite(p.east_m) for p in after)
    gps_rms = math.sqrt(float(np.mean(np.sum(drive.gps_errors_ne_m**2, axis=1))))
    assert horizontal_rms(after, drive) < 1.5 * gps_rms  # back to the GPS's accuracy


@pytest.mark.parametrize("rate_hz", [10.0, 15.0])
def test_the_standstill_aids_work_at_low_imu_rates(rate_hz: float) -> None:
    # the detector's reference spreads were measured only from windows of > 10 samples:
    # at 10 Hz never, at the paper's 20 Hz only with an IMU clock a little fast
    traj = paper_drive(5, duration_s=150, static_start_s=30)
    slow = simulate_drive(traj, SM, seed=5, imu_rate_hz=rate_hz)
    cfg = config(slow, "full")
    nav = Navigator(cfg, SM)
    stage.run(stage.merge(slow.imu, slow.gps, slow.compass), cfg, SM, navigator=nav)
    kinds = {r.kind for r in nav.nis_log}
    assert {"zupt", "zaru"} <= kinds


def test_a_fix_given_twice_is_applied_once(drive: SimulatedDrive) -> None:
    # the same epoch from NMEA and SiRF on one receiver: applied twice, it halved R
    cfg = config(drive, "paper-ar")
    once, twice = Navigator(cfg, SM), Navigator(cfg, SM)
    a = stage.run(stage.merge(drive.imu, drive.gps, drive.compass), cfg, SM, navigator=once)
    doubled = [f for fix in drive.gps for f in (fix, fix)]
    b = stage.run(stage.merge(drive.imu, doubled, drive.compass), cfg, SM, navigator=twice)
    assert twice.repeated_fixes >= len(drive.gps) - 40  # those after the start
    assert [(p.north_m, p.sigma_north_m) for p in a] == [(p.north_m, p.sigma_north_m) for p in b]


def test_the_start_position_is_as_uncertain_as_the_fix_it_came_from(drive: SimulatedDrive) -> None:
    cfg = config(drive, "paper-ar", gps_position_sigma_m=3.0)
    nav = Navigator(cfg, SM)
    poses = stage.run(stage.merge(drive.imu, drive.gps, drive.compass), cfg, SM, navigator=nav)
    assert poses[0].sigma_north_m >= 2.9 and poses[0].sigma_east_m >= 2.9  # was 1 m


def test_declination_from_a_magnetic_model_at_the_first_fix(drive: SimulatedDrive) -> None:
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    configured = stage.run(records, config(drive, "paper-gm"), SM)
    asked: list[tuple[float, float]] = []

    def model(lat_deg: float, lon_deg: float, alt_m: float, utc_ns: int) -> float:
        asked.append((lat_deg, lon_deg))
        return math.degrees(drive.declination_rad)

    cfg = config(drive, "paper-gm", declination_deg=None)
    nav = Navigator(cfg, SM, magnetic_model=model)
    from_model = stage.run(records, cfg, SM, navigator=nav)
    assert len(asked) == 1 and abs(asked[0][0] - math.degrees(drive.origin_lat_rad)) < 0.01
    assert from_model[-1].north_m == pytest.approx(configured[-1].north_m, abs=1e-6)
    # no model given: the WMM (the simulator drew its compass with the WMM's declination)
    wmm = Navigator(cfg, SM)
    stage.run(records[:3000], cfg, SM, navigator=wmm)
    assert wmm.declination_error is None
    assert wmm.declination_deg == pytest.approx(math.degrees(drive.declination_rad), abs=1e-3)


@pytest.mark.parametrize("heading_init", ["auto", "compass"])
def test_a_refusing_magnetic_model_costs_the_compass_not_the_gps(
    drive: SimulatedDrive, heading_init: str
) -> None:
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    asked: list[int] = []

    def refusing(lat_deg: float, lon_deg: float, alt_m: float, utc_ns: int) -> float:
        asked.append(utc_ns)
        raise MagneticModelError("2008-07-01 is outside the WMM-2025 life span")

    cfg = config(drive, "paper-gm", declination_deg="wmm", heading_init=heading_init)
    nav = Navigator(cfg, SM, magnetic_model=refusing)
    poses = stage.run(records, cfg, SM, navigator=nav)
    assert len(asked) == 1  # asked once, not at every fix
    assert nav.declination_deg is None and "life span" in (nav.declination_error or "")
    assert not nav.update(drive.compass[-1])  # the compass goes unused
    # the heading from the GPS course instead (even when the compass was asked for)
    assert nav.phase is Phase.RUNNING
    gps_rms = math.sqrt(float(np.mean(np.sum(drive.gps_errors_ne_m**2, axis=1))))
    assert horizontal_rms(poses, drive) < 1.25 * gps_rms


def _moving_start(seed: int) -> SimulatedDrive:
    """A drive that starts moving: 2 s standstill, shorter than any static period."""
    return simulate_drive(
        paper_drive(seed, duration_s=60, static_start_s=2, static_end_s=2), SM, seed=seed
    )


def test_static_initialisation_waits_while_gps_shows_motion() -> None:
    moving = _moving_start(6)
    cfg = FilterConfig(model_set="paper-ar", init_static_s=10.0, init_in_motion=False,
                       declination_deg=math.degrees(moving.declination_rad))  # fmt: skip
    nav = Navigator(cfg, SM)
    poses = stage.run(stage.merge(moving.imu, moving.gps, moving.compass), cfg, SM,
                        navigator=nav)  # fmt: skip
    assert nav.phase is Phase.STATIC_INIT and poses == []


@pytest.mark.parametrize(("seed", "model_set"), [(6, "paper-ar"), (7, "full"), (8, "full")])
def test_a_drive_that_starts_moving_is_initialised_on_the_move(seed: int, model_set: str) -> None:
    moving = _moving_start(seed)
    cfg = FilterConfig(model_set=model_set, declination_deg=math.degrees(moving.declination_rad))
    nav = Navigator(cfg, SM)
    poses = stage.run(stage.merge(moving.imu, moving.gps, moving.compass), cfg, SM,
                        navigator=nav)  # fmt: skip
    fast = [g for g in moving.gps if math.hypot(g.vel_n or 0.0, g.vel_e or 0.0) >= 3.0]
    assert fast[0].stamp.time_ns is not None
    # init_in_motion_s of driving averaged, then the course of the next fast fix: running
    assert nav.phase is Phase.RUNNING and poses
    assert 0 < (poses[0].time_ns - fast[0].stamp.time_ns) * 1e-9 < cfg.init_in_motion_s + 1.0
    # the parking lot is flat: the level, the GPS velocity's change taken out, within 1 deg
    assert abs(nav.roll) < math.radians(1.0) and abs(nav.pitch) < math.radians(1.0)
    assert horizontal_rms(poses, moving) < 10.0  # a static start gives 3-8 m on these drives


def test_the_standstill_aids_work_after_a_start_on_the_move() -> None:
    """No standstill before the start to measure the detector's reference spreads: they come
    from the sensor model (ZUPT and ZARU stayed off for the whole drive before)."""
    drive = simulate_drive(paper_drive(9, duration_s=60, static_start_s=2, static_end_s=10), SM,
                           seed=9)  # fmt: skip
    cfg = FilterConfig(model_set="full", declination_deg=math.degrees(drive.declination_rad))
    nav = Navigator(cfg, SM)
    stage.run(stage.merge(drive.imu, drive.gps, drive.compass), cfg, SM, navigator=nav)
    assert nav.phase is Phase.RUNNING
    used = [r.kind for r in nav.nis_log if r.accepted]
    assert used.count("zupt") > 5 and used.count("zaru") > 5  # over the final 10 s stop
    assert nav.standstill and math.hypot(nav.vn, nav.ve) < 0.05


def test_gps_error_states_make_paper_ar_consistent_with_correlated_gps() -> None:
    """The simulator's low-cost GPS (3.5 m / 60 s GM + 1 m white): taken as white the
    position is over-confident; with the GPS error states it is consistent."""
    white = filter_consistency.run_seeds("paper-ar", range(2), correlated=True)
    states = filter_consistency.run_seeds(
        "paper-ar", range(2), correlated=True,
        gps_error_sigma_m=3.5, gps_error_tau_s=60.0, gps_position_sigma_m=1.0,
        error_states=True,  # the paper's sets take the GPS as white unless told
    )  # fmt: skip
    assert min(white[0][:2]) > 4.0  # NEES north, east
    assert max(states[0][:2]) < 2.5
    assert states[2] < white[2] * 1.1  # and no less accurate


def test_full_is_consistent_with_gps_and_compass_error_states() -> None:
    """full takes the compass's slowly wandering error as white too: heading and position
    over-confident; with both error states every state's NEES is about 1."""
    both = {"gps_error_sigma_m": 3.5, "gps_error_tau_s": 60.0, "gps_position_sigma_m": 1.0,
            "compass_error_sigma_deg": 0.8, "compass_error_tau_s": 30.0,
            "compass_sigma_deg": 0.4}  # fmt: skip
    white = filter_consistency.run_seeds("full", range(4), correlated=True)
    states = filter_consistency.run_seeds("full", range(4), correlated=True, **both)
    assert white[0][4] > 5.0 and max(white[0][:2]) > 5.0  # heading, position
    # a 60 s correlation over 4 x 240 s leaves few independent errors: a loose band
    assert all(0.25 < v < 2.0 for v in states[0])
    assert states[2] < white[2]  # and more accurate


def test_error_states_layout_and_config() -> None:
    cfg = FilterConfig(model_set="full", declination_deg=0.0, gps_error_sigma_m=3.5,
                       compass_error_sigma_deg=0.8)  # fmt: skip
    nav = Navigator(cfg, SM)
    nav._layout(three_axis=False)
    assert nav.state_names()[-3:] == ["b_gps_north", "b_gps_east", "b_compass"]
    plain = Navigator(replace(cfg, gps_error_sigma_m=None, compass_error_sigma_deg=None), SM)
    plain._layout(three_axis=False)
    assert nav.dim == plain.dim + 3
    for off in (replace(cfg, error_states=False), replace(cfg, model_set="paper-ar")):
        unused = Navigator(off, SM)  # values configured, states not used
        unused._layout(three_axis=False)
        assert "b_compass" not in unused.state_names()
    told = Navigator(replace(cfg, model_set="paper-ar", error_states=True), SM)
    told._layout(three_axis=False)
    assert "b_gps_north" in told.state_names()
    P = nav._initial_covariance()
    gn, ge, c = nav.dim - 3, nav.dim - 2, nav.dim - 1
    assert P[gn, gn] == P[ge, ge] == pytest.approx(3.5**2)
    assert P[c, c] == pytest.approx(math.radians(0.8) ** 2)
    # the position came from a fix: its error is minus the fix's correlated error
    assert P[0, gn] == P[gn, 0] == pytest.approx(-(3.5**2))
    assert P[0, 0] == pytest.approx(plain._initial_covariance()[0, 0] + 3.5**2)
    np.linalg.cholesky(P)  # still a covariance
    with pytest.raises(ValueError, match="gps_error"):
        FilterConfig(gps_error_sigma_m=0.0)
    with pytest.raises(ValueError, match="compass_error"):
        FilterConfig(compass_error_sigma_deg=-1.0)


def test_a_window_of_driving_is_never_taken_for_a_static_period() -> None:
    moving = simulate_drive(paper_drive(7, duration_s=60, static_start_s=0.2), SM, seed=7)
    # a static period shorter than the window of driving: the window still decides
    cfg = FilterConfig(model_set="full", init_static_s=1.0, init_in_motion_s=5.0,
                       declination_deg=math.degrees(moving.declination_rad))  # fmt: skip
    nav = Navigator(cfg, SM)
    poses = stage.run(stage.merge(moving.imu, moving.gps, moving.compass), cfg, SM,
                        navigator=nav)  # fmt: skip
    fast = next(g for g in moving.gps if math.hypot(g.vel_n or 0.0, g.vel_e or 0.0) >= 3.0)
    assert fast.stamp.time_ns is not None and poses
    assert nav.b_gz0 == 0.0  # levelled by the window (a static levelling sets the mean rate)
    assert (poses[0].time_ns - fast.stamp.time_ns) * 1e-9 >= 5.0
