"""Named, seeded scenarios: what to drive and with which devices and faults.

A scenario is a :class:`SimSetup`: a trajectory plus everything
:func:`replay.sim.sensors.simulate_drive` and the device ports need.  The basic
scenarios (``paper``, ``static``, ``straight``, ``figure-eight``, a route file) use the
paper's devices (RGA300CA at 20 Hz, a SiRF-class GPS at 1 Hz, the HMR3300) and no faults.

The hard scenarios are built to be as hard as the road (issue 15): a consumer 6-axis IMU
at 100 Hz (TDK ICM-45686 class: the sensor model ``icm45686-drive0708``, sent as
DMU-scaled packets) shaken by the engine (:class:`~replay.sim.imu_errors.EngineVibration`),
mounted a little off (the filter is not told), 2 % stale samples as drive0708-part1's
logger, on hilly streets (2-8 % grades), an RTK receiver at 4 Hz stating cm sigmas (as
drive0708's u-blox X20), no compass; each scenario then adds its own difficulty, with
its sizes drawn per seed:

=============  ===================================================================
name           what it adds
=============  ===================================================================
idle           long idling stops (60-180 s), engine vibration in every axis
stop-and-go    short stops (2-20 s) and pull-aways at 2-2.5 m/s^2
near-stop      slowing to a crawl (1.5-5 km/h over 5-25 m) and driving off again
reversing      reversing (5-20 m) and three-point turns
u-turn         U-turns (radius 5-8 m)
gps-rate       GPS at 1, 4, 5 or 10 Hz
outages        GPS outages of 5-120 s
multipath      position jumps of 10-50 m over 1-5 fixes (with the usual stated sigma)
imu-gaps       IMU gaps of 0.1-2 s
time-offset    IMU stamps 50-200 ms early or late
mounting       mounting errors up to +-5 deg per axis
moving-start   the recording starts while driving at speed
misaligned     mounting errors and an IMU time offset together, with near-stops
city           a mix: every difficulty above drawn at random per seed, SiRF-class
               (5 m) or RTK GPS, with or without the compass
=============  ===================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from fusion.sensor_model import SensorModel
from replay.sim.clock import HostClock
from replay.sim.imu_errors import EngineVibration
from replay.sim.sensors import (
    RTK_GPS,
    BodyMotion,
    GpsJump,
    GpsModel,
    SimulatedDrive,
    simulate_drive,
)
from replay.sim.trajectory import (
    SCENARIOS as BASIC_SCENARIOS,
)
from replay.sim.trajectory import (
    Route,
    RouteOptions,
    Segment,
    Stop,
    Straight,
    Trajectory,
    Turn,
    build_trajectory,
    scenario,
)

HARD_SCENARIOS = (
    "idle",
    "stop-and-go",
    "near-stop",
    "reversing",
    "u-turn",
    "gps-rate",
    "outages",
    "multipath",
    "imu-gaps",
    "time-offset",
    "mounting",
    "moving-start",
    "misaligned",
    "city",
)
# scenarios made of several others' difficulties
_COMBINED = {"misaligned": ("mounting", "time-offset", "near-stop")}
SCENARIOS = (*BASIC_SCENARIOS, *HARD_SCENARIOS)
HARD_DURATION_S = 180.0  # planned length of a hard scenario's drive (stops included)
GPS_RATES_HZ = (1.0, 4.0, 5.0, 10.0)

ImuKind = Literal["rga300ca", "consumer"]


@dataclass(frozen=True, slots=True)
class SimSetup:
    """One scenario for one seed: the trajectory, the devices and their faults."""

    name: str
    trajectory: Trajectory
    imu: ImuKind = "rga300ca"  # rga300ca: yaw gyro only, AA55; consumer: 6 axes, DMU packet
    imu_rate_hz: float = 20.0
    sensor_model: str = "rga300ca-paper"
    gps_model: GpsModel = GpsModel()  # noqa: RUF009 (frozen: one shared default is right)
    gps_rate_hz: float = 1.0
    compass: bool = True
    gps_outages: tuple[tuple[float, float], ...] = ()
    gps_jumps: tuple[GpsJump, ...] = ()
    imu_gaps: tuple[tuple[float, float], ...] = ()
    imu_time_offset_s: float = 0.0
    mounting_error_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vibration: EngineVibration | None = None
    body_motion: BodyMotion | None = None
    imu_repeat_share: float = 0.0
    features: tuple[str, ...] = field(default=())  # which difficulties were drawn


def setup(name: str, seed: int = 0, *, duration_s: float | None = None) -> SimSetup:
    """The scenario ``name`` for ``seed`` (a basic one, a hard one, or a route .toml)."""
    if name not in HARD_SCENARIOS:
        return SimSetup(name=name, trajectory=scenario(name, seed, duration_s=duration_s))
    rng = np.random.default_rng([seed, 15, HARD_SCENARIOS.index(name)])
    if name == "city":
        features = tuple(
            f for f in HARD_SCENARIOS if f not in _COMBINED and f != "city" and rng.random() < 0.4
        )
    else:
        features = _COMBINED.get(name, (name,))
    return _hard(name, features, rng, seed, duration_s or HARD_DURATION_S)


def simulate(
    sim: SimSetup,
    sensor_model: SensorModel,
    seed: int,
    *,
    clock: HostClock | None = None,
    imu_rate_hz: float | None = None,
    gps_rate_hz: float | None = None,
    extra_outages: tuple[tuple[float, float], ...] = (),
    body_motion: BodyMotion | None = None,
) -> SimulatedDrive:
    """The devices' records of ``sim`` (arguments given here override the scenario's)."""
    return simulate_drive(
        sim.trajectory,
        sensor_model,
        seed,
        imu_rate_hz=imu_rate_hz or sim.imu_rate_hz,
        gps_rate_hz=gps_rate_hz or sim.gps_rate_hz,
        gps_outages=(*sim.gps_outages, *extra_outages),
        clock=clock,
        body_motion=sim.body_motion or body_motion,
        gps_model=sim.gps_model,
        gyro_xy=sim.imu == "consumer",
        mounting_error_rpy_deg=sim.mounting_error_rpy_deg,
        imu_time_offset_s=sim.imu_time_offset_s,
        imu_gaps=sim.imu_gaps,
        imu_error_terms=(sim.vibration,) if sim.vibration else (),
        gps_jumps=sim.gps_jumps,
        imu_repeat_share=sim.imu_repeat_share,
    )


def _hard(
    name: str, features: tuple[str, ...], rng: np.random.Generator, seed: int, duration_s: float
) -> SimSetup:
    route = _route(name, features, rng, duration_s)
    trajectory = build_trajectory(route, rate_hz=100.0, seed=seed)
    if "moving-start" in features:  # cut into the first straight, at speed
        trajectory = trajectory.cut(route.options.static_start_s + float(rng.uniform(12.0, 20.0)))
    drive_s = trajectory.duration_s
    vibration = EngineVibration(
        idle_rpm=float(rng.uniform(700.0, 1000.0)),
        idle_accel_mg=float(rng.uniform(5.0, 40.0)),
        idle_gyro_xy_dps=float(rng.uniform(0.5, 3.0)),
        idle_gyro_z_dps=float(rng.uniform(0.05, 0.3)),
        road_accel_mg=float(rng.uniform(30.0, 100.0)),
        road_gyro_xy_dps=float(rng.uniform(2.0, 7.0)),
        road_gyro_z_dps=float(rng.uniform(0.2, 1.0)),
    )
    hills = BodyMotion(
        slope_pct=float(rng.uniform(2.0, 8.0)),
        undulation_deg=float(rng.uniform(0.5, 3.0)),
        undulation_length_m=150.0,
    )
    out = SimSetup(
        name=name,
        trajectory=trajectory,
        imu="consumer",
        imu_rate_hz=100.0,
        sensor_model="icm45686-drive0708",
        gps_model=RTK_GPS,
        gps_rate_hz=4.0,
        compass=False,
        mounting_error_rpy_deg=_uniform3(rng, 1.0),
        vibration=vibration,
        body_motion=hills,
        imu_repeat_share=0.02,
        features=features,
    )
    if name == "city":
        rtk = rng.random() < 0.5
        out = replace(
            out,
            gps_model=RTK_GPS if rtk else GpsModel(reported_sigma_m=5.0),
            gps_rate_hz=float(rng.choice(GPS_RATES_HZ)),
            compass=bool(rng.random() < 0.5),
        )
    if "gps-rate" in features:
        out = replace(out, gps_rate_hz=float(rng.choice(GPS_RATES_HZ)))
    if "outages" in features:
        out = replace(out, gps_outages=_intervals(rng, drive_s, (1, 2), (5.0, 120.0)))
    if "multipath" in features:
        jumps = []
        for start, _ in _intervals(rng, drive_s, (2, 5), (1.0, 2.0)):
            size, direction = rng.uniform(10.0, 50.0), rng.uniform(0.0, 2.0 * math.pi)
            fixes = int(rng.integers(1, 6))
            north, east = size * math.cos(direction), size * math.sin(direction)
            jumps.append(GpsJump(start, fixes, float(north), float(east)))
        out = replace(out, gps_jumps=tuple(jumps))
    if "imu-gaps" in features:
        out = replace(out, imu_gaps=_intervals(rng, drive_s, (2, 4), (0.1, 2.0)))
    if "time-offset" in features:
        offset = float(rng.uniform(0.05, 0.2)) * float(rng.choice((-1.0, 1.0)))
        out = replace(out, imu_time_offset_s=offset)
    if "mounting" in features:
        out = replace(out, mounting_error_rpy_deg=_uniform3(rng, 5.0))
    return out


def _uniform3(rng: np.random.Generator, limit: float) -> tuple[float, float, float]:
    a, b, c = (float(x) for x in rng.uniform(-limit, limit, 3))
    return (a, b, c)


def _intervals(
    rng: np.random.Generator,
    drive_s: float,
    count: tuple[int, int],
    length_s: tuple[float, float],
) -> tuple[tuple[float, float], ...]:
    """``count`` (least, most) (start, end) intervals of ``length_s`` (shortest, longest)
    inside the drive, after its first 30 s (the filter has started), sorted, apart."""
    out: list[tuple[float, float]] = []
    for _ in range(int(rng.integers(count[0], count[1] + 1))):
        length = float(rng.uniform(*length_s))
        latest = max(drive_s - length - 10.0, 31.0)
        start = float(rng.uniform(30.0, latest))
        if all(start > b + 5.0 or start + length < a - 5.0 for a, b in out):
            out.append((start, start + length))
    return tuple(sorted(out))


def _route(
    name: str, features: tuple[str, ...], rng: np.random.Generator, duration_s: float
) -> Route:
    """Straights and corners of a town grid, with the features' manoeuvres between them."""
    manoeuvres = [f for f in features if f in _MANOEUVRES]
    segments: list[Segment] = []
    if "moving-start" in features:
        segments.append(Straight(float(rng.uniform(250.0, 400.0)), float(rng.uniform(35.0, 50.0))))
    while _planned_s(segments) < duration_s:
        length, kmh = float(rng.uniform(40.0, 200.0)), float(rng.uniform(25.0, 50.0))
        segments.append(Straight(length, kmh))
        radius = float(rng.uniform(8.0, 15.0))
        segments.append(Turn(float(rng.choice((-90.0, 90.0))), radius, float(rng.uniform(12, 18))))
        if manoeuvres and rng.random() < 0.7:
            kind = manoeuvres[int(rng.integers(len(manoeuvres)))]
            segments += _MANOEUVRES[kind](rng)
    segments.append(Straight(30.0, 15.0))
    options = RouteOptions(
        name=f"{name}",
        cruise_speed_kmh=40.0,
        corner_speed_kmh=15.0,
        max_accel_mps2=2.0 if "stop-and-go" in features else 1.5,
        max_decel_mps2=2.5 if "stop-and-go" in features else 2.0,
        static_start_s=float(rng.uniform(10.0, 40.0)),
        static_end_s=10.0,
        initial_heading_deg=float(rng.uniform(0.0, 360.0)),
        wander_m=0.3,
    )
    return Route(options, tuple(segments))


def _planned_s(segments: list[Segment]) -> float:
    """A rough duration: stops as given, moves at their speed plus a few s to get there."""
    total = 0.0
    for seg in segments:
        if isinstance(seg, Stop):
            total += seg.duration_s
        else:
            length = (
                seg.length_m
                if isinstance(seg, Straight)
                else abs(math.radians(seg.angle_deg)) * seg.radius_m * 2.0
            )
            total += length / ((seg.speed_kmh or 15.0) / 3.6) + 3.0
    return total


def _idle(rng: np.random.Generator) -> list[Segment]:
    return [Stop(float(rng.uniform(60.0, 120.0)))]


def _stop_and_go(rng: np.random.Generator) -> list[Segment]:
    out: list[Segment] = []
    for _ in range(int(rng.integers(2, 5))):
        out += [Stop(float(rng.uniform(2.0, 20.0))), Straight(float(rng.uniform(8.0, 30.0)), 20.0)]
    return out


def _near_stop(rng: np.random.Generator) -> list[Segment]:
    return [Straight(float(rng.uniform(5.0, 25.0)), float(rng.uniform(1.5, 5.0)))]


def _reversing(rng: np.random.Generator) -> list[Segment]:
    if rng.random() < 0.5:  # straight back into a space, then on again
        back = Straight(float(rng.uniform(5.0, 20.0)), float(rng.uniform(3.0, 6.0)), reverse=True)
        return [Stop(float(rng.uniform(1.0, 4.0))), back, Stop(float(rng.uniform(1.0, 4.0)))]
    side = float(rng.choice((-1.0, 1.0)))  # three-point turn: 180 deg in three moves
    r = float(rng.uniform(4.5, 6.0))
    return [
        Turn(side * 90.0, r, 6.0),
        Stop(float(rng.uniform(0.5, 2.0))),
        Turn(side * 60.0, r, 5.0, reverse=True),
        Stop(float(rng.uniform(0.5, 2.0))),
        Turn(side * 30.0, r, 6.0),
    ]


def _u_turn(rng: np.random.Generator) -> list[Segment]:
    return [Turn(float(rng.choice((-180.0, 180.0))), float(rng.uniform(5.0, 8.0)), 10.0)]


_MANOEUVRES = {
    "idle": _idle,
    "stop-and-go": _stop_and_go,
    "near-stop": _near_stop,
    "reversing": _reversing,
    "u-turn": _u_turn,
}
