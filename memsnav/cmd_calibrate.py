"""``memsnav calibrate accel|gyro|compass ...``: lab calibration (Park & Gao 2008 section 4).

Every FILE is one run; several runs give the mean and standard deviation
per parameter in the layout of the paper's Tables 2 (accelerometer) and 3
(gyro).  ``--output CAL.toml`` (accel and gyro; compass: the JSON results) writes the means (bias,
scale_factor) and the run-to-run bias std (bias_sigma) into a sensor-model
file, or over ``--base``.  That file is an intermediate: the filter's model
sets also need the noise model, which ``memsnav model --base CAL.toml``
adds.  A fitted scale factor beyond 50 % is refused, naming the ``--unit``
the values look like.

``accel static RUN.csv...``
    Columns ``accel_x, accel_y, accel_z`` (``--unit``, default m/s^2) and
    ``ref_x, ref_y, ref_z``: the reference specific force of the position
    each row was taken in, in units of local gravity (+1 = axis up, -1 =
    axis down, or cos/sin values of a tilted position).  Rows are grouped by
    reference; each group's mean is one position.  Time columns are ignored.
``accel rotating RUN...``
    CSV with a time column, or MCAP; the table turns at a constant rate about
    a horizontal axis; the rate is estimated per run.
``gyro RUN...``
    Stepped rate table, by default the paper's schedule (0 -> 80 -> -80 -> 0
    deg/s in 10 deg/s steps, 10 s settle + 10 s sample).  ``--start auto``
    searches the schedule's start within the first dwell.
``compass TURN...``
    Hard/soft-iron ellipse fit from magnetometer-mode output of a level
    360-degree turn (CSV columns ``x, y`` or MCAP ``/compass/magnetic_field``),
    and the declination (``--declination DEG``, or the WMM at ``--lat --lon
    --date``).
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from calibration import inputs, jsonout
from calibration.accel import (
    ACCEL_AXES,
    PAPER_GRAVITY,
    AxisCalibration,
    calibrate_rotating,
    calibrate_static,
    implausible_scale_factor,
    position_means,
)
from calibration.compass import fit_ellipse
from calibration.declination import declination
from calibration.gyro import (
    PAPER_SAMPLE_S,
    PAPER_SETTLE_S,
    calibrate_rate_table,
    paper_schedule_deg_s,
)
from calibration.model_file import from_calibration, load_base, merge
from calibration.prepare import UNITS, ModelInputError
from calibration.runs import AxisSummary, accel_table, gyro_table, summarize_runs
from drivers.records import MagneticField
from fusion.sensor_model import AxisModel, SensorModel, SensorModelError, dumps
from memsnav.errors import BAD_INPUT, check_input_file, report
from memsnav.progress import ticking
from recorder.mcapscan import NotMcapError
from recorder.partial import check_output_path, write_text_when_finished
from recorder.reader import read_messages

DEFAULT_COMPASS_TOPIC = "/compass/magnetic_field"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="what", required=True, metavar="accel|gyro|compass")
    accel = sub.add_parser("accel", help="accelerometer bias and scale factor")
    accel.add_argument(
        "mode",
        choices=("static", "rotating"),
        help="static: CSV columns accel_x, accel_y, accel_z and ref_x, ref_y, ref_z (the "
        "reference specific force of each row's position in g: +1 axis up, -1 down); "
        "rotating: CSV with a time column, or MCAP, on a table turning about a horizontal axis",
    )
    accel.add_argument("files", nargs="+", metavar="RUN", help="one file per run")
    accel.add_argument(
        "--axes", default=",".join(ACCEL_AXES), help="axes to calibrate (default %(default)s)"
    )
    accel.add_argument(
        "--gravity",
        type=float,
        default=PAPER_GRAVITY,
        help="local gravity, m/s^2 (default %(default)s, the paper's lab)",
    )
    _common(accel)
    gyro = sub.add_parser("gyro", help="gyro bias and scale factor from a stepped rate table")
    gyro.add_argument(
        "files", nargs="+", metavar="RUN", help="CSV (time column, or --rate) or MCAP per run"
    )
    gyro.add_argument("--column", default="gyro_z", help="gyro axis (default %(default)s)")
    gyro.add_argument(
        "--rates",
        default="paper",
        help="step rates in deg/s, comma separated, or 'paper' (33 steps; the default)",
    )
    gyro.add_argument(
        "--settle",
        type=float,
        default=PAPER_SETTLE_S,
        metavar="S",
        help="seconds skipped after each rate step while the table settles "
        "(default %(default)s, the paper's)",
    )
    gyro.add_argument(
        "--sample",
        type=float,
        default=PAPER_SAMPLE_S,
        metavar="S",
        help="seconds averaged after the settling, per step (default %(default)s)",
    )
    gyro.add_argument(
        "--start",
        default="0",
        metavar="S|auto",
        help="time of the first step from the run's start, or auto (default 0)",
    )
    gyro.add_argument(
        "--earth-rate",
        type=float,
        default=0.0,
        metavar="RAD_S",
        help="Earth rate along the table axis, added to the reference",
    )
    _common(gyro)
    compass = sub.add_parser("compass", help="hard/soft-iron fit from a 360-degree turn")
    compass.add_argument(
        "files", nargs="+", metavar="TURN", help="CSV with columns x, y (counts) or MCAP"
    )
    compass.add_argument(
        "--topic", default=DEFAULT_COMPASS_TOPIC, help="MCAP channel (default %(default)s)"
    )
    compass.add_argument(
        "--declination", type=float, metavar="DEG", help="configured declination, east positive"
    )
    compass.add_argument("--lat", type=float, metavar="DEG", help="for the WMM declination")
    compass.add_argument("--lon", type=float, metavar="DEG", help="for the WMM declination")
    compass.add_argument(
        "--alt", type=float, default=0.0, metavar="M", help="for the WMM (default 0)"
    )
    compass.add_argument("--date", metavar="YYYY-MM-DD", help="date for the WMM (default today)")
    compass.add_argument("--json", action="store_true", help="print results as JSON")
    compass.add_argument(
        "--output",
        type=Path,
        metavar="COMPASS.json",
        help="also write the results (what --json prints) to this file",
    )


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--unit", choices=list(UNITS), help="unit of CSV values (default: SI)")
    p.add_argument("--rate", type=float, metavar="HZ", help="sample rate without a time column")
    p.add_argument(
        "--topic", default=inputs.DEFAULT_IMU_TOPIC, help="MCAP channel (default %(default)s)"
    )
    p.add_argument(
        "--ddof", type=int, default=1, help="std over runs: 1 sample (default), 0 population"
    )
    p.add_argument("--json", action="store_true", help="print results as JSON")
    p.add_argument(
        "--output",
        type=Path,
        metavar="CAL.toml",
        help="write bias and scale factor to a sensor-model file (then: memsnav model --base)",
    )
    p.add_argument("--base", type=Path, metavar="MODEL.toml", help="sensor-model file to extend")


def run(args: argparse.Namespace) -> int:
    try:
        if args.what != "compass" and args.ddof not in (0, 1):
            raise ModelInputError(f"--ddof {args.ddof}: 1 (sample std) or 0 (population)")
        for path in args.files:
            check_input_file(path)
        if args.output is not None:
            base = getattr(args, "base", None)
            check_output_path(args.output, [*args.files, *([base] if base else [])])
        with ticking(f"calibrating {args.what}"):
            if args.what == "accel":
                return _accel(args)
            if args.what == "gyro":
                return _gyro(args)
            return _compass(args)
    except (ModelInputError, SensorModelError, NotMcapError, OSError, ValueError) as exc:
        return report("calibrate", f"error: {exc}", BAD_INPUT)


def _cal_json(c: AxisCalibration) -> dict[str, Any]:
    return {
        "axis": c.axis,
        "unit": c.unit,
        "bias": c.bias,
        "bias_sigma": c.bias_sigma,
        "scale_factor": c.scale_factor,
        "scale_factor_sigma": c.scale_factor_sigma,
        "residual_rms": c.residual_rms,
        "observations": c.observations,
    }


def _read_static(path: str, axes: Sequence[str], unit: str | None) -> tuple[Any, Any]:
    if Path(path).suffix.lower() == ".mcap":
        raise ModelInputError(
            f"{path}: static positions need a CSV with ref_x, ref_y, ref_z columns (the "
            "reference of each row); a recording has none (use accel rotating for MCAP)"
        )
    refs = ["ref_" + a.split("_")[-1] for a in axes]
    # static positions never use time: a time column restarting per position is fine
    loaded = inputs.load_csv(path, [*axes, *refs], 1.0, None, timed=False)
    cols = {s.name: s.values for s in loaded}
    for name, values in cols.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ModelInputError(
                f"{path}: column {name}: {bad.size} NaN or infinite values "
                f"(first in data row {int(bad[0]) + 1})"
            )
    samples = np.column_stack([cols[a] for a in axes])
    if unit is not None:
        samples = samples * UNITS[unit][1]
    reference = np.column_stack([cols[r] for r in refs])
    return samples, reference


def _accel(args: argparse.Namespace) -> int:
    axes = [a.strip() for a in args.axes.split(",") if a.strip()]
    runs: list[dict[str, AxisCalibration]] = []
    extra: list[dict[str, Any]] = []
    base = load_base(args.base) if args.base else None
    for path in args.files:
        if args.mode == "static":
            samples, reference = _read_static(path, axes, args.unit)
            means, refs, counts = position_means(samples, reference)
            try:
                run = calibrate_static(means, refs * args.gravity, axes)
            except ModelInputError as exc:
                raise ModelInputError(f"{path}: {exc}") from None
            extra.append({"positions": int(refs.shape[0]), "samples": [int(c) for c in counts]})
        else:
            series = {
                s.name: s for s in inputs.load(path, axes, args.rate, args.unit, topic=args.topic)
            }
            first = series[axes[0]]
            t = (
                first.time_s
                if first.time_s is not None
                else np.arange(first.values.size) / first.rate_hz
            )
            data = np.column_stack([series[a].values for a in axes])
            try:
                result = calibrate_rotating(t, data, axes, args.gravity)
            except ModelInputError as exc:
                raise ModelInputError(f"{path}: {exc}") from None
            run = result.axes
            extra.append({"rotation_rate_deg_s": math.degrees(result.rate_rad_s)})
        _check_scale_factors(path, run.values(), args.unit)
        runs.append(run)
    summary = summarize_runs(runs, args.ddof)
    if args.output is not None:
        _write(
            args, base, {a: from_calibration(s, _base_axis(base, a)) for a, s in summary.items()}
        )
        _warn_single_run(args, summary)
    if args.json:
        out = {
            "gravity": args.gravity,
            "runs": [
                {"file": f, **e, "axes": {a: _cal_json(c) for a, c in r.items()}}
                for f, e, r in zip(args.files, extra, runs, strict=True)
            ],
            "summary": _summary_json(summary),
        }
        print(jsonout.dumps(out))
    else:
        print(f"Accelerometer calibration, {len(runs)} run(s), gravity {args.gravity} m/s^2")
        print(accel_table(runs, args.gravity, args.ddof))
    return 0


def _summary_json(summary: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for axis, s in summary.items():
        sf = s.scale_factor
        out[axis] = {
            "unit": s.unit,
            "bias_mean": s.bias.mean,
            "bias_std": s.bias.std,
            "scale_factor_mean": None if sf is None else sf.mean,
            "scale_factor_std": None if sf is None else sf.std,
            "runs": s.bias.runs,
        }
    return out


def _gyro(args: argparse.Namespace) -> int:
    if args.rates == "paper":
        rates = [math.radians(r) for r in paper_schedule_deg_s()]
    else:
        try:
            rates = [math.radians(float(r)) for r in args.rates.split(",")]
        except ValueError:
            raise ModelInputError(f"--rates {args.rates!r}: expected numbers in deg/s") from None
    start = _start(args.start)
    base = load_base(args.base) if args.base else None
    cals: list[AxisCalibration] = []
    starts: list[float] = []
    for path in args.files:
        (series,) = inputs.load(path, [args.column], args.rate, args.unit, topic=args.topic)
        t = (
            series.time_s
            if series.time_s is not None
            else np.arange(series.values.size) / series.rate_hz
        )
        try:
            result = calibrate_rate_table(
                t,
                series.values,
                rates,
                settle_s=args.settle,
                sample_s=args.sample,
                start_s=start,
                earth_rate_rad_s=args.earth_rate,
                axis=args.column,
            )
        except ModelInputError as exc:
            raise ModelInputError(f"{path}: {exc}") from None
        _check_scale_factors(path, [result.calibration], args.unit)
        cals.append(result.calibration)
        starts.append(result.steps.start_s)
    summary = summarize_runs([{args.column: c} for c in cals], args.ddof)
    if args.output is not None:
        column = args.column
        _write(args, base, {column: from_calibration(summary[column], _base_axis(base, column))})
        _warn_single_run(args, summary)
    if args.json:
        out = {
            "steps": len(rates),
            "runs": [
                {"file": f, "start_s": s, **_cal_json(c)}
                for f, s, c in zip(args.files, starts, cals, strict=True)
            ],
            "summary": _summary_json(summary),
        }
        print(jsonout.dumps(out))
    else:
        print(f"Gyro calibration ({args.column}), {len(cals)} run(s), {len(rates)} steps")
        print(gyro_table(cals, args.ddof))
    return 0


def _start(text: str) -> float | None:
    if text == "auto":
        return None
    try:
        start = float(text)
    except ValueError:
        start = math.nan
    if not math.isfinite(start):
        raise ModelInputError(f"--start {text!r}: expected seconds from the run's start, or auto")
    return start


def _check_scale_factors(path: str, cals: Iterable[AxisCalibration], unit: str | None) -> None:
    """Refuse a scale factor no sensor has (wrong --unit), before anything is written."""
    for cal in cals:
        problem = implausible_scale_factor(cal, unit)
        if problem is not None:
            raise ModelInputError(f"{path}: {problem}")


def _warn_single_run(args: argparse.Namespace, summary: dict[str, AxisSummary]) -> None:
    """One run has no run-to-run spread: bias_sigma in the file is not a measured value."""
    for axis, s in summary.items():
        if s.bias.runs < 2:
            print(
                f"warning: {axis}: {s.bias.runs} run(s) give no run-to-run bias std; "
                f"bias_sigma in {args.output} is kept from --base or 0 "
                "(calibrate several power-cycled runs for it)",
                file=sys.stderr,
            )


def _base_axis(base: SensorModel | None, axis: str) -> AxisModel | None:
    return None if base is None else base.axes.get(axis)


def _write(args: argparse.Namespace, base: SensorModel | None, axes: dict[str, AxisModel]) -> None:
    meta = {"calibration": f"memsnav calibrate {args.what} " + " ".join(args.files)}
    write_text_when_finished(args.output, dumps(merge(base, axes, meta)))


def _date(text: str | None) -> dt.datetime:
    if text is None:
        return dt.datetime.now(dt.UTC)
    try:
        return dt.datetime.fromisoformat(text)
    except ValueError as exc:
        raise ModelInputError(f"--date {text!r}: expected YYYY-MM-DD ({exc})") from None


def _compass(args: argparse.Namespace) -> int:
    when = _date(args.date)  # before the fits, so a typo costs nothing
    results = []
    for path in args.files:
        x, y = _magnetometer(path, args.topic)
        try:
            fit = fit_ellipse(x, y)
        except ModelInputError as exc:
            raise ModelInputError(f"{path}: {exc}") from None
        results.append({"file": path, **fit.to_json()})
    decl = declination(args.declination, args.lat, args.lon, args.alt, when)
    out = {
        "turns": results,
        "declination": {
            "degrees_east": decl.degrees,
            "source": decl.source,
            "uncertainty_deg": decl.uncertainty_deg,
        },
        "heading_convention": "true = magnetic + declination (east positive); "
        "magnetic = atan2(-y, x) of corrected counts",
    }
    if args.output is not None:
        write_text_when_finished(args.output, jsonout.dumps(out) + "\n")
    if args.json:
        print(jsonout.dumps(out))
    else:
        for r in results:
            print(
                f"{r['file']}: hard iron {r['hard_iron']}, soft iron {r['soft_iron']}, "
                f"residual {r['residual_rms_counts']:.3g} counts rms "
                f"(~{r['heading_residual_rms_deg']:.2f} deg), coverage {r['coverage_deg']:.0f} deg"
            )
        source = "--declination" if decl.source == "config" else decl.source
        print(f"declination {decl.degrees:+.3f} deg (east positive) from {source}")
    return 0


def _magnetometer(path: str, topic: str) -> tuple[Any, Any]:
    if Path(path).suffix.lower() == ".mcap":
        pts = [
            (m.record.x, m.record.y)
            for m in read_messages(path, topics=[topic])
            if isinstance(m.record, MagneticField)
        ]
        if not pts:
            raise ModelInputError(f"{path}: no MagneticField records on {topic!r} (use --topic)")
        arr = np.asarray(pts, dtype=np.float64)
        return arr[:, 0], arr[:, 1]
    loaded = inputs.load_csv(path, ["x", "y"], 1.0, None, timed=False)
    cols = {s.name: s.values for s in loaded}
    return cols["x"], cols["y"]
