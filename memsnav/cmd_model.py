"""``memsnav model FILE...``: stochastic model of static records (AR, Gauss-Markov, Allan).

Examples::

    memsnav model static.mcap --average-to 20 --report report/ --sensor-model rga.toml
    memsnav model accel.csv --column accel_x --rate 20 --max-order 20 --json
    memsnav model day1.mcap day2.mcap ... --order 4      # several records, averaged

Several FILEs are records of the same sensor: each series is modelled per
record, and the AR (at the order chosen on the first record, or --order)
and GM parameters are averaged over the records, as the paper did with 10
static datasets.  Warnings (loading, trends, implausible units, unstable
fits) go to stderr, progress too (on a terminal only); ``--json`` prints only JSON on stdout,
with each series' warnings in its ``warnings`` list.

``--sensor-model`` takes the series named like the filter's axes
(``accel_x|y|z``, ``gyro_x|y|z``); a file with none of them is refused.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np

from calibration import inputs, jsonout
from calibration.ar import DEFAULT_PLATEAU, METHODS
from calibration.correlation import GM_METHODS
from calibration.model_file import KINDS, from_series, load_base, merge
from calibration.prepare import UNITS, ModelInputError, triad_unit_warning
from calibration.progress import StderrProgress
from calibration.report import write_report
from calibration.stochastic import AveragedModel, SeriesModel, average_models, model_series
from fusion.sensor_model import AXES, AxisModel, SensorModelError, dumps
from memsnav.errors import BAD_INPUT, check_input_file, report
from memsnav.progress import on_terminal
from recorder.mcapscan import NotMcapError
from recorder.partial import check_output_dir, check_output_path, write_text_when_finished


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE", help="CSV (header row) or MCAP")
    parser.add_argument(
        "--column",
        action="append",
        metavar="NAME",
        help="series to model (repeatable; default: all)",
    )
    parser.add_argument(
        "--rate", type=float, metavar="HZ", help="sample rate when the file has no time column"
    )
    parser.add_argument(
        "--time-column",
        metavar="NAME",
        help="CSV time column in seconds (default: time, t, time_s, gps_sow_s, ...)",
    )
    parser.add_argument(
        "--unit",
        choices=list(UNITS),
        help="unit of CSV values (converted to SI); default from the column name",
    )
    parser.add_argument(
        "--topic",
        default=inputs.DEFAULT_IMU_TOPIC,
        help="IMU channel of an MCAP recording (default %(default)s)",
    )
    parser.add_argument(
        "--max-order", type=int, default=20, metavar="N", help="highest AR order tried (default 20)"
    )
    parser.add_argument(
        "--method", choices=METHODS, default="burg", help="AR estimator (default burg)"
    )
    parser.add_argument(
        "--order",
        default="residual",
        metavar="RULE|N",
        help="residual (plateau, the paper's; the default), fpe, aic, mdl, or a number",
    )
    parser.add_argument(
        "--plateau",
        type=float,
        default=DEFAULT_PLATEAU,
        metavar="FRACTION",
        help="residual variance levels off below this relative drop (default %(default)s)",
    )
    parser.add_argument(
        "--warmup",
        type=float,
        default=0.0,
        metavar="S",
        help="seconds cut from the start (warm-up)",
    )
    parser.add_argument(
        "--end",
        type=float,
        metavar="S",
        help="use each record only up to S seconds from its start",
    )
    parser.add_argument(
        "--average-to",
        type=float,
        metavar="HZ",
        help="block-average to this rate first (bias time scale)",
    )
    parser.add_argument("--no-detrend", action="store_true", help="keep the linear trend")
    parser.add_argument(
        "--gm-method", choices=GM_METHODS, default="acf", help="Gauss-Markov fit (default acf)"
    )
    parser.add_argument("--report", type=Path, metavar="DIR", help="write plots and summary.md")
    parser.add_argument("--json", action="store_true", help="print the fitted parameters as JSON")
    parser.add_argument(
        "--sensor-model",
        type=Path,
        metavar="OUT.toml",
        help="write a sensor-model file for the filter",
    )
    parser.add_argument(
        "--base",
        type=Path,
        metavar="CAL.toml",
        help="sensor-model file to extend (e.g. from memsnav calibrate)",
    )
    parser.add_argument(
        "--kind",
        choices=KINDS,
        default="auto",
        help="bias model to write into the sensor-model file (default auto)",
    )
    parser.add_argument(
        "--quiet", action="store_true", help="no progress on stderr (shown on a terminal only)"
    )


def _order(text: str) -> int | str:
    return int(text) if text.isdigit() else text


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except (ModelInputError, SensorModelError, NotMcapError, OSError, ValueError) as exc:
        return report("model", f"error: {exc}", BAD_INPUT)


def _run(args: argparse.Namespace) -> int:
    for path in args.files:
        check_input_file(path)
    if args.sensor_model is not None:
        check_output_path(args.sensor_model, [*args.files, *([args.base] if args.base else [])])
    if args.report is not None:
        check_output_dir(args.report)
    # progress on a terminal only: piped or logged, stderr keeps the warnings alone
    progress = None if args.quiet or not on_terminal() else StderrProgress("memsnav model")
    base = load_base(args.base) if args.base else None
    by_name: dict[str, list[SeriesModel]] = {}
    for path in args.files:
        loaded = inputs.load(
            path, args.column, args.rate, args.unit, topic=args.topic, time_column=args.time_column
        )
        if args.sensor_model is not None and not any(s.name in AXES for s in loaded):
            # refuse before the modelling, and before an empty file is written
            raise ModelInputError(
                f"{path}: no series is named like a sensor axis ({', '.join(AXES)}), so "
                f"--sensor-model would have no axes (series: {', '.join(s.name for s in loaded)})"
            )
        triad = triad_unit_warning({s.name: float(np.nanmean(s.values)) for s in loaded}, args.unit)
        # loading warnings are the same for every series of a file: print them once
        file_warnings: list[str] = []
        for w in [w for s in loaded for w in s.warnings] + ([f"{path}: {triad}"] if triad else []):
            if w not in file_warnings:
                file_warnings.append(w)
                print(f"warning: {w}", file=sys.stderr)
        for series in loaded:
            values = series.values
            if args.end is not None:
                values = values[: round(args.end * series.rate_hz)]
            model = model_series(
                values,
                series.rate_hz,
                name=series.name,
                unit=series.unit,
                max_order=args.max_order,
                method=args.method,
                order=_order(args.order),
                plateau=args.plateau,
                warmup_s=args.warmup,
                average_to_hz=args.average_to,
                detrend=not args.no_detrend,
                gm_method=args.gm_method,
                progress=progress,
            )
            for w in model.warnings:
                print(f"warning: {w}", file=sys.stderr)
            # the JSON's warnings: the loading ones of this series, then the model's
            mine = [w for w in file_warnings if w in series.warnings]
            if triad and series.name.startswith("accel_"):
                mine.append(f"{path}: {triad}")
            model = dataclasses.replace(model, warnings=(*mine, *model.warnings))
            by_name.setdefault(series.name, []).append(model)
    averages = {
        name: _average(models, args)
        for name, models in by_name.items()
        if len(models) > 1 and models[0].ar.order > 0
    }
    entries = [_entry(models, averages.get(name)) for name, models in by_name.items()]
    firsts = [models[0] for models in by_name.values()]
    if args.report is not None:
        written = write_report(firsts, args.report, args.files)
        if progress is not None:
            progress.note(f"report: {len(written)} files in {args.report}")
    if args.sensor_model is not None:
        axes: dict[str, AxisModel] = {}
        for models in by_name.values():
            m = models[0]
            if m.name not in AXES:
                print(
                    f"warning: {m.name!r} is not a sensor axis; left out of the sensor model",
                    file=sys.stderr,
                )
                continue
            axis = from_series(m, args.kind, base.axes.get(m.name) if base else None)
            axes[m.name] = _averaged_axis(axis, averages.get(m.name))
        meta = {"source": "memsnav model " + " ".join(str(f) for f in args.files)}
        write_text_when_finished(args.sensor_model, dumps(merge(base, axes, meta)))
    if args.json:
        print(jsonout.dumps({"series": entries}))
    else:
        for entry in entries:
            _print_entry(entry)
    return 0


def _averaged_axis(axis: AxisModel, avg: AveragedModel | None) -> AxisModel:
    """With several records, the sensor model gets the averaged AR/GM parameters."""
    if avg is None:
        return axis
    updates: dict[str, Any] = {
        "ar_coefficients": tuple(float(a) for a in avg.coefficients),
        "ar_noise_variance": avg.noise_variance,
    }
    if avg.gm_sigma is not None and avg.gm_beta_per_s is not None:
        updates.update(gm_sigma=avg.gm_sigma, gm_beta_per_s=avg.gm_beta_per_s)
    return dataclasses.replace(axis, **updates)


def _average(models: list[SeriesModel], args: argparse.Namespace) -> AveragedModel:
    first = models[0]
    return average_models(
        [m.prepared.values for m in models],
        first.prepared.rate_hz,
        first.ar.order,
        args.method,
        first.name,
    )


def _entry(models: list[SeriesModel], avg: AveragedModel | None) -> dict[str, Any]:
    entry = models[0].to_json()
    if len(models) > 1:
        entry["per_record"] = [m.to_json() for m in models]
        if avg is not None:
            entry["ar"]["coefficients"] = [float(a) for a in avg.coefficients]
            entry["ar"]["coefficients_std_over_records"] = [float(s) for s in avg.coefficients_std]
            entry["ar"]["noise_variance"] = avg.noise_variance
            entry["ar"]["stable"] = avg.stable
            if avg.gm_sigma is not None:
                entry["gauss_markov"]["sigma"] = avg.gm_sigma
                entry["gauss_markov"]["beta_per_s"] = avg.gm_beta_per_s
        entry["records"] = len(models)
    else:
        entry["records"] = 1
    return entry


def _print_entry(entry: dict[str, Any]) -> None:
    ar = entry["ar"]
    gm = entry["gauss_markov"]
    allan = entry["allan"]
    unit = entry["unit"]
    print(
        f"{entry['name']} [{unit}]: {entry['samples']} samples at {entry['model_rate_hz']:g} Hz"
        f" ({entry['records']} record(s))"
    )
    coefs = ", ".join(f"{a:.6g}" for a in ar["coefficients"]) or "white noise"
    print(
        f"  AR {ar['method']} order {ar['order']} (residual {ar['order_by']['residual']}, "
        f"FPE {ar['order_by']['fpe']}, AIC {ar['order_by']['aic']}, MDL {ar['order_by']['mdl']})"
        f": a = [{coefs}], noise variance {ar['noise_variance']:.6g}"
    )
    if gm.get("sigma") is not None:
        print(f"  Gauss-Markov: sigma {gm['sigma']:.6g} {unit}, beta {gm['beta_per_s']:.6g} 1/s")
    if "white_noise_density" in allan:
        print(
            f"  Allan: N {allan['white_noise_density']:.6g} {unit}*sqrt(s), "
            f"B {allan['bias_instability']:.6g} {unit} (floor/0.664), "
            f"K {allan['rate_random_walk']:.6g} {unit}/sqrt(s)"
        )
