"""Deterministic records of every recorded type, for the recorder tests and children."""

from __future__ import annotations

import math
import random
from typing import Any

from drivers.records import (
    ClockState,
    ClockStatus,
    CompassReading,
    DeviceReply,
    FixMode,
    GpsFix,
    GpsTimeMark,
    ImuSample,
    ImuVariant,
    MagneticField,
    PpsEdge,
    RawChunk,
    SatelliteInfo,
    SatelliteView,
    Stamp,
    TimeQuality,
    TruthState,
)
from fusion.pose import Integrity, Pose

UTC0 = 1_700_000_000_000_000_000  # a fixed UTC origin for synthetic times


def stamp(arrival_ns: int, rng: random.Random) -> Stamp:
    if rng.random() < 0.3:
        return Stamp(arrival_ns)  # not stamped yet
    return Stamp(
        arrival_ns,
        UTC0 + arrival_ns + rng.randrange(-(10**6), 10**6),
        rng.choice(list(TimeQuality)),
        rng.choice([None, rng.randrange(1, 10**6)]),
    )


def maybe(rng: random.Random, value: Any) -> Any:
    return None if rng.random() < 0.2 else value


def imu(arrival_ns: int, rng: random.Random, ticks: int = 0) -> ImuSample:
    return ImuSample(
        stamp(arrival_ns, rng),
        rng.choice(list(ImuVariant)),
        gyro_x=maybe(rng, rng.gauss(0, 0.1)),
        gyro_y=maybe(rng, rng.gauss(0, 0.1)),
        gyro_z=rng.gauss(0, 0.5),
        accel_x=rng.gauss(0, 1),
        accel_y=rng.gauss(0, 1),
        accel_z=rng.gauss(-9.81, 0.1),
        roll=maybe(rng, rng.uniform(-0.2, 0.2)),
        pitch=maybe(rng, rng.uniform(-0.2, 0.2)),
        temperature_c=maybe(rng, rng.uniform(-10, 50)),
        timer_raw=rng.randrange(65536),
        timer_ticks=ticks,
        status=maybe(rng, rng.randrange(256)),
        part_number=None,
    )


def fix(arrival_ns: int, rng: random.Random) -> GpsFix:
    has_pos = rng.random() > 0.1
    return GpsFix(
        stamp(arrival_ns, rng),
        rng.choice(["nmea:GGA+RMC", "sirf:41"]),
        time_utc_ns=maybe(rng, UTC0 + arrival_ns),
        fix_mode=rng.choice(list(FixMode)),
        lat_rad=math.radians(rng.uniform(-80, 80)) if has_pos else None,
        lon_rad=math.radians(rng.uniform(-180, 180)) if has_pos else None,
        alt_m=maybe(rng, rng.uniform(-100, 3000)),
        speed_mps=maybe(rng, rng.uniform(0, 40)),
        track_rad=maybe(rng, rng.uniform(0, 6.28)),
        vel_n=maybe(rng, rng.gauss(0, 10)),
        vel_e=maybe(rng, rng.gauss(0, 10)),
        vel_d=maybe(rng, rng.gauss(0, 1)),
        num_sats=maybe(rng, rng.randrange(13)),
        hdop=maybe(rng, rng.uniform(0.5, 5)),
        pdop=maybe(rng, rng.uniform(0.5, 5)),
        sigma_n_m=maybe(rng, rng.uniform(1, 10)),
        sigma_e_m=maybe(rng, rng.uniform(1, 10)),
        sigma_vel_mps=maybe(rng, 0.1),
        gps_week=maybe(rng, 2300),
        gps_tow_s=maybe(rng, rng.uniform(0, 604800)),
    )


def pose(time_ns: int, rng: random.Random) -> Pose:
    return Pose(
        time_ns=time_ns,
        lat_rad=math.radians(45 + rng.uniform(0, 0.01)),
        lon_rad=math.radians(-75 + rng.uniform(0, 0.01)),
        north_m=rng.uniform(-500, 500),
        east_m=rng.uniform(-500, 500),
        vel_n=rng.gauss(0, 5),
        vel_e=rng.gauss(0, 5),
        heading_rad=rng.uniform(-math.pi, math.pi),
        sigma_north_m=rng.uniform(0.1, 5),
        sigma_east_m=rng.uniform(0.1, 5),
        sigma_vel_n=0.1,
        sigma_vel_e=0.1,
        sigma_heading_rad=0.01,
        model_set=rng.choice(["paper-rc", "paper-gm", "paper-ar", "full"]),
        gps_age_s=maybe(rng, rng.uniform(0, 30)),
        time_quality=rng.choice(list(TimeQuality)),
        origin_lat_rad=math.radians(45),
        origin_lon_rad=math.radians(-75),
        integrity=rng.choice(list(Integrity)),
    )


def every_kind(arrival_ns: int, seed: int = 0) -> list[Any]:
    """One item of every kind write_file accepts, in arrival order."""
    rng = random.Random(seed)
    t = arrival_ns
    return [
        RawChunk("imu", t, bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))),
        ("imu", imu(t + 1, rng, ticks=7)),
        ("gps", fix(t + 2, rng)),
        (
            "gps",
            SatelliteView(
                stamp(t + 3, rng),
                "nmea:GSV",
                (
                    SatelliteInfo(5, 0.5, 1.0, 40.0, True),
                    SatelliteInfo(12, None, None, None, None),
                ),
            ),
        ),
        ("gps", GpsTimeMark(stamp(t + 4, rng), "nmea:ZDA", UTC0 + t, 2300, 1234.5, 18, True)),
        ("gps", ClockStatus(stamp(t + 5, rng), 2300, 1234.0, 8, 94000.5, 123456.0, 1234000)),
        ("compass", CompassReading(stamp(t + 6, rng), 1.0, None, -0.01)),
        ("compass", MagneticField(stamp(t + 7, rng), -1200, 300, 4500)),
        ("imu", DeviceReply(stamp(t + 8, rng), "rga300ca", "serial", "S/N 0123", 123)),
        PpsEdge(t + 9, 42, "sim", None),
        ClockState(t + 10, t, UTC0 + t, 12.5, TimeQuality.PPS_LOCKED, 900, 10, 1, t, 18),
        pose(UTC0 + t + 11, rng),
        TruthState(UTC0 + t + 12, 0.785, -1.309, 12.0, 1.0, 2.0, 0.5, "sim"),
        RawChunk("gps", t + 13, b"$GPGGA,...*00\r\n"),
    ]


def kill_item(i: int, arrival_ns: int) -> Any:
    """Item ``i`` of the kill-test stream: what the child writes and the test expects."""
    rng = random.Random(i)
    kind = i % 4
    if kind == 0:
        return RawChunk("imu", arrival_ns, i.to_bytes(4, "little") + rng.randbytes(20))
    if kind == 1:
        return ("imu", imu(arrival_ns, rng, ticks=i))
    if kind == 2:
        return ("gps", fix(arrival_ns, rng))
    return pose(arrival_ns, rng)  # time_ns = arrival: the test finds it by that
