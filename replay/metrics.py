"""Position errors against truth, RMS tables in the paper's Table 4 layout.

Park & Gao (2008), Table 4, "Kinematic Position Errors (m)": X RMS, Y RMS and
horizontal RMS for GPS position updates every 1, 5, 10, 20, 30 and 60 s,
4th-order AR vs 1st-order GM accelerometer bias models.  The paper's error
plots (Figures 16-19) are "northing and easting position errors", so X is
read as north and Y as east.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from drivers.records import GpsFix, TruthState
from fusion import geodesy
from fusion.pose import Pose

# (model set, update interval s) -> (north RMS, east RMS, horizontal RMS), metres.
PAPER_TABLE4: dict[tuple[str, int], tuple[float, float, float]] = {
    ("paper-ar", 1): (2.2643, 4.5664, 5.0970),
    ("paper-gm", 1): (2.3521, 4.7023, 5.2578),
    ("paper-ar", 5): (3.4984, 6.5326, 7.4104),
    ("paper-gm", 5): (4.5062, 6.3012, 7.7466),
    ("paper-ar", 10): (10.9184, 9.5629, 14.5142),
    ("paper-gm", 10): (13.6273, 9.3777, 16.5422),
    ("paper-ar", 20): (31.0981, 25.9061, 40.4749),
    ("paper-gm", 20): (22.6127, 36.6627, 43.0754),
    ("paper-ar", 30): (21.2120, 76.1587, 79.0575),
    ("paper-gm", 30): (60.9515, 53.1926, 80.8983),
    ("paper-ar", 60): (111.8538, 165.9589, 200.1340),
    ("paper-gm", 60): (276.4774, 149.9599, 314.5278),
}
PAPER_INTERVALS = (1, 5, 10, 20, 30, 60)


def local_ne(
    lat_rad: NDArray[np.float64], lon_rad: NDArray[np.float64], lat0: float, lon0: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """North/east metres of points relative to an origin (fusion's tangent plane, vectorised)."""
    per_rad_lat, per_rad_lon = geodesy.radii(lat0)
    return (lat_rad - lat0) * per_rad_lat, (lon_rad - lon0) * per_rad_lon


MOVED_M = 3.0  # the truth this far from where it starts: the drive has begun (coverage)


@dataclass(frozen=True, slots=True)
class ErrorSeries:
    """North/east position error (estimate - truth) at truth epochs."""

    time_s: NDArray[np.float64]  # seconds since the drive's first truth epoch
    north_m: NDArray[np.float64]
    east_m: NDArray[np.float64]
    # of the truth epochs from the vehicle's first move on, how many there are and how many
    # have an estimate (0, 0: not counted; see coverage)
    truth_epochs: int = 0
    covered_epochs: int = 0

    @property
    def coverage(self) -> float:
        """Share of the truth epochs from the first move on with an estimate (a filter that
        started late covers less; the standstill before the drive does not count)."""
        return self.covered_epochs / self.truth_epochs if self.truth_epochs else 1.0


@dataclass(frozen=True, slots=True)
class Track:
    """A time series of geodetic positions (an estimate, a GPS solution or truth)."""

    time_ns: NDArray[np.int64]
    lat_rad: NDArray[np.float64]
    lon_rad: NDArray[np.float64]

    @staticmethod
    def of(time_ns: Sequence[int], lat_rad: Sequence[float], lon_rad: Sequence[float]) -> Track:
        return Track(
            np.asarray(time_ns, dtype=np.int64),
            np.asarray(lat_rad, dtype=np.float64),
            np.asarray(lon_rad, dtype=np.float64),
        )

    def __len__(self) -> int:
        return len(self.time_ns)


def pose_track(poses: Sequence[Pose]) -> Track:
    """The filter's estimate as a track."""
    return Track.of(
        [p.time_ns for p in poses], [p.lat_rad for p in poses], [p.lon_rad for p in poses]
    )


def truth_track(states: Sequence[TruthState]) -> Track:
    """The reference trajectory as a track."""
    return Track.of(
        [t.time_ns for t in states], [t.lat_rad for t in states], [t.lon_rad for t in states]
    )


def fix_track(fixes: Sequence[GpsFix]) -> Track:
    """GPS positions as a track; give only fixes with a position and a measurement time."""
    return Track.of(
        [f.stamp.time_ns or 0 for f in fixes],
        [f.lat_rad or 0.0 for f in fixes],
        [f.lon_rad or 0.0 for f in fixes],
    )


def position_errors(estimate: Track, truth: Track, max_gap_s: float = 1.0) -> ErrorSeries:
    """Errors of a (dense) estimate track at each truth epoch it covers.

    The estimate is interpolated linearly to the truth times; truth epochs
    outside the estimate's span, or inside a gap of more than ``max_gap_s``
    between estimates, are left out.  Times are seconds since the first
    truth epoch; the tangent plane's origin is the first truth position.
    """
    if len(truth) == 0:
        raise ValueError("no truth epochs")
    t0 = int(truth.time_ns[0])
    tt = (truth.time_ns - t0) / 1e9
    lat0, lon0 = float(truth.lat_rad[0]), float(truth.lon_rad[0])
    tn, te = local_ne(truth.lat_rad, truth.lon_rad, lat0, lon0)
    away = np.flatnonzero(np.hypot(tn, te) > MOVED_M)
    moving_from = int(away[0]) if len(away) else len(tt)  # the first epoch away from the start
    counted = len(tt) - moving_from  # the truth epochs coverage is measured against
    if len(estimate) < 2:
        empty = np.zeros(0)
        return ErrorSeries(empty, empty, empty, counted, 0)
    et = (estimate.time_ns - t0) / 1e9
    en, ee = local_ne(estimate.lat_rad, estimate.lon_rad, lat0, lon0)
    inside = (tt >= et[0]) & (tt <= et[-1])
    right = np.clip(np.searchsorted(et, tt, side="left"), 1, len(et) - 1)
    gap = et[right] - et[right - 1]
    keep = inside & (gap <= max_gap_s)
    covered = int(np.count_nonzero(keep[moving_from:]))
    tt, tn, te = tt[keep], tn[keep], te[keep]
    north, east = np.interp(tt, et, en) - tn, np.interp(tt, et, ee) - te
    return ErrorSeries(tt, north, east, counted, covered)


@dataclass(frozen=True, slots=True)
class RmsRow:
    model: str
    interval_s: int
    rms_north_m: float
    rms_east_m: float
    rms_h_m: float
    runs: int
    samples: int
    coverage: float = 1.0  # share of the truth epochs from the first move on with an estimate

    def as_json(self) -> dict[str, object]:
        """The row for JSON output; an RMS without any estimate is null (JSON has no NaN)."""
        return {
            "model": self.model,
            "interval_s": self.interval_s,
            "rms_north_m": _finite_or_none(self.rms_north_m),
            "rms_east_m": _finite_or_none(self.rms_east_m),
            "rms_h_m": _finite_or_none(self.rms_h_m),
            "runs": self.runs,
            "coverage": self.coverage,
        }


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def rms_row(model: str, interval_s: int, series: Iterable[ErrorSeries]) -> RmsRow:
    """RMS pooled over every error sample of every run (runs with no samples do not count)."""
    sum_n = sum_e = 0.0
    samples = runs = epochs = covered = 0
    for s in series:
        epochs += s.truth_epochs
        covered += s.covered_epochs
        if len(s.time_s) == 0:
            continue
        sum_n += float(np.sum(s.north_m**2))
        sum_e += float(np.sum(s.east_m**2))
        samples += len(s.time_s)
        runs += 1
    coverage = covered / epochs if epochs else 1.0
    if samples == 0:
        nan = float("nan")
        return RmsRow(model, interval_s, nan, nan, nan, 0, 0, coverage)
    rn, re = math.sqrt(sum_n / samples), math.sqrt(sum_e / samples)
    return RmsRow(model, interval_s, rn, re, math.hypot(rn, re), runs, samples, coverage)


LOW_COVERAGE = 0.9  # below this share of the truth epochs, a table says so under it


def coverage_notes(rows: Sequence[RmsRow]) -> list[str]:
    """``note:`` lines for the rows whose RMS covers too little of the drives to compare."""
    notes = []
    for row in rows:
        if row.runs == 0:
            notes.append(f"note: {row.model} at {row.interval_s} s: no estimate at all (the "
                         "filter never started on any drive)")  # fmt: skip
        elif row.coverage < LOW_COVERAGE:
            notes.append(
                f"note: {row.model} at {row.interval_s} s has an estimate at "
                f"{row.coverage:.0%} of the truth epochs (the filter started late or "
                "stopped); its RMS is over those only"
            )
    return notes


def format_table4(rows: Sequence[RmsRow], with_paper: bool = True) -> str:
    """Plain-text Table 4: one block per interval, one line per model set."""
    head = f"{'update':>8}  {'model':<9} {'north RMS':>10} {'east RMS':>10} {'horiz RMS':>10}"
    head += f" {'runs':>5}"
    if with_paper:
        head += f"  | {'paper N':>9} {'paper E':>9} {'paper H':>9}"
    lines = [head, "-" * len(head)]
    last_interval = None
    for row in sorted(rows, key=lambda r: (r.interval_s, _model_order(r.model))):
        label = f"{row.interval_s} s" if row.interval_s != last_interval else ""
        last_interval = row.interval_s
        line = (
            f"{label:>8}  {row.model:<9} {row.rms_north_m:10.2f} {row.rms_east_m:10.2f}"
            f" {row.rms_h_m:10.2f} {row.runs:5d}"
        )
        if with_paper:
            paper = PAPER_TABLE4.get((row.model, row.interval_s))
            line += "  | " + (f"{paper[0]:9.2f} {paper[1]:9.2f} {paper[2]:9.2f}" if paper else "-")
        lines.append(line.rstrip())
    return "\n".join(lines)


def markdown_table4(rows: Sequence[RmsRow], with_paper: bool = True) -> str:
    """The same table in Markdown, for docs and BENCHMARKS.md."""
    cols = ["update", "model", "north RMS (m)", "east RMS (m)", "horiz. RMS (m)", "runs"]
    if with_paper:
        cols += ["paper north", "paper east", "paper horiz."]
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in sorted(rows, key=lambda r: (r.interval_s, _model_order(r.model))):
        cells = [
            f"{row.interval_s} s",
            row.model,
            f"{row.rms_north_m:.2f}",
            f"{row.rms_east_m:.2f}",
            f"{row.rms_h_m:.2f}",
            str(row.runs),
        ]
        if with_paper:
            paper = PAPER_TABLE4.get((row.model, row.interval_s))
            cells += [f"{v:.2f}" for v in paper] if paper else ["-", "-", "-"]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


_MODEL_ORDER = ("paper-rc", "paper-ar", "paper-gm", "full")


def _model_order(model: str) -> int:
    return _MODEL_ORDER.index(model) if model in _MODEL_ORDER else len(_MODEL_ORDER)


def parse_intervals(text: str) -> tuple[int, ...]:
    """``1,5,10`` -> (1, 5, 10); whole seconds > 0, no repeats."""
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"intervals {text!r}: expected whole seconds like 1,5,10") from None
    if not values or any(v <= 0 for v in values) or len(set(values)) != len(values):
        raise ValueError(f"intervals {text!r}: expected distinct whole seconds > 0")
    return values


def _h(rows: Sequence[RmsRow], model: str, interval: int) -> float:
    return next(r.rms_h_m for r in rows if r.model == model and r.interval_s == interval)


def shape_checks(rows: Sequence[RmsRow]) -> list[tuple[str, bool, str]]:
    """The paper's shape, as the replay issue states it: (claim, holds, the numbers).

    Horizontal RMS grows with the update interval for every model set; the
    AR model is no worse than GM on average over the intervals >= 5 s; and
    ``full`` beats ``paper-ar`` at 60 s by at least 5x.
    """
    intervals = sorted({r.interval_s for r in rows})
    models = sorted({r.model for r in rows}, key=_model_order)
    out: list[tuple[str, bool, str]] = []
    for model in models:
        series = [_h(rows, model, i) for i in intervals]
        grows = all(b >= a for a, b in itertools.pairwise(series))
        numbers = " < ".join(f"{v:.1f}" for v in series)
        out.append((f"{model}: horizontal RMS grows with the interval", grows, numbers))
    long = [i for i in intervals if i >= 5]
    if {"paper-ar", "paper-gm"} <= set(models) and long:
        ar = sum(_h(rows, "paper-ar", i) for i in long) / len(long)
        gm = sum(_h(rows, "paper-gm", i) for i in long) / len(long)
        numbers = f"AR {ar:.3f} m, GM {gm:.3f} m ({100 * (ar - gm) / gm:+.2f} %)"
        out.append(("AR <= GM on average for intervals >= 5 s", ar <= gm, numbers))
    if {"paper-ar", "full"} <= set(models) and 60 in intervals:
        ratio = _h(rows, "paper-ar", 60) / _h(rows, "full", 60)
        out.append(("full beats paper-ar at 60 s by >= 5x", ratio >= 5.0, f"{ratio:.1f}x"))
    return out
