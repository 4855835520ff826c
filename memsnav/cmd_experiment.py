"""``memsnav experiment paper``: the paper's procedure end to end (replay/experiment.py).

Ten simulated static records of the truth preset are fitted as ``memsnav model``
fits (Burg at the residual-variance order, GM from the autocorrelation), the fits
are averaged as the paper did, and paper-gm, paper-ar and full run with them on
simulated kinematic drives at GPS intervals of 1-60 s: Table 4 with 95 %
confidence intervals, and AR minus GM per interval.  A short summary on stdout
by default, the whole result as JSON with ``--json``; ``--report DIR`` writes
the table, the JSON, the fitted sensor models and the figures.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from memsnav.errors import DONE, FAILED, report
from recorder.partial import check_output_dir
from replay.experiment import PAPER_INTERVALS, ExperimentConfig, run_experiment
from replay.experiment_report import summary, write_report
from replay.sim.truth import DEFAULT_PRESET, PRESETS

EXPERIMENTS = ("paper",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.ArgumentDefaultsHelpFormatter
    parser.add_argument("experiment", choices=EXPERIMENTS, help="which experiment")
    parser.add_argument("--runs", type=int, default=10, metavar="N", help="kinematic drives")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="first drive's seed")
    parser.add_argument(
        "--truth",
        choices=sorted(PRESETS),
        default=DEFAULT_PRESET,
        help="the sensor-error process the simulator draws from (docs/simulator.md)",
    )
    parser.add_argument("--static-records", type=int, default=10, metavar="N")
    parser.add_argument("--static-hours", type=float, default=8.0, metavar="H")
    parser.add_argument(
        "--warmup-cut", type=float, default=3.0, metavar="H", help="hours cut from each record"
    )
    parser.add_argument(
        "--plateau",
        type=float,
        default=0.05,
        help="residual-variance order rule: further orders gain less than this fraction",
    )
    parser.add_argument(
        "--ar-order", type=int, default=None, metavar="P", help="force this AR order"
    )
    parser.add_argument(
        "--duration", type=float, default=None, metavar="S", help="drive length (paper drive's)"
    )
    parser.add_argument(
        "--no-body-motion",
        dest="body_motion",
        action="store_false",
        help="a level, rigid car (default: the body's pitch, roll and the lot's slope)",
    )
    parser.add_argument(
        "--intervals",
        default=",".join(map(str, PAPER_INTERVALS)),
        help="GPS update intervals (s)",
    )
    parser.add_argument("--workers", type=int, default=None, metavar="N", help="default: cores")
    parser.add_argument("--report", type=Path, metavar="DIR", help="write table, JSON, figures")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args: argparse.Namespace) -> int:
    try:
        intervals = tuple(int(x) for x in args.intervals.split(",") if x.strip())
    except ValueError:
        return report("experiment", f"--intervals {args.intervals!r}: integers")
    config = ExperimentConfig(
        runs=args.runs,
        seed=args.seed,
        truth=args.truth,
        static_records=args.static_records,
        static_hours=args.static_hours,
        warmup_cut_h=args.warmup_cut,
        plateau=args.plateau,
        ar_order=args.ar_order,
        drive_duration_s=args.duration,
        body_motion=args.body_motion,
        intervals=intervals,
        workers=args.workers,
    )
    if args.workers is not None and args.workers < 1:
        return report("experiment", "--workers must be >= 1")
    try:
        config.check()
        if args.report is not None:
            check_output_dir(args.report)
    except ValueError as exc:  # OutputPathError is one
        return report("experiment", exc)

    def progress(text: str) -> None:
        if not args.quiet:
            print(f"memsnav experiment: {text}", file=sys.stderr, flush=True)

    result = run_experiment(config, progress)
    if args.report is not None:
        try:
            write_report(args.report, result)
        except OSError as exc:
            return report("experiment", f"--report {args.report}: {exc}", FAILED)
    print(json.dumps(result.to_json()) if args.json else summary(result))
    return DONE
