"""Loading sensor series from CSV files (header row) and MCAP recordings.

CSV: the first row names the columns.  A time column (``time``, ``t``,
``time_s``, ``timestamp``, ``t_s`` in seconds; ``time_ns``, ``timestamp_ns``
in nanoseconds) gives the sample rate; without one, ``rate_hz`` must be
given.  Every other numeric column is a series; ``columns`` picks some.

MCAP: the ImuSample records of the IMU channel (``/imu/imu`` by default),
read with ``recorder.reader.read_messages``; each axis the device sends
(not ``None``) is a series named like the sensor-model axes (``gyro_z``,
``accel_x``...), already in SI units.  The rate comes from the measurement
times (``publish_time``).

``unit`` converts CSV values to SI at load: g and mg use standard gravity
9.80665 m/s^2.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from calibration.prepare import UNITS, ModelInputError
from drivers.records import ImuSample
from recorder.reader import read_messages

FloatArray = NDArray[np.float64]

TIME_COLUMNS_S = ("time", "t", "time_s", "timestamp", "t_s", "timestamp_s", "gps_sow_s")
TIME_COLUMNS_NS = ("time_ns", "timestamp_ns", "t_ns", "stamp_ns")
IMU_AXES = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")
DEFAULT_IMU_TOPIC = "/imu/imu"


@dataclass(frozen=True, slots=True)
class Series:
    name: str
    values: FloatArray
    rate_hz: float
    unit: str  # SI unit, or "" when unknown
    time_s: FloatArray | None = None  # seconds from the first sample, when known
    source: str = ""
    warnings: tuple[str, ...] = field(default=())


def guess_unit(name: str) -> str:
    lower = name.lower()
    if lower.startswith(("accel", "acc_", "a_")) or lower in ("ax", "ay", "az"):
        return "m/s^2"
    if lower.startswith(("gyro", "gyr_", "w_", "omega")) or lower in ("gx", "gy", "gz"):
        return "rad/s"
    return ""


def rate_from_times(time_s: FloatArray, what: str) -> tuple[float, list[str]]:
    """Sample rate from time stamps (median step) and warnings about irregular timing."""
    if time_s.size < 3:
        raise ModelInputError(f"{what}: fewer than 3 time stamps")
    steps = np.diff(time_s)
    if np.any(steps <= 0):
        raise ModelInputError(
            f"{what}: time stamps do not increase ({int(np.sum(steps <= 0))} steps <= 0)"
        )
    step = float(np.median(steps))
    warnings: list[str] = []
    gaps = int(np.sum(steps > 1.5 * step))
    if gaps:
        warnings.append(
            f"{what}: {gaps} gaps longer than 1.5 sample intervals (largest "
            f"{float(steps.max()):.3g} s); the series is treated as evenly sampled"
        )
    return 1.0 / step, warnings


def _to_si(values: FloatArray, name: str, unit: str | None) -> tuple[FloatArray, str]:
    if unit is None:
        return values, guess_unit(name)
    if unit not in UNITS:
        raise ModelInputError(f"unit {unit!r} is not one of {', '.join(UNITS)}")
    si, factor = UNITS[unit]
    return values * factor, si


def load_csv(
    path: str | Path,
    columns: Sequence[str] | None = None,
    rate_hz: float | None = None,
    unit: str | None = None,
    time_column: str | None = None,
    *,
    timed: bool = True,
) -> list[Series]:
    """Series of a CSV file; ``timed=False`` ignores time columns (static positions)."""
    path = Path(path)
    try:
        # utf-8-sig: Excel's "CSV UTF-8" starts with a byte-order mark
        with path.open(encoding="utf-8-sig") as f:
            header = [h.strip() for h in f.readline().strip().split(",")]
            if not header or header == [""]:
                raise ModelInputError(f"{path}: empty file (a header row is required)")
            with warnings.catch_warnings():
                # a header-only file: numpy warns, and "no data rows" below says it better
                warnings.simplefilter("ignore", UserWarning)
                data = np.loadtxt(f, delimiter=",", ndmin=2, dtype=np.float64)
    except UnicodeDecodeError:
        raise ModelInputError(
            f"{path}: not a text CSV (not UTF-8); MCAP recordings need the .mcap extension"
        ) from None
    except ValueError as exc:
        raise ModelInputError(f"{path}: not a numeric CSV below the header: {exc}") from None
    if data.shape[0] == 0:
        raise ModelInputError(f"{path}: no data rows")
    if data.shape[1] != len(header):
        raise ModelInputError(f"{path}: {len(header)} header names for {data.shape[1]} columns")
    index = {name: i for i, name in enumerate(header)}
    time_s: FloatArray | None = None
    notes: list[str] = []
    time_name: str | None = None
    if timed:
        known = TIME_COLUMNS_S + TIME_COLUMNS_NS
        time_name = time_column or next((n for n in header if n.lower() in known), None)
    if time_name is not None and time_name not in index:
        raise ModelInputError(
            f"{path}: no time column {time_name!r} (columns: {', '.join(header)})"
        )
    if time_name is not None:
        t = data[:, index[time_name]]
        t = t * 1e-9 if time_name.lower() in TIME_COLUMNS_NS else t
        time_s = t - t[0]
        measured, notes = rate_from_times(time_s, f"{path}:{time_name}")
        if rate_hz is None:
            rate_hz = measured
        elif abs(measured - rate_hz) > 0.01 * rate_hz:
            notes.append(
                f"{path}: --rate {rate_hz:g} Hz disagrees with the time column "
                f"({measured:.4g} Hz); using --rate"
            )
    if rate_hz is None:
        raise ModelInputError(f"{path}: no time column ({', '.join(TIME_COLUMNS_S)}); give --rate")
    names = list(columns) if columns else [n for n in header if n != time_name]
    out = []
    for name in names:
        if name not in index:
            raise ModelInputError(f"{path}: no column {name!r} (columns: {', '.join(header)})")
        values, si = _to_si(data[:, index[name]].copy(), name, unit)
        out.append(Series(name, values, float(rate_hz), si, time_s, str(path), tuple(notes)))
    return out


def load_mcap(
    path: str | Path,
    columns: Sequence[str] | None = None,
    topic: str = DEFAULT_IMU_TOPIC,
    rate_hz: float | None = None,
) -> list[Series]:
    samples = [
        (m.publish_time_ns, m.record)
        for m in read_messages(path, topics=[topic])
        if isinstance(m.record, ImuSample)
    ]
    if not samples:
        raise ModelInputError(f"{path}: no ImuSample records on {topic!r} (use --topic)")
    # A recording's first seconds carry coarser times (before PPS lock) that jump
    # when the timebase locks: model only the samples stamped at the best quality.
    best = max(rec.stamp.quality for _, rec in samples)
    kept = [(t, rec) for t, rec in samples if rec.stamp.quality == best]
    early: list[str] = []
    if len(kept) < len(samples):
        early.append(
            f"{path}: {len(samples) - len(kept)} IMU samples stamped below {best.name} "
            "(before the time lock) were left out"
        )
    times = [t for t, _ in kept]
    rows = [tuple(getattr(rec, a) for a in IMU_AXES) for _, rec in kept]
    t_ns = np.asarray(times, dtype=np.int64)
    time_s = (t_ns - t_ns[0]) * 1e-9
    measured, notes = rate_from_times(time_s, f"{path}:{topic}")
    notes = early + notes
    # the recording's measurement times are GPS-locked: a --rate far from them is a mistake
    if rate_hz is not None and abs(measured - rate_hz) > 0.01 * measured:
        raise ModelInputError(
            f"{path}: --rate {rate_hz:g} Hz disagrees with the recording's time stamps "
            f"({measured:.6g} Hz); drop --rate"
        )
    rate = measured if rate_hz is None else rate_hz
    wanted = list(columns) if columns else list(IMU_AXES)
    out = []
    for name in wanted:
        if name not in IMU_AXES:
            raise ModelInputError(f"{path}: {name!r} is not an IMU axis ({', '.join(IMU_AXES)})")
        i = IMU_AXES.index(name)
        column = [r[i] for r in rows]
        present = sum(v is not None for v in column)
        if present == 0:
            if columns:
                raise ModelInputError(f"{path}: the IMU does not send {name}")
            continue
        values = np.array([math.nan if v is None else v for v in column], dtype=np.float64)
        out.append(Series(name, values, rate, guess_unit(name), time_s, str(path), tuple(notes)))
    return out


def load(
    path: str | Path,
    columns: Sequence[str] | None = None,
    rate_hz: float | None = None,
    unit: str | None = None,
    *,
    topic: str = DEFAULT_IMU_TOPIC,
    time_column: str | None = None,
) -> list[Series]:
    """Series of a CSV or MCAP file (by extension)."""
    p = Path(path)
    if not p.exists():
        raise ModelInputError(f"{p}: no such file")
    if rate_hz is not None and not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ModelInputError(f"--rate must be a positive number of Hz, got {rate_hz:g}")
    if p.suffix.lower() == ".mcap":
        if unit is not None:
            raise ModelInputError(f"{p}: recordings are in SI units already; drop --unit")
        return load_mcap(p, columns, topic, rate_hz)
    return load_csv(p, columns, rate_hz, unit, time_column)
