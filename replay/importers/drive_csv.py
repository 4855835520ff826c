"""The drive0708 CSV layout (rtklibexplorer GNSS_IMU, converted to SI) -> records.

``imu.csv`` columns (header row first)::

    gps_week, gps_sow_s, acc_x_mps2, acc_y_mps2, acc_z_mps2,
    gyro_x_radps, gyro_y_radps, gyro_z_radps, imu_counter_ms

``gnss_rtk.csv`` columns::

    gps_week, gps_sow_s, lat_deg, lon_deg, h_ellips_m, Q(1=fix;2=float), nsat,
    sd_n_m, sd_e_m, sd_u_m, vel_n_mps, vel_e_mps, vel_d_mps, sd_vn_mps, sd_ve_mps, sd_vu_mps

IMU rows come out as ``ImuSample(variant=EXTERNAL)`` in the sensor's axes as logged, unless
``mounting_rpy_deg`` is given (then the vector is rotated into the body frame here; normally
fusion applies the mounting instead).  ``imu_time_offset_s`` is added to every IMU time (the
logger stamps IMU rows late; a negative offset moves them earlier).  Rows whose measurements
repeat the previous row's exactly (a logger artefact) and rows that do not parse are
counted and skipped.
GNSS rows give a ``GpsFix`` and, for the same epoch, a ``TruthState`` (RTK is the truth).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from drivers.gpstime import gps_to_utc_ns
from drivers.records import FixMode, GpsFix, ImuSample, ImuVariant, Stamp, TimeQuality, TruthState
from fusion.mounting import Rotation, rotation_rpy, rotation_rpy_deg

# rotation_rpy is re-exported for replay.importer
__all__ = ["GNSS_COLUMNS", "IMU_COLUMNS", "ParseStats", "make_fix", "parse_gnss", "parse_imu",
           "rotation_rpy", "solution_kept"]  # fmt: skip

IMU_COLUMNS = (
    "gps_week",
    "gps_sow_s",
    "acc_x_mps2",
    "acc_y_mps2",
    "acc_z_mps2",
    "gyro_x_radps",
    "gyro_y_radps",
    "gyro_z_radps",
    "imu_counter_ms",
)
GNSS_COLUMNS = (
    "gps_week",
    "gps_sow_s",
    "lat_deg",
    "lon_deg",
    "h_ellips_m",
    "Q(1=fix;2=float)",
    "nsat",
    "sd_n_m",
    "sd_e_m",
    "sd_u_m",
    "vel_n_mps",
    "vel_e_mps",
    "vel_d_mps",
    "sd_vn_mps",
    "sd_ve_mps",
    "sd_vu_mps",
)


@dataclass
class ParseStats:
    rows: int = 0
    records: int = 0
    duplicates: int = 0
    out_of_order: int = 0  # rows not later than the last kept one
    bad: int = 0
    errors: list[str] = field(default_factory=list)  # the first few, for the user
    last_time_ns: int | None = None

    def reject(self, line_no: int, why: str) -> None:
        self.bad += 1
        if len(self.errors) < 10:
            self.errors.append(f"line {line_no}: {why}")

    def in_order(self, time_ns: int) -> bool:
        """Is a row at ``time_ns`` later than the last one kept?  A logger's time that
        repeats or steps back (a restart, a buffer replayed) is counted and skipped: the
        filter takes each stream in time order, and a repeated GNSS epoch would be
        applied twice."""
        if self.last_time_ns is not None and time_ns <= self.last_time_ns:
            self.out_of_order += 1
            return False
        self.last_time_ns = time_ns
        return True


def _rotate(c: Rotation, v: tuple[float, float, float]) -> tuple[float, ...]:
    return tuple(row[0] * v[0] + row[1] * v[1] + row[2] * v[2] for row in c)


def _rows(
    lines: Iterable[str], columns: tuple[str, ...], stats: ParseStats
) -> Iterator[tuple[int, list[str]]]:
    for line_no, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        cells = [c.strip() for c in text.split(",")]
        if line_no == 1 and cells[0] == columns[0]:
            if tuple(cells) != columns:
                stats.reject(line_no, f"unexpected header {cells}")
            continue
        stats.rows += 1
        if len(cells) != len(columns):
            stats.reject(line_no, f"{len(cells)} columns, expected {len(columns)}")
            continue
        yield line_no, cells


def parse_imu(
    lines: Iterable[str],
    *,
    imu_time_offset_s: float = 0.0,
    mounting_rpy_deg: tuple[float, float, float] | None = None,
    stats: ParseStats | None = None,
) -> Iterator[ImuSample]:
    """IMU rows -> ImuSample with ``stamp.time_ns`` (UTC ns) set."""
    stats = stats if stats is not None else ParseStats()
    c = rotation_rpy_deg(mounting_rpy_deg) if mounting_rpy_deg else None
    previous: list[str] | None = None
    for line_no, cells in _rows(lines, IMU_COLUMNS, stats):
        # the logger sometimes repeats the previous measurement under a new time: stale, skip
        if previous is not None and cells[2:8] == previous[2:8]:
            stats.duplicates += 1
            continue
        previous = cells
        try:
            week = int(cells[0])
            values = [float(x) for x in cells[1:8]]
            counter = int(float(cells[8]))
        except ValueError as exc:
            stats.reject(line_no, str(exc))
            continue
        if not all(math.isfinite(v) for v in values):
            stats.reject(line_no, "non-finite value")
            continue
        sow, ax, ay, az, gx, gy, gz = values
        if c is not None:
            ax, ay, az = _rotate(c, (ax, ay, az))
            gx, gy, gz = _rotate(c, (gx, gy, gz))
        time_ns = gps_to_utc_ns(week, sow + imu_time_offset_s)
        if not stats.in_order(time_ns):
            continue
        stats.records += 1
        yield ImuSample(
            stamp=Stamp(arrival_ns=time_ns, time_ns=time_ns, quality=TimeQuality.PPS_LOCKED),
            variant=ImuVariant.EXTERNAL,
            gyro_x=gx,
            gyro_y=gy,
            gyro_z=gz,
            accel_x=ax,
            accel_y=ay,
            accel_z=az,
            timer_ticks=counter,
        )


def solution_kept(quality: int, max_quality: int) -> bool:
    """RTKLIB's Q (1 fix, 2 float, ... 6 ppp): 0 is no solution, above max_quality too poor."""
    return 0 < quality <= max_quality


TRUTH_MAX_QUALITY = 2  # truth is what RTK gives: fixed or float; a single-point fix is not


def parse_gnss(
    lines: Iterable[str],
    *,
    source: str = "import:rtk",
    max_quality: int = 6,
    truth_max_quality: int = TRUTH_MAX_QUALITY,
    stats: ParseStats | None = None,
) -> Iterator[GpsFix | TruthState]:
    """GNSS rows -> for each epoch a GpsFix then (Q up to ``truth_max_quality``) a
    TruthState of the same time; Q (RTKLIB's 1 fix, 2 float, ...) above ``max_quality``,
    and Q 0 (no solution), left out."""
    stats = stats if stats is not None else ParseStats()
    for line_no, cells in _rows(lines, GNSS_COLUMNS, stats):
        try:
            week = int(cells[0])
            sow, lat, lon, h = (float(x) for x in cells[1:5])
            quality, nsat = int(cells[5]), int(cells[6])
            sd_n, sd_e, _sd_u, vn, ve, vd, sd_vn, sd_ve, _sd_vu = (float(x) for x in cells[7:16])
        except ValueError as exc:
            stats.reject(line_no, str(exc))
            continue
        if not all(math.isfinite(v) for v in (sow, lat, lon, h)):
            stats.reject(line_no, "non-finite time or position")
            continue
        if not solution_kept(quality, max_quality):
            continue
        fix = make_fix(
            gps_to_utc_ns(week, sow), week=week, sow=sow, lat_deg=lat, lon_deg=lon, h_m=h,
            quality=quality, nsat=nsat, sd_ne=(sd_n, sd_e), vel_ned=(vn, ve, vd),
            sd_vel=max(sd_vn, sd_ve), source=source,
        )  # fmt: skip
        yield from epoch_records(fix, quality, truth_max_quality, stats)


def epoch_records(
    fix: GpsFix, quality: int, truth_max_quality: int, stats: ParseStats
) -> tuple[GpsFix | TruthState, ...]:
    """A kept solution epoch as both parsers give it: its GpsFix, then (Q up to
    ``truth_max_quality``) its TruthState; nothing when it is not later than the last
    epoch kept (``ParseStats.in_order``)."""
    time_ns = fix.time_utc_ns
    assert time_ns is not None  # every layout has a time
    if not stats.in_order(time_ns):
        return ()
    stats.records += 1
    if quality > truth_max_quality:
        return (fix,)
    truth = TruthState(
        time_ns=time_ns,
        lat_rad=fix.lat_rad if fix.lat_rad is not None else 0.0,
        lon_rad=fix.lon_rad if fix.lon_rad is not None else 0.0,
        alt_m=fix.alt_m if fix.alt_m is not None else 0.0,
        vel_n=fix.vel_n,
        vel_e=fix.vel_e,
        source=fix.source,
    )
    return fix, truth


def make_fix(
    time_ns: int,
    *,
    week: int,
    sow: float,
    lat_deg: float,
    lon_deg: float,
    h_m: float,
    quality: int,
    nsat: int,
    sd_ne: tuple[float, float],
    vel_ned: tuple[float, float, float],
    sd_vel: float,
    source: str,
) -> GpsFix:
    """One GpsFix from a solution epoch (shared by the CSV and .pos parsers)."""
    vn, ve, vd = vel_ned
    return GpsFix(
        stamp=Stamp(arrival_ns=time_ns, time_ns=time_ns, quality=TimeQuality.PPS_LOCKED),
        source=source,
        time_utc_ns=time_ns,
        fix_mode=FixMode.FIX_3D if quality > 0 else FixMode.NO_FIX,
        lat_rad=math.radians(lat_deg),
        lon_rad=math.radians(lon_deg),
        alt_m=h_m,
        speed_mps=math.hypot(vn, ve),
        track_rad=math.atan2(ve, vn) % (2 * math.pi),
        vel_n=vn,
        vel_e=ve,
        vel_d=vd,
        num_sats=nsat,
        sigma_n_m=sd_ne[0],
        sigma_e_m=sd_ne[1],
        sigma_vel_mps=sd_vel,
        gps_week=week,
        gps_tow_s=sow,
    )
