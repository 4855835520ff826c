"""The simulated trajectories are dynamically consistent and look like the paper's drive."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drivers.tables import ConfigError
from replay.sim import trajectory as tr


def _integrate(y: np.ndarray, dt: float, y0: float) -> np.ndarray:
    out = np.empty_like(y)
    out[0] = y0
    out[1:] = y0 + np.cumsum(0.5 * (y[1:] + y[:-1]) * dt)
    return out


@pytest.mark.parametrize("seed", [0, 7])
def test_integrating_rates_and_accelerations_reproduces_the_trajectory(seed: int) -> None:
    traj = tr.paper_drive(seed)
    g = traj.grid
    dt = 1.0 / traj.rate_hz
    heading = _integrate(g.yaw_rate_rps, dt, float(g.heading_rad[0]))
    speed = _integrate(g.accel_fwd_mps2, dt, 0.0)
    north = _integrate(speed * np.cos(heading), dt, 0.0)
    east = _integrate(speed * np.sin(heading), dt, 0.0)
    assert np.max(np.abs(np.degrees(heading - g.heading_rad))) < 0.5
    assert np.max(np.abs(speed - g.speed_mps)) < 0.05
    # dead reckoning from the derivatives alone over ~11 minutes stays on the route
    assert np.max(np.hypot(north - g.north_m, east - g.east_m)) < 3.0
    # velocity is the derivative of position; lateral acceleration = yaw rate x speed
    vn = np.gradient(g.north_m, dt)
    assert np.percentile(np.abs(vn - g.vel_n), 99) < 0.02
    np.testing.assert_allclose(g.accel_lat_mps2, g.yaw_rate_rps * g.speed_mps, atol=1e-12)


def test_paper_drive_matches_the_papers_description() -> None:
    for seed in range(10):
        traj = tr.paper_drive(seed)
        g = traj.grid
        ((t0, t1),) = traj.moving_intervals_s
        assert t0 == pytest.approx(60.0)  # static period first
        assert np.all(g.speed_mps[g.t_s < t0] == 0.0)
        assert 540.0 < t1 - t0 < 700.0  # about ten minutes of driving
        moving = g.speed_mps > 0.5
        assert 27.0 < g.speed_mps.max() * 3.6 <= 31.0
        assert 10.0 < np.median(g.speed_mps[moving]) * 3.6 < 30.0
        # the corners are driven slowly: yaw rate above 10 deg/s only below 15 km/h
        turning = np.abs(np.degrees(g.yaw_rate_rps)) > 10.0
        assert np.all(g.speed_mps[turning] * 3.6 < 15.0)
        # six major turns per lap, several laps: the heading changes by many quarter turns
        turns = np.degrees(g.heading_rad[-1] - g.heading_rad[0])
        assert turns > 4 * 360.0 - 90
        # flat parking lot: stays within a few hundred metres of the start
        assert np.max(np.hypot(g.north_m, g.east_m)) < 300.0
        assert abs(g.accel_lat_mps2).max() < 3.0
        assert abs(g.accel_fwd_mps2).max() < 2.0


def test_seeds_give_different_but_reproducible_drives() -> None:
    a = tr.paper_drive(3).grid
    b = tr.paper_drive(3).grid
    c = tr.paper_drive(4).grid
    np.testing.assert_array_equal(a.north_m, b.north_m)
    assert len(a.t_s) != len(c.t_s) or not np.array_equal(a.north_m, c.north_m)


def test_route_from_toml_segments_and_waypoints() -> None:
    text = """
[route]
name = "test"
static_start_s = 5.0
static_end_s = 2.0
wander_m = 0.0
[[route.segment]]
kind = "straight"
length_m = 100.0
speed_kmh = 36.0
[[route.segment]]
kind = "turn"
angle_deg = 90.0
radius_m = 10.0
[[route.segment]]
kind = "stop"
duration_s = 4.0
[[route.segment]]
kind = "straight"
length_m = 50.0
"""
    traj = tr.build_trajectory(tr.route_from_toml(text))
    g = traj.grid
    assert len(traj.moving_intervals_s) == 2
    assert traj.moving_intervals_s[1][0] - traj.moving_intervals_s[0][1] == pytest.approx(4.0)
    assert math.degrees(g.heading_rad[-1]) == pytest.approx(90.0, abs=0.01)
    assert g.speed_mps.max() == pytest.approx(10.0, abs=0.05)
    # straight 100 m north, quarter turn right, 50 m east
    footprint = tr.turn_footprint(90.0, 10.0)
    assert g.north_m[-1] == pytest.approx(100.0 + footprint[0], abs=0.2)
    assert g.east_m[-1] == pytest.approx(50.0 + footprint[1], abs=0.2)

    square = """
[route]
wander_m = 0.0
laps = 2
[route.waypoints]
north_m = [0.0, 100.0, 100.0, 0.0]
east_m = [0.0, 0.0, 100.0, 100.0]
corner_radius_m = 8.0
"""
    traj = tr.build_trajectory(tr.route_from_toml(square))
    g = traj.grid
    # a closed loop comes back to where it started, twice round (8 right turns)
    assert math.degrees(g.heading_rad[-1] - g.heading_rad[0]) == pytest.approx(720.0, abs=0.1)
    assert np.hypot(g.north_m[-1] - g.north_m[0], g.east_m[-1] - g.east_m[0]) < 1.0
    # and passes near the corner points
    assert np.min(np.hypot(g.north_m - 100.0, g.east_m - 100.0)) < 8.0


def test_bad_route_files_name_the_key() -> None:
    with pytest.raises(ConfigError, match=r"route.segment\[0\].lenght_m"):
        tr.route_from_toml('[route]\n[[route.segment]]\nkind = "straight"\nlenght_m = 5\n')
    with pytest.raises(ConfigError, match=r"route.segment\[0\].length_m"):
        tr.route_from_toml('[route]\n[[route.segment]]\nkind = "straight"\n')
    with pytest.raises(ConfigError, match="exactly one"):
        tr.route_from_toml("[route]\n")


def test_named_scenarios() -> None:
    for name in tr.SCENARIOS:
        traj = tr.scenario(name, seed=1)
        assert traj.duration_s > 60.0
    assert np.all(tr.scenario("static").grid.speed_mps == 0.0)
    with pytest.raises(ValueError, match="unknown scenario"):
        tr.scenario("nope")


def test_a_route_file_is_a_scenario(tmp_path: Path) -> None:
    path = tmp_path / "loop.toml"
    path.write_text(
        '[route]\nname = "loop"\nstatic_start_s = 2.0\n'
        "[route.waypoints]\nnorth_m = [0.0, 50.0, 50.0, 0.0]\neast_m = [0.0, 0.0, 50.0, 50.0]\n"
    )
    traj = tr.scenario(str(path), seed=2)
    assert traj.name == "loop"
    assert math.degrees(traj.grid.heading_rad[-1] - traj.grid.heading_rad[0]) == pytest.approx(
        360.0, abs=5.0
    )
