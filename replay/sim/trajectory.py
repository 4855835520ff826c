"""Vehicle trajectories for the simulator: the paper's parking-lot drive and configurable routes.

A route is a list of segments driven one after the other on flat ground:

* ``Straight(length_m, speed_kmh)``: drive straight at up to ``speed_kmh``;
* ``Turn(angle_deg, radius_m, speed_kmh)``: change heading by ``angle_deg``
  (positive = to the right, clockwise seen from above), ``radius_m`` is the
  tightest radius; the curvature rises and falls as a raised cosine, so the
  yaw rate and the lateral acceleration are continuous;
* ``Stop(duration_s)``: brake to a standstill and wait.

Speeds are planned along the path with acceleration and braking limits, then
smoothed (continuous acceleration); the vehicle slows before corners whose
speed is lower than the straight's.  A small smooth heading wander (a driver
is not a rail) is added on top.  Everything is then sampled on a uniform time
grid (``rate_hz``, default 100 Hz).  The kinematics are consistent by
construction: heading is the integral of yaw rate, speed the integral of the
forward acceleration, position the integral of velocity, lateral acceleration
= yaw rate x speed (tests/replay/test_sim_trajectory.py integrates them back).

The paper's drive (Park & Gao 2008, section 6): a flat parking lot, about
10 minutes at 10-30 km/h with six major turns, slower in the corners, after a
static period.  :func:`paper_route` draws one such drive per seed: an L-shaped
loop (six corners: five right, one left) driven lap after lap, with per-seed
lot size and per-corner radius and speeds.

Routes can also come from TOML (:func:`load_route` / :func:`route_from_toml`)::

    [route]
    name = "my-loop"
    cruise_speed_kmh = 25.0     # straights without their own speed
    corner_speed_kmh = 10.0     # turns without their own speed
    max_accel_mps2 = 1.0
    max_decel_mps2 = 1.5
    static_start_s = 60.0       # standing still before driving off
    static_end_s = 10.0
    initial_heading_deg = 0.0   # from true north, clockwise
    start_north_m = 0.0         # start point (waypoint routes: derived from the points)
    start_east_m = 0.0
    laps = 1                    # the segment list (or waypoint loop) driven this often
    wander_m = 0.4              # 1-sigma smooth lateral wander in the lane, 0 = on rails

    [[route.segment]]
    kind = "straight"           # "straight" | "turn" | "stop"
    length_m = 120.0
    speed_kmh = 28.0            # optional
    [[route.segment]]
    kind = "turn"
    angle_deg = 90.0            # positive: right
    radius_m = 10.0
    [[route.segment]]
    kind = "stop"
    duration_s = 5.0
    [[route.segment]]
    kind = "straight"
    length_m = 10.0
    speed_kmh = 5.0
    reverse = true              # backwards (a stop is put before and after a reversal)

or, instead of segments, a closed or open polyline of waypoints (local north
and east in metres; corners are rounded with ``corner_radius_m``)::

    [route.waypoints]
    north_m = [0.0, 200.0, 200.0, 0.0]
    east_m = [0.0, 0.0, 120.0, 120.0]
    corner_radius_m = 10.0
    closed = true
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from drivers.tables import ConfigError, from_table

FloatArray = npt.NDArray[np.float64]

KMH = 1.0 / 3.6  # km/h -> m/s
DEFAULT_START_UTC_NS = 1_779_292_800_000_000_000  # 2026-05-20T16:00:00Z, a Wednesday
_DS_M = 0.05  # path resolution of the speed plan and the integration


@dataclass(frozen=True, slots=True)
class Straight:
    length_m: float
    speed_kmh: float | None = None
    reverse: bool = False  # driven backwards (the car stops before and after a reversal)


@dataclass(frozen=True, slots=True)
class Turn:
    angle_deg: float  # heading change; positive: clockwise seen from above
    radius_m: float = 10.0  # tightest radius of the turn
    speed_kmh: float | None = None
    reverse: bool = False


@dataclass(frozen=True, slots=True)
class Stop:
    duration_s: float


Segment = Straight | Turn | Stop


@dataclass(frozen=True, slots=True)
class RouteOptions:
    name: str = "route"
    cruise_speed_kmh: float = 25.0
    corner_speed_kmh: float = 10.0
    max_accel_mps2: float = 1.0
    max_decel_mps2: float = 1.5
    static_start_s: float = 60.0
    static_end_s: float = 10.0
    initial_heading_deg: float = 0.0
    laps: int = 1
    wander_m: float = 0.4
    start_north_m: float = 0.0  # where the drive starts in the local frame
    start_east_m: float = 0.0

    def __post_init__(self) -> None:
        if self.max_accel_mps2 <= 0 or self.max_decel_mps2 <= 0:
            raise ValueError("max_accel_mps2 and max_decel_mps2 must be > 0")
        if self.static_start_s < 0 or self.static_end_s < 0 or self.laps < 1:
            raise ValueError("static_start_s and static_end_s must be >= 0, laps >= 1")
        if self.cruise_speed_kmh <= 0 or self.corner_speed_kmh <= 0 or self.wander_m < 0:
            raise ValueError("speeds must be > 0 and wander_m >= 0")


@dataclass(frozen=True, slots=True)
class Route:
    """What to drive: options plus the segment list of one lap."""

    options: RouteOptions
    segments: tuple[Segment, ...]

    def all_segments(self) -> list[Segment]:
        return list(self.segments) * self.options.laps


@dataclass(frozen=True, slots=True)
class TrajectorySample:
    """Kinematics at given times (arrays of the same length as ``t_s``)."""

    t_s: FloatArray
    north_m: FloatArray
    east_m: FloatArray
    vel_n: FloatArray
    vel_e: FloatArray
    speed_mps: FloatArray
    heading_rad: FloatArray  # true heading from north, clockwise; unwrapped
    yaw_rate_rps: FloatArray  # d(heading)/dt, about the down axis
    accel_fwd_mps2: FloatArray  # d(speed)/dt, body x
    accel_lat_mps2: FloatArray  # centripetal, body y (right) positive in a right turn


_FIELDS = (
    "north_m",
    "east_m",
    "vel_n",
    "vel_e",
    "speed_mps",
    "heading_rad",
    "yaw_rate_rps",
    "accel_fwd_mps2",
    "accel_lat_mps2",
)


@dataclass(frozen=True)
class Trajectory:
    """A drive on flat ground in a local north-east frame, sampled at ``rate_hz``.

    ``t_s`` counts seconds from ``start_utc_ns`` (UTC ns of t = 0).  Altitude
    is constant (``alt_m`` is applied by the sensor simulation).
    """

    name: str
    start_utc_ns: int
    rate_hz: float
    grid: TrajectorySample
    moving_intervals_s: tuple[tuple[float, float], ...] = field(default=())

    @property
    def duration_s(self) -> float:
        return float(self.grid.t_s[-1])

    def cut(self, start_s: float) -> Trajectory:
        """The drive from ``start_s`` on, times from there (a start while moving)."""
        g = self.grid
        keep = g.t_s >= start_s - 1e-9
        t0 = float(g.t_s[keep][0])
        values = {name: getattr(g, name)[keep] for name in _FIELDS}
        moving = tuple((max(a - t0, 0.0), b - t0) for a, b in self.moving_intervals_s if b > t0)
        return Trajectory(
            name=self.name,
            start_utc_ns=self.start_utc_ns + round(t0 * 1e9),
            rate_hz=self.rate_hz,
            grid=TrajectorySample(t_s=g.t_s[keep] - t0, **values),
            moving_intervals_s=moving,
        )

    def sample(self, t_s: Sequence[float] | FloatArray) -> TrajectorySample:
        """Linear interpolation of every quantity at times ``t_s`` (clamped to the ends)."""
        t = np.asarray(t_s, dtype=np.float64)
        g = self.grid
        values = {name: np.interp(t, g.t_s, getattr(g, name)) for name in _FIELDS}
        return TrajectorySample(t_s=t, **values)


# ---------------------------------------------------------------------------------------------
# building a trajectory from a route


def build_trajectory(
    route: Route,
    *,
    rate_hz: float = 100.0,
    start_utc_ns: int = DEFAULT_START_UTC_NS,
    seed: int = 0,
) -> Trajectory:
    """Plan speeds, integrate the path and sample it on a uniform time grid.

    ``seed`` only drives the heading wander (the route itself is given).
    """
    opts = route.options
    pieces: list[list[Straight | Turn]] = [[]]
    waits: list[float] = [opts.static_start_s]
    for seg in route.all_segments():
        if isinstance(seg, Stop):
            pieces.append([])
            waits.append(seg.duration_s)
        else:
            if pieces[-1] and pieces[-1][-1].reverse != seg.reverse:
                pieces.append([])  # changing direction: stop, then drive the other way
                waits.append(0.0)
            pieces[-1].append(seg)
    waits.append(opts.static_end_s)

    rng = np.random.default_rng(seed)
    t_chunks: list[FloatArray] = []
    s_chunks: list[FloatArray] = []
    kappa_nominal: list[FloatArray] = []
    accel_chunks: list[FloatArray] = []
    speed_chunks: list[FloatArray] = []
    direction_chunks: list[FloatArray] = []  # +1 forwards, -1 reversing
    moving: list[tuple[float, float]] = []
    moving_direction: list[float] = []
    t_now = 0.0
    s_now = 0.0
    # layout: wait, piece, wait, piece, ..., wait (pieces may be empty: two stops in a row)
    for index, piece in enumerate(pieces):
        t_now += waits[index]
        if not piece:
            continue
        kappa, v2 = _speed_plan(piece, opts)
        n = len(kappa)
        s_local: FloatArray = np.arange(n, dtype=np.float64) * _DS_M
        v = np.sqrt(v2)
        dt = 2.0 * _DS_M / np.maximum(v[:-1] + v[1:], 1e-9)
        t_local = np.concatenate(([0.0], np.cumsum(dt)))
        accel: FloatArray = 0.5 * np.asarray(np.gradient(v2, _DS_M), dtype=np.float64)
        t_chunks.append(t_now + t_local)
        s_chunks.append(s_now + s_local)
        kappa_nominal.append(kappa)
        accel_chunks.append(accel)
        speed_chunks.append(v)
        sign = -1.0 if piece[0].reverse else 1.0
        direction_chunks.append(np.full(n, sign))
        moving.append((t_now, t_now + float(t_local[-1])))
        moving_direction.append(sign)
        t_now += float(t_local[-1])
        s_now += float(s_local[-1]) + _DS_M
    t_end = t_now + waits[-1]
    if not t_chunks:
        raise ValueError(f"route {opts.name!r} does not move")

    # heading along the whole path: nominal curvature plus smooth wander
    s_all = np.concatenate(s_chunks)
    k_all = np.concatenate(kappa_nominal)
    heading_s = math.radians(opts.initial_heading_deg) + _cumtrapz(k_all, s_all)
    heading_s = heading_s + _wander(s_all, opts.wander_m, rng)
    kappa_s = np.gradient(heading_s, s_all)
    direction_s = np.concatenate(direction_chunks)
    north_s = opts.start_north_m + _cumtrapz(direction_s * np.cos(heading_s), s_all)
    east_s = opts.start_east_m + _cumtrapz(direction_s * np.sin(heading_s), s_all)
    speed_s = np.concatenate(speed_chunks)
    accel_s = np.concatenate(accel_chunks)
    t_path = np.concatenate(t_chunks)

    t_grid = np.arange(0.0, t_end + 0.5 / rate_hz, 1.0 / rate_hz)
    # piecewise: inside a moving interval interpolate on path time; outside stand still
    s_of_t = np.interp(t_grid, t_path, s_all)
    inside = np.zeros(t_grid.shape, dtype=bool)
    direction = np.ones(t_grid.shape)
    for (t0, t1), sign in zip(moving, moving_direction, strict=True):
        here = (t_grid >= t0) & (t_grid <= t1)
        inside |= here
        direction[here] = sign
    speed = np.where(inside, np.interp(t_grid, t_path, speed_s), 0.0)
    accel = np.where(inside, np.interp(t_grid, t_path, accel_s), 0.0)
    heading = np.interp(s_of_t, s_all, heading_s)
    kappa = np.where(inside, np.interp(s_of_t, s_all, kappa_s), 0.0)
    forward = direction * speed  # body-x velocity: negative when reversing
    grid = TrajectorySample(
        t_s=t_grid,
        north_m=np.interp(s_of_t, s_all, north_s),
        east_m=np.interp(s_of_t, s_all, east_s),
        vel_n=forward * np.cos(heading),
        vel_e=forward * np.sin(heading),
        speed_mps=speed,
        heading_rad=heading,
        yaw_rate_rps=kappa * speed,
        accel_fwd_mps2=direction * accel,
        accel_lat_mps2=kappa * speed * forward,
    )
    return Trajectory(
        name=opts.name,
        start_utc_ns=start_utc_ns,
        rate_hz=rate_hz,
        grid=grid,
        moving_intervals_s=tuple(moving),
    )


def _speed_plan(piece: list[Straight | Turn], opts: RouteOptions) -> tuple[FloatArray, FloatArray]:
    """Curvature and squared speed along one stop-to-stop piece (at _DS_M spacing)."""
    kappas: list[FloatArray] = []
    limits: list[FloatArray] = []
    for seg in piece:
        if isinstance(seg, Straight):
            n = max(1, round(seg.length_m / _DS_M))
            kappas.append(np.zeros(n))
            speed = (seg.speed_kmh or opts.cruise_speed_kmh) * KMH
        else:
            angle = math.radians(seg.angle_deg)
            # raised-cosine curvature with peak 1/radius: length = 2 |angle| radius
            length = max(2.0 * abs(angle) * seg.radius_m, _DS_M)
            n = max(2, round(length / _DS_M))
            u = (np.arange(n) + 0.5) / n
            kappas.append((angle / (n * _DS_M)) * (1.0 - np.cos(2.0 * math.pi * u)))
            speed = (seg.speed_kmh or opts.corner_speed_kmh) * KMH
        limits.append(np.full(n, speed * speed))
    kappa = np.concatenate(kappas)
    v2_max = np.concatenate(limits)
    v2 = v2_max.copy()
    v2[0] = 0.0
    v2[-1] = 0.0
    up = 2.0 * opts.max_accel_mps2 * _DS_M
    down = 2.0 * opts.max_decel_mps2 * _DS_M
    for i in range(1, len(v2)):  # accelerate forward from each point
        v2[i] = min(v2[i], v2[i - 1] + up)
    for i in range(len(v2) - 2, -1, -1):  # brake in time for the next point
        v2[i] = min(v2[i], v2[i + 1] + down)
    v2 = _smooth_odd(v2, sigma=round(3.0 / _DS_M))
    # smoothing may overshoot a corner's limit a little: keep it, but never negative
    return kappa, np.maximum(v2, 0.0)


def _smooth_odd(x: FloatArray, sigma: int) -> FloatArray:
    """Gaussian smoothing with odd reflection at both ends (keeps x = 0 ends and linear ramps)."""
    half = 4 * sigma
    if len(x) < 2 * half + 2:
        return x
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
    k /= k.sum()
    left = 2 * x[0] - x[half:0:-1]
    right = 2 * x[-1] - x[-2 : -half - 2 : -1]
    padded = np.concatenate((left, x, right))
    out: FloatArray = np.convolve(padded, k, mode="valid")
    return out


def _wander(s: FloatArray, sigma_m: float, rng: np.random.Generator) -> FloatArray:
    """Heading perturbation of a driver wandering +-``sigma_m`` around the lane centre.

    A smooth zero-mean lateral offset y(s) (correlation length ~20 m); the
    heading perturbation is dy/ds, so the position error it causes stays
    bounded (lane keeping) instead of random-walking away from the route.
    """
    if sigma_m == 0.0 or len(s) < 4:
        return np.zeros_like(s)
    step = 1.0  # m
    grid = np.arange(0.0, float(s[-1]) + step, step)
    white = rng.standard_normal(len(grid) + 200)
    taps = np.exp(-0.5 * (np.arange(-80, 81) / (20.0 / step)) ** 2)
    offset = np.convolve(white, taps, mode="same")[100 : 100 + len(grid)]
    offset *= sigma_m / max(float(np.std(offset)), 1e-12)
    out: FloatArray = np.interp(s, grid, np.gradient(offset, step))
    return out


def turn_footprint(angle_deg: float, radius_m: float) -> tuple[float, float]:
    """How far a :class:`Turn` reaches along the incoming and the outgoing leg.

    The legs' lines meet at the corner point; a turn starting ``before``
    metres ahead of the corner ends ``after`` metres past it.
    """
    angle = math.radians(angle_deg)
    n = 2000
    u = (np.arange(n) + 0.5) / n
    length = 2.0 * abs(angle) * radius_m
    theta = angle * (u - np.sin(2.0 * math.pi * u) / (2.0 * math.pi))
    x = float(np.sum(np.cos(theta))) * length / n  # along the incoming leg
    y = float(np.sum(np.sin(theta))) * length / n  # across it
    if abs(math.sin(angle)) < 1e-6:
        return 0.0, 0.0
    after = y / math.sin(angle)
    before = x - after * math.cos(angle)
    return before, after


def _cumtrapz(y: FloatArray, x: FloatArray) -> FloatArray:
    out = np.zeros_like(y)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(x))
    return out


# ---------------------------------------------------------------------------------------------
# the paper's drive

# The lot: an L-shaped loop (metres), driven clockwise; corners: R R R L R R = six turns.
_PAPER_LEGS_M = (200.0, 120.0, 100.0, 60.0, 100.0, 60.0)
_PAPER_TURNS_DEG = (90.0, 90.0, 90.0, -90.0, 90.0, 90.0)


def paper_route(
    seed: int,
    *,
    duration_s: float = 600.0,
    static_start_s: float = 60.0,
    static_end_s: float = 10.0,
) -> Route:
    """One of the paper's parking-lot drives: ~``duration_s`` of driving at 10-30 km/h.

    Per seed: the lot size (+-10 %), and for every lap and corner the corner
    radius (7-12 m) and speed (10-13 km/h), and the straight speeds (long legs
    22-30 km/h, short legs 18-25 km/h).  Laps are added until the planned
    driving time reaches ``duration_s``.
    """
    rng = np.random.default_rng([seed, 7043])
    scale = rng.uniform(0.9, 1.1)
    segments: list[Segment] = []
    planned_s = 0.0
    last_after = turn_footprint(_PAPER_TURNS_DEG[-1], 9.5)[1]
    leg = 0
    while planned_s < duration_s - 10.0:  # ends on any leg, not only at a lap's end
        turn = _PAPER_TURNS_DEG[leg % 6]
        radius = rng.uniform(7.0, 12.0)
        corner_kmh = rng.uniform(10.0, 13.0)
        long_leg = _PAPER_LEGS_M[leg % 6] > 100.0
        straight_kmh = rng.uniform(22.0, 30.0) if long_leg else rng.uniform(18.0, 25.0)
        # the turns at both ends eat into the leg
        before, after = turn_footprint(turn, radius)
        length = max(_PAPER_LEGS_M[leg % 6] * scale - before - last_after, 5.0)
        last_after = after
        segments.append(Straight(length, straight_kmh))
        segments.append(Turn(turn, radius, corner_kmh))
        turn_m = 2.0 * math.radians(abs(turn)) * radius
        # + a few seconds per leg for slowing into and speeding out of the corner
        planned_s += length / (straight_kmh * KMH) + turn_m / (corner_kmh * KMH) + 1.0
        leg += 1
    segments.append(Straight(30.0, 15.0))  # roll out before stopping
    options = RouteOptions(
        name=f"paper-parking-lot-seed{seed}",
        static_start_s=static_start_s,
        static_end_s=static_end_s,
        initial_heading_deg=float(rng.uniform(-5.0, 5.0)),
    )
    return Route(options=options, segments=tuple(segments))


def paper_drive(
    seed: int,
    *,
    duration_s: float = 600.0,
    static_start_s: float = 60.0,
    static_end_s: float = 10.0,
    rate_hz: float = 100.0,
    start_utc_ns: int = DEFAULT_START_UTC_NS,
) -> Trajectory:
    """:func:`paper_route` for ``seed``, built into a :class:`Trajectory`."""
    route = paper_route(
        seed, duration_s=duration_s, static_start_s=static_start_s, static_end_s=static_end_s
    )
    return build_trajectory(route, rate_hz=rate_hz, start_utc_ns=start_utc_ns, seed=seed)


SCENARIOS = ("paper", "static", "straight", "figure-eight")


def scenario(
    name: str,
    seed: int = 0,
    *,
    start_utc_ns: int = DEFAULT_START_UTC_NS,
    duration_s: float | None = None,
) -> Trajectory:
    """A named scenario: ``paper`` (the parking-lot drive), ``static`` (standing still,
    for noise modelling; ``duration_s`` default 600), ``straight`` (1 km at 30 km/h),
    ``figure-eight`` (two opposite 360 deg loops).  A path to a route TOML file also works.
    """
    if name == "paper":
        paper_s = 600.0 if duration_s is None else duration_s
        return paper_drive(seed, duration_s=paper_s, start_utc_ns=start_utc_ns)
    if name == "static":
        static_s = 600.0 if duration_s is None else duration_s
        return static_trajectory(static_s, start_utc_ns=start_utc_ns)
    if name == "straight":
        route = Route(RouteOptions(name="straight", static_start_s=20.0), (Straight(1000.0, 30.0),))
    elif name == "figure-eight":
        route = Route(
            RouteOptions(name="figure-eight", static_start_s=20.0),
            (Straight(40.0), Turn(360.0, 12.0), Straight(40.0), Turn(-360.0, 12.0), Straight(20)),
        )
    elif Path(name).suffix == ".toml":
        route = load_route(name)
    else:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)} or a .toml")
    return build_trajectory(route, start_utc_ns=start_utc_ns, seed=seed)


def static_trajectory(
    duration_s: float,
    *,
    heading_deg: float = 30.0,
    rate_hz: float = 100.0,
    start_utc_ns: int = DEFAULT_START_UTC_NS,
) -> Trajectory:
    """Standing still for ``duration_s`` (a static record for stochastic modelling)."""
    t = np.arange(0.0, duration_s + 0.5 / rate_hz, 1.0 / rate_hz)
    zero = np.zeros_like(t)
    grid = TrajectorySample(
        t_s=t,
        north_m=zero,
        east_m=zero,
        vel_n=zero,
        vel_e=zero,
        speed_mps=zero,
        heading_rad=np.full_like(t, math.radians(heading_deg)),
        yaw_rate_rps=zero,
        accel_fwd_mps2=zero,
        accel_lat_mps2=zero,
    )
    return Trajectory(name="static", start_utc_ns=start_utc_ns, rate_hz=rate_hz, grid=grid)


# ---------------------------------------------------------------------------------------------
# routes from TOML


@dataclass(frozen=True, slots=True)
class _SegmentTable:
    kind: Literal["straight", "turn", "stop"]
    length_m: float | None = None
    speed_kmh: float | None = None
    angle_deg: float | None = None
    radius_m: float = 10.0
    duration_s: float | None = None
    reverse: bool = False


@dataclass(frozen=True, slots=True)
class _WaypointTable:
    north_m: tuple[float, ...]
    east_m: tuple[float, ...]
    corner_radius_m: float = 10.0
    closed: bool = True
    speed_kmh: float | None = None


def route_from_table(table: Mapping[str, Any], where: str = "route") -> Route:
    """A :class:`Route` from the ``[route]`` table (see the module docstring)."""
    table = dict(table)
    raw_segments = table.pop("segment", None)
    raw_waypoints = table.pop("waypoints", None)
    options = from_table(RouteOptions, table, where)
    if (raw_segments is None) == (raw_waypoints is None):
        raise ConfigError(
            f"{where}: give exactly one of [[{where}.segment]] or [{where}.waypoints]"
        )
    if raw_waypoints is not None:
        wp = from_table(_WaypointTable, raw_waypoints, f"{where}.waypoints")
        if len(wp.north_m) != len(wp.east_m) or len(wp.north_m) < 2:
            raise ConfigError(f"{where}.waypoints: north_m and east_m need the same length >= 2")
        segments = segments_from_waypoints(
            list(zip(wp.north_m, wp.east_m, strict=True)),
            corner_radius_m=wp.corner_radius_m,
            closed=wp.closed,
            speed_kmh=wp.speed_kmh,
        )
        # start on the first leg, where the closing turn (if any) hands over
        n0, e0 = wp.north_m[0], wp.east_m[0]
        heading = math.atan2(wp.east_m[1] - e0, wp.north_m[1] - n0)
        first = segments[0]
        cut = 0.0
        if wp.closed and isinstance(first, Straight) and isinstance(segments[-1], Turn):
            cut = turn_footprint(segments[-1].angle_deg, wp.corner_radius_m)[1]
        derived = {
            "initial_heading_deg": math.degrees(heading),
            "start_north_m": n0 + cut * math.cos(heading),
            "start_east_m": e0 + cut * math.sin(heading),
        }
        options = from_table(RouteOptions, {**derived, **table}, where)
        return Route(options, tuple(segments))
    if not isinstance(raw_segments, list) or not raw_segments:
        raise ConfigError(f"{where}.segment: expected a non-empty array of tables")
    segments_list: list[Segment] = []
    for i, raw in enumerate(raw_segments):
        at = f"{where}.segment[{i}]"
        st = from_table(_SegmentTable, raw, at)
        if st.kind == "straight":
            if st.length_m is None or st.length_m <= 0:
                raise ConfigError(f"{at}.length_m: a straight needs length_m > 0")
            segments_list.append(Straight(st.length_m, st.speed_kmh, st.reverse))
        elif st.kind == "turn":
            if st.angle_deg is None or st.radius_m <= 0:
                raise ConfigError(f"{at}.angle_deg: a turn needs angle_deg and radius_m > 0")
            segments_list.append(Turn(st.angle_deg, st.radius_m, st.speed_kmh, st.reverse))
        else:
            if st.duration_s is None or st.duration_s < 0:
                raise ConfigError(f"{at}.duration_s: a stop needs duration_s >= 0")
            segments_list.append(Stop(st.duration_s))
    return Route(options, tuple(segments_list))


def route_from_toml(text: str, where: str = "route") -> Route:
    data = tomllib.loads(text)
    if "route" not in data:
        raise ConfigError(f"{where}: missing [route] table")
    unknown = set(data) - {"route"}
    if unknown:
        raise ConfigError(f"{sorted(unknown)[0]}: unknown table (a route file holds [route])")
    return route_from_table(data["route"], "route")


def load_route(path: str | Path) -> Route:
    return route_from_toml(Path(path).read_text(encoding="utf-8"), str(path))


def segments_from_waypoints(
    points: Sequence[tuple[float, float]],
    *,
    corner_radius_m: float = 10.0,
    closed: bool = True,
    speed_kmh: float | None = None,
) -> list[Segment]:
    """Straights between (north, east) points with rounded corners.

    The straights are shortened by the distance a turn of that angle and
    radius covers along each leg, so the path passes near the corner points.
    """
    pts = [(float(n), float(e)) for n, e in points]
    if closed and pts[0] != pts[-1]:
        pts.append(pts[0])
    legs = list(itertools.pairwise(pts))
    headings = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in legs]
    lengths = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in legs]
    turns: list[float] = []
    count = len(legs) if closed else len(legs) - 1
    for i in range(count):
        d = headings[(i + 1) % len(legs)] - headings[i]
        turns.append(math.atan2(math.sin(d), math.cos(d)))
    feet = [turn_footprint(math.degrees(a), corner_radius_m) for a in turns]
    segments: list[Segment] = []
    for i, length in enumerate(lengths):
        before = feet[i - 1][1] if (i > 0 or closed) and feet else 0.0
        after = feet[i][0] if i < len(feet) else 0.0
        segments.append(Straight(max(length - before - after, 1.0), speed_kmh))
        if i < len(turns):
            segments.append(Turn(math.degrees(turns[i]), corner_radius_m))
    return segments
