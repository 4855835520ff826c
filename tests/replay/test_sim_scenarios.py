"""The hard scenarios: what each draws, the new sensor faults, and the robustness bench's core."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.bench_robustness import DriveCase, check_drive, longest_run_s, markdown, summarise
from fusion.models import load_default
from replay.sim.imu_errors import EngineVibration
from replay.sim.scenarios import HARD_SCENARIOS, setup, simulate
from replay.sim.sensors import GpsJump, geodetic_to_local, simulate_drive
from replay.sim.trajectory import (
    Route,
    RouteOptions,
    Stop,
    Straight,
    Turn,
    build_trajectory,
    route_from_toml,
)


@pytest.mark.parametrize("name", HARD_SCENARIOS)
def test_every_hard_scenario_is_seeded_and_draws_its_difficulty(name: str) -> None:
    a, b = setup(name, 4), setup(name, 4)
    assert (a.features, a.gps_outages, a.gps_jumps, a.imu_gaps, a.vibration) == (
        b.features, b.gps_outages, b.gps_jumps, b.imu_gaps, b.vibration
    )  # fmt: skip
    assert np.array_equal(a.trajectory.grid.north_m, b.trajectory.grid.north_m)
    assert 100.0 < a.trajectory.duration_s < 600.0
    assert a.imu == "consumer" and a.vibration is not None
    if name == "outages":
        assert all(5.0 <= e - s <= 120.0 for s, e in a.gps_outages) and a.gps_outages
    if name == "multipath":
        assert all(10.0 <= math.hypot(j.north_m, j.east_m) <= 50.0 for j in a.gps_jumps)
        assert all(1 <= j.fixes <= 5 for j in a.gps_jumps) and a.gps_jumps
    if name == "time-offset":
        assert 0.05 <= abs(a.imu_time_offset_s) <= 0.2
    if name == "mounting":
        assert max(abs(x) for x in a.mounting_error_rpy_deg) <= 5.0
    if name == "moving-start":
        assert a.trajectory.grid.speed_mps[0] > 5.0
    if name == "gps-rate":
        assert a.gps_rate_hz in (1.0, 4.0, 5.0, 10.0)


def test_reversing_moves_the_car_backwards_with_consistent_kinematics() -> None:
    route = Route(
        RouteOptions(static_start_s=2.0, static_end_s=2.0, wander_m=0.0, initial_heading_deg=0.0),
        (Straight(30.0, 20.0), Stop(2.0), Straight(10.0, 5.0, reverse=True)),
    )
    traj = build_trajectory(route)
    g = traj.grid
    backwards = g.vel_n < -0.5
    assert backwards.any()
    # north ends 30 - 10 m from the start; speed is never negative, body velocity is
    assert abs(g.north_m[-1] - 20.0) < 0.5 and np.all(g.speed_mps >= 0)
    # integrating the body-x acceleration gives the signed forward speed
    forward = np.cumsum(g.accel_fwd_mps2) / traj.rate_hz
    assert np.max(np.abs(forward - g.vel_n)) < 0.1


def test_a_three_point_turn_ends_facing_the_other_way() -> None:
    route = Route(
        RouteOptions(static_start_s=1.0, static_end_s=1.0, wander_m=0.0),
        (Turn(90.0, 5.0, 6.0), Stop(1.0), Turn(60.0, 5.0, 5.0, reverse=True), Stop(1.0),
         Turn(30.0, 5.0, 6.0)),
    )  # fmt: skip
    traj = build_trajectory(route)
    assert abs(math.degrees(traj.grid.heading_rad[-1]) - 180.0) < 2.0
    assert np.min(traj.grid.vel_e) < -0.5 or np.min(traj.grid.vel_n) < -0.5  # backed up


def test_vibration_is_aliased_engine_noise_of_the_stated_size() -> None:
    traj = build_trajectory(Route(RouteOptions(static_start_s=60.0), (Straight(50.0),)))
    vib = EngineVibration(idle_accel_mg=20.0, idle_gyro_xy_dps=2.0)
    quiet = simulate_drive(traj, load_default("icm45686-drive0708"), 1, imu_rate_hz=100.0,
                           gyro_xy=True, quantisation=None)  # fmt: skip
    shaken = simulate_drive(traj, load_default("icm45686-drive0708"), 1, imu_rate_hz=100.0,
                            gyro_xy=True, quantisation=None, imu_error_terms=(vib,))  # fmt: skip
    still = np.array([s.stamp.time_ns for s in shaken.imu]) < traj.start_utc_ns + 50 * 10**9
    ax = np.array([s.accel_x for s in shaken.imu])[still]
    ax0 = np.array([s.accel_x for s in quiet.imu])[still]
    gx = np.array([s.gyro_x for s in shaken.imu])[still]
    # the model's own white noise is already 10 mg at 100 Hz; 20 mg of idle on top
    assert np.std(ax0) / 9.80665e-3 < 12.0
    assert 19.0 < np.std(ax) / 9.80665e-3 < 27.0
    assert 1.5 < math.degrees(float(np.std(gx))) < 3.0
    # the 30 Hz firing frequency is in the 100 Hz record, not smeared into white noise
    spectrum = np.abs(np.fft.rfft(ax - ax.mean())) ** 2
    freq = np.fft.rfftfreq(len(ax), 0.01)
    assert 25.0 < freq[np.argmax(spectrum)] < 35.0


def test_time_offset_mounting_gaps_repeats_and_jumps_reach_the_records() -> None:
    traj = build_trajectory(Route(RouteOptions(static_start_s=10.0), (Straight(200.0),)))
    model = load_default("icm45686-drive0708")
    base = simulate_drive(traj, model, 2, imu_rate_hz=100.0, gyro_xy=True)
    hard = simulate_drive(
        traj, model, 2, imu_rate_hz=100.0, gyro_xy=True, imu_time_offset_s=0.15,
        imu_gaps=((20.0, 21.5),), imu_repeat_share=0.05, mounting_error_rpy_deg=(0.0, 5.0, 0.0),
        gps_jumps=(GpsJump(15.0, 3, 30.0, 0.0),),
    )  # fmt: skip
    t = np.array([s.stamp.time_ns for s in hard.imu]) - traj.start_utc_ns
    assert abs(t[0] / 1e9 - (0.013 + 0.15)) < 1e-6
    assert not np.any((t > 20.2e9) & (t < 21.6e9))  # the gap (stamps 0.15 s late)
    ax = np.array([s.accel_x for s in hard.imu])
    assert 0.02 < np.mean(ax[1:] == ax[:-1]) < 0.09  # repeated samples
    # 5 deg of pitch misalignment: gravity in the x accelerometer at standstill
    assert abs(np.mean(ax[:500]) - 9.808 * math.sin(math.radians(5.0))) < 0.05
    north = [
        geodetic_to_local(f.lat_rad, f.lon_rad, hard.origin_lat_rad, hard.origin_lon_rad)[0]
        - geodetic_to_local(g.lat_rad, g.lon_rad, base.origin_lat_rad, base.origin_lon_rad)[0]
        for f, g in zip(hard.gps, base.gps, strict=True)
        if f.lat_rad is not None and g.lat_rad is not None
    ]
    assert sum(abs(d - 30.0) < 5.0 for d in north) == 3


def test_robustness_core_on_three_drives() -> None:
    drive_cases = [
        DriveCase("u-turn", 0, ("paper-gm", "full"), 1.0, 60.0),
        DriveCase("outages", 1, ("paper-gm", "full"), 1.0, 60.0),
        DriveCase("reversing", 2, ("paper-gm", "full"), 1.0, 60.0),
    ]
    verdicts = [v for case in drive_cases for v in check_drive(case)]
    assert len(verdicts) == 6
    assert all(v.exception is None and v.poses > 1000 for v in verdicts)
    summaries = summarise(verdicts, ["paper-gm", "full"])
    assert [s.drives for s in summaries] == [3, 3]
    assert all(0.0 < s.coverage <= 1.0 for s in summaries)
    table = markdown(summaries, 1.0, 1.0)
    assert "| full | 3 |" in table and ("PASS" in table or "FAIL" in table)


def test_longest_run_and_simulated_scenario_records() -> None:
    t = np.arange(0, 30) * 10**9
    bad = np.zeros(30, dtype=bool)
    bad[5:17] = True
    assert longest_run_s(t, bad) == 11.0
    sim = setup("gps-rate", 0, duration_s=40.0)
    drive = simulate(sim, load_default(sim.sensor_model), 0)
    assert all(s.gyro_x is not None for s in drive.imu[:10])
    fixes = [f.stamp.time_ns for f in drive.gps]
    assert abs(np.median(np.diff(fixes)) / 1e9 - 1.0 / sim.gps_rate_hz) < 1e-6
    assert drive.gps[5].sigma_n_m == pytest.approx(0.014)


def test_a_route_file_can_reverse() -> None:
    text = """
[route]
static_start_s = 1.0
wander_m = 0.0
[[route.segment]]
kind = "straight"
length_m = 20.0
[[route.segment]]
kind = "straight"
length_m = 8.0
speed_kmh = 5.0
reverse = true
"""
    route = route_from_toml(text)
    assert route.segments[1] == Straight(8.0, 5.0, reverse=True)
    traj = build_trajectory(route)
    assert abs(traj.grid.north_m[-1] - 12.0) < 0.5 and np.min(traj.grid.vel_n) < -1.0
