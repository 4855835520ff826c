"""``memsnav evaluate FILE.mcap... [--intervals 1,5,10,20,30,60] [--models ...] [--report DIR]
[--workers N | --scheduler tcp://HOST:8786]``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from memsnav.errors import BAD_INPUT, check_input_file, report
from recorder.partial import check_output_dir
from replay import batch
from replay.evaluate import evaluate
from replay.metrics import format_table4, parse_intervals


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "files",
        nargs="+",
        metavar="FILE.mcap",
        help="recordings with a truth channel (simulated, or imported with RTK): paths or "
        "fsspec URLs (file://, s3://, ...) the workers can read",
    )
    parser.add_argument(
        "--intervals",
        default="1,5,10,20,30,60",
        help="GPS position update intervals, whole seconds (default: the paper's)",
    )
    parser.add_argument(
        "--models",
        default="paper-gm,paper-ar,full",
        help="filter model sets (paper-rc, paper-gm, paper-ar, full; default %(default)s)",
    )
    parser.add_argument(
        "--report",
        metavar="DIR",
        help="write table4.txt/.md, results.json and the figures (PNG) here",
    )
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="memsnav config: devices/timebase to decode, [filter] (default: recorded)",
    )
    parser.add_argument(
        "--sensor-model",
        metavar="NAME|FILE",
        help="the filter's sensor model: shipped name or TOML (default: the recorded one)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        help="local worker processes (default: all cores; 1: in this process)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="tcp://HOST:8786",
        help="run the jobs on this Dask cluster instead (see docs/fleet.md)",
    )
    parser.add_argument(
        "--raw",
        action="store_true",
        help="decode the raw device bytes again instead of the recorded decoded channels",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args: argparse.Namespace) -> int:
    try:
        intervals = parse_intervals(args.intervals)
        models = tuple(m.strip() for m in args.models.split(",") if m.strip())
    except ValueError as exc:
        print(f"memsnav evaluate: {exc}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        return report("evaluate", f"--workers {args.workers}: at least 1", BAD_INPUT)
    missing = batch.missing(args.files, args.config)
    if missing:
        return report("evaluate", f"no such file: {', '.join(missing)}", BAD_INPUT)
    try:
        for given in [*args.files, args.config]:
            if given is not None and "://" not in str(given):  # fsspec URLs: read remotely
                check_input_file(given)
        if args.report is not None and "://" not in str(args.report):
            check_output_dir(args.report)
    except ValueError as exc:  # a directory: "DIR is a directory: name a file"
        return report("evaluate", exc, BAD_INPUT)
    try:
        result = evaluate(
            args.files,
            config_path=args.config,
            sensor_model=args.sensor_model,
            models=models,
            intervals=intervals,
            report_dir=args.report,
            progress=None if args.quiet else sys.stderr,
            from_raw=args.raw,
            where=batch.Where(args.scheduler, args.workers),
        )
    except (ValueError, OSError) as exc:  # ConfigError and SensorModelError are ValueErrors
        print(f"memsnav evaluate: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result.as_json(), indent=2))
    else:
        print(
            f"Kinematic position errors (m) over {len(result.drives)} drive(s); "
            "paper: Park & Gao (2008) Table 4"
        )
        print(format_table4(result.rows))
        for note in result.notes():
            print(note)
    if not args.quiet:
        rate = result.imu_samples / result.filter_seconds if result.filter_seconds else 0.0
        print(
            f"[evaluate] done in {result.seconds:.1f} s ({rate:,.0f} IMU samples/s per core)"
            + (f"; report in {args.report}" if args.report else ""),
            file=sys.stderr,
        )
    return 0
