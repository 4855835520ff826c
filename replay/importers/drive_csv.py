"""The drive0708 CSV layout (rtklibexplorer GNSS_IMU, converted to SI) -> records.

``imu.csv`` columns (header row first)::

    gps_week, gps_sow_s, acc_x_mps2, acc_y_mps2, acc_z_mps2,
    gyro_x_radps, gyro_y_radps, gyro_z_radps, imu_counter_ms

``gnss_rtk.csv`` columns::

    gps_week, gps_sow_s, lat_deg, lon_deg, h_ellips_m, Q(1=fix;2=float), nsat,
    sd_n_m, sd_e_m, sd_u_m, vel_n_mps, vel_e_mps, vel_d_mps, sd_vn_mps, sd_ve_mps, sd_vu_mps

A header (a first line whose first cell is not a number; a UTF-8 BOM before it is
ignored) may name these columns in any order; a header that does not name exactly these
columns refuses the file.  Without a header the columns are in the order above.

IMU rows come out as ``ImuSample(variant=EXTERNAL)`` in the sensor's axes as logged, unless
``mounting_rpy_deg`` is given (then the vector is rotated into the body frame here; normally
fusion applies the mounting instead).  ``imu_time_offset_s`` is added to every IMU time (the
logger stamps IMU rows late; a negative offset moves them earlier).  Rows whose measurements
repeat the previous row's exactly (a logger artefact) and rows that do not parse are
counted and skipped; so are rows out of time order (:func:`in_time_order`).
GNSS rows give a ``GpsFix`` and, for the same epoch, a ``TruthState`` (RTK is the truth).
A GNSS row needs its time, position, Q and nsat; an empty or non-finite velocity or
standard deviation is left out of the fix (unknown), not a reason to drop the row.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

from drivers.gpstime import gps_to_utc_ns
from drivers.records import FixMode, GpsFix, ImuSample, ImuVariant, Stamp, TimeQuality, TruthState
from fusion.mounting import Rotation, rotation_rpy, rotation_rpy_deg

# rotation_rpy is re-exported for replay.importer
__all__ = ["GNSS_COLUMNS", "IMU_COLUMNS", "ParseStats", "in_time_order", "largest_sigma",
           "make_fix", "parse_gnss", "parse_imu", "records_in_time_order", "rotation_rpy",
           "solution_kept"]  # fmt: skip

T = TypeVar("T")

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

# how many rows after a row vote on whether its time fits: a run of up to half as many
# rows with a bad time is outvoted by the good rows after it
LOOKAHEAD_ROWS = 8


@dataclass
class ParseStats:
    rows: int = 0
    records: int = 0
    duplicates: int = 0
    out_of_order: int = 0  # rows skipped by in_time_order
    bad: int = 0
    errors: list[str] = field(default_factory=list)  # the first few, for the user

    def reject(self, line_no: int, why: str) -> None:
        self.bad += 1
        if len(self.errors) < 10:
            self.errors.append(f"line {line_no}: {why}")


def in_time_order(rows: Iterable[tuple[int, T]], stats: ParseStats) -> Iterator[T]:
    """The items of ``(time_ns, item)`` rows that fit the file's time line, in order; the
    others are counted in ``stats.out_of_order`` and skipped (the filter takes each stream
    in time order, and a repeated GNSS epoch would be applied twice).

    A row is skipped when its time is not later than the last row kept (a repeated epoch,
    a logger's clock stepping back), or when more of the next ``LOOKAHEAD_ROWS`` rows fall
    between the last row kept and it than after it: then it is the row that jumped ahead
    (a time an hour off, a week off by one), not the rest of the file that went back.
    Memory: the lookahead rows only."""
    window: deque[tuple[int, T]] = deque()
    last_ns: int | None = None

    def release_first() -> Iterator[T]:
        nonlocal last_ns
        time_ns, item = window.popleft()
        if _fits(time_ns, last_ns, window):  # the window holds the rows after it
            last_ns = time_ns
            stats.records += 1
            yield item
        else:
            stats.out_of_order += 1

    for row in rows:
        window.append(row)
        if len(window) > LOOKAHEAD_ROWS:
            yield from release_first()
    while window:
        yield from release_first()


def _fits(time_ns: int, last_ns: int | None, following: Iterable[tuple[int, object]]) -> bool:
    if last_ns is not None and time_ns <= last_ns:
        return False
    # the rows after it vote: between the last kept and it (it jumped ahead) or after it;
    # a repeat of its time or one before the last kept votes for neither
    between = after = 0
    for t, _ in following:
        if t > time_ns:
            after += 1
        elif t < time_ns and (last_ns is None or t > last_ns):
            between += 1
    return between <= after


def _rotate(c: Rotation, v: tuple[float, float, float]) -> tuple[float, ...]:
    return tuple(row[0] * v[0] + row[1] * v[1] + row[2] * v[2] for row in c)


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _rows(
    lines: Iterable[str], columns: tuple[str, ...], stats: ParseStats
) -> Iterator[tuple[int, list[str]]]:
    """Data rows as their cells in ``columns`` order, after a header naming them in any
    order.  A header that names other columns refuses the file (one bad row, no data
    read): which cell is which is unknown, and reading the cells in the fixed order
    would write gyros as accelerations."""
    order: list[int] | None = None
    first = True
    for line_no, line in enumerate(lines, start=1):
        text = (line.removeprefix("\ufeff") if line_no == 1 else line).strip()  # Excel's BOM
        if not text:
            continue
        cells = [c.strip() for c in text.split(",")]
        if first:
            first = False
            if not _is_number(cells[0]):
                if sorted(cells) != sorted(columns):
                    missing = [c for c in columns if c not in cells]
                    unknown = [c for c in cells if c not in columns]
                    repeated = sorted({c for c in cells if cells.count(c) > 1})
                    why = f"missing {missing}, unknown {unknown}"
                    why += f", repeated {repeated}" if repeated else ""
                    stats.reject(line_no, f"unexpected header {cells}: {why}; file not read")
                    return
                index = [cells.index(c) for c in columns]
                order = None if index == list(range(len(columns))) else index
                continue
        stats.rows += 1
        if len(cells) != len(columns):
            stats.reject(line_no, f"{len(cells)} columns, expected {len(columns)}")
            continue
        yield line_no, cells if order is None else [cells[i] for i in order]


def _finite(values: Sequence[float], what: str) -> Sequence[float]:
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"non-finite {what}")
    return values


def _optional(cell: str) -> float:
    """A cell that may be left empty: NaN, which make_fix treats as unknown."""
    return float(cell) if cell else math.nan


def parse_imu(
    lines: Iterable[str],
    *,
    imu_time_offset_s: float = 0.0,
    mounting_rpy_deg: tuple[float, float, float] | None = None,
    stats: ParseStats | None = None,
) -> Iterator[ImuSample]:
    """IMU rows -> ImuSample with ``stamp.time_ns`` (UTC ns) set."""
    stats = stats if stats is not None else ParseStats()
    rows = _imu_rows(lines, imu_time_offset_s, mounting_rpy_deg, stats)
    yield from in_time_order(rows, stats)


def _imu_rows(
    lines: Iterable[str],
    imu_time_offset_s: float,
    mounting_rpy_deg: tuple[float, float, float] | None,
    stats: ParseStats,
) -> Iterator[tuple[int, ImuSample]]:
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
            sow, ax, ay, az, gx, gy, gz = _finite([float(x) for x in cells[1:8]], "value")
            counter = int(float(cells[8]))
            time_ns = gps_to_utc_ns(week, sow + imu_time_offset_s)
        except (ValueError, OverflowError) as exc:  # int(inf), or a time too far off
            stats.reject(line_no, str(exc))
            continue
        if c is not None:
            ax, ay, az = _rotate(c, (ax, ay, az))
            gx, gy, gz = _rotate(c, (gx, gy, gz))
        sample = ImuSample(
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
        yield time_ns, sample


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
    yield from records_in_time_order(
        _gnss_epochs(lines, source, max_quality, truth_max_quality, stats), stats
    )


def records_in_time_order(
    epochs: Iterable[tuple[int, tuple[GpsFix | TruthState, ...]]], stats: ParseStats
) -> Iterator[GpsFix | TruthState]:
    """The records of ``(time_ns, records)`` solution epochs kept by in_time_order, one
    after another (both GNSS parsers give their epochs so)."""
    for epoch in in_time_order(epochs, stats):
        yield from epoch


def _gnss_epochs(
    lines: Iterable[str],
    source: str,
    max_quality: int,
    truth_max_quality: int,
    stats: ParseStats,
) -> Iterator[tuple[int, tuple[GpsFix | TruthState, ...]]]:
    for line_no, cells in _rows(lines, GNSS_COLUMNS, stats):
        try:
            week = int(cells[0])
            sow, lat, lon, h = _finite([float(x) for x in cells[1:5]], "time or position")
            quality, nsat = int(cells[5]), int(cells[6])
            sd_n, sd_e, _sd_u, vn, ve, vd, sd_vn, sd_ve, _sd_vu = (
                _optional(x) for x in cells[7:16]
            )
            time_ns = gps_to_utc_ns(week, sow)
        except (ValueError, OverflowError) as exc:
            stats.reject(line_no, str(exc))
            continue
        if not solution_kept(quality, max_quality):
            continue
        fix = make_fix(
            time_ns, week=week, sow=sow, lat_deg=lat, lon_deg=lon, h_m=h,
            quality=quality, nsat=nsat, sd_ne=(sd_n, sd_e), vel_ned=(vn, ve, vd),
            sd_vel=largest_sigma(sd_vn, sd_ve), source=source,
        )  # fmt: skip
        yield time_ns, epoch_records(fix, quality, truth_max_quality)


def epoch_records(
    fix: GpsFix, quality: int, truth_max_quality: int
) -> tuple[GpsFix | TruthState, ...]:
    """A kept solution epoch as both parsers give it: its GpsFix, then (Q up to
    ``truth_max_quality``) its TruthState."""
    if quality > truth_max_quality:
        return (fix,)
    assert fix.time_utc_ns is not None  # every layout has a time
    truth = TruthState(
        time_ns=fix.time_utc_ns,
        lat_rad=fix.lat_rad if fix.lat_rad is not None else 0.0,
        lon_rad=fix.lon_rad if fix.lon_rad is not None else 0.0,
        alt_m=fix.alt_m if fix.alt_m is not None else 0.0,
        vel_n=fix.vel_n,
        vel_e=fix.vel_e,
        source=fix.source,
    )
    return fix, truth


def largest_sigma(*sigmas: float) -> float:
    """The largest of some standard deviations; NaN (unknown) when any one is unknown."""
    return max(sigmas) if all(math.isfinite(s) for s in sigmas) else math.nan


def _known(value: float | None) -> float | None:
    return value if value is not None and math.isfinite(value) else None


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
    vel_ned: tuple[float, float, float] | None,
    sd_vel: float | None,
    source: str,
) -> GpsFix:
    """One GpsFix from a solution epoch (shared by the CSV and .pos parsers).

    A velocity with a component that is not finite is left out, with its sigma (as when
    the file has none); so is a sigma that is not finite: None is "not stated", which the
    filter replaces by its defaults, where NaN would poison its state."""
    vn = ve = vd = speed = track = sigma_vel = None
    if vel_ned is not None and all(math.isfinite(v) for v in vel_ned):
        vn, ve, vd = vel_ned
        speed, track = math.hypot(vn, ve), math.atan2(ve, vn) % (2 * math.pi)
        sigma_vel = _known(sd_vel)
    return GpsFix(
        stamp=Stamp(arrival_ns=time_ns, time_ns=time_ns, quality=TimeQuality.PPS_LOCKED),
        source=source,
        time_utc_ns=time_ns,
        fix_mode=FixMode.FIX_3D if quality > 0 else FixMode.NO_FIX,
        lat_rad=math.radians(lat_deg),
        lon_rad=math.radians(lon_deg),
        alt_m=h_m,
        speed_mps=speed,
        track_rad=track,
        vel_n=vn,
        vel_e=ve,
        vel_d=vd,
        num_sats=nsat,
        sigma_n_m=_known(sd_ne[0]),
        sigma_e_m=_known(sd_ne[1]),
        sigma_vel_mps=sigma_vel,
        gps_week=week,
        gps_tow_s=sow,
    )
