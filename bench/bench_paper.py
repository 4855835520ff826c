"""The paper's Table 4 experiment end to end, next to the paper's numbers.

``python -m bench paper [--runs 10] [--no-drive0708]``:

1. ``memsnav simulate --runs 10``: ten parking-lot drives (RGA300CA at 20 Hz, SiRF GPS
   at 1 Hz, HMR3300 at 8 Hz, PPS) with the vehicle-level sensor errors of
   ``replay/models/rga300ca-vehicle.toml``;
2. ``memsnav evaluate`` with the lab model ``rga300ca-paper`` in the filter (as the
   paper's filter had its lab-fitted models): GPS updates every 1, 5, 10, 20, 30, 60 s,
   model sets paper-gm, paper-ar, full;
3. the checks of the issue: errors grow with the interval; AR <= GM on average for
   intervals >= 5 s; ``full`` beats ``paper-ar`` at 60 s by >= 5x; the evaluation in
   <= 2 minutes;
4. the same table for the real drive0708-part1 (imported; RTK as GPS input and truth).

Tables go to BENCHMARKS.md (sections ``paper`` and ``paper-drive0708``), figures
(Figures 14-19 analogs) to docs/replay/.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from bench.report import write_section
from bench.timing import cpu_s
from memsnav.cli import main as memsnav
from replay.evaluate import evaluate
from replay.metrics import markdown_table4, shape_checks
from tests.support.shared import drive0708

REPO = Path(__file__).resolve().parent.parent
VEHICLE_MODEL = REPO / "replay" / "models" / "rga300ca-vehicle.toml"
DOCS = REPO / "docs" / "replay"
FIGURES = (
    "fig14_trajectory_1s.png",
    "fig15_trajectory_5s.png",
    "fig16_errors_1s.png",
    "fig17_errors_5s.png",
    "fig18_errors_10s.png",
    "fig19_errors_20s.png",
    "fig_errors_60s.png",
    "rms_vs_interval.png",
)
TIME_TARGET_S = 120.0


def _copy_figures(report: Path, dest: Path) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    for name in FIGURES:
        if (report / name).exists():
            shutil.copyfile(report / name, dest / name)


def _figure_links(folder: str) -> str:
    return " ".join(f"[{n.removesuffix('.png')}](docs/replay/{folder}/{n})" for n in FIGURES)


def paper_experiment(runs: int, workers: int | None, work: Path) -> tuple[int, str]:
    intervals = [1, 5, 10, 20, 30, 60]
    load_before = os.getloadavg()[0]
    t0, cpu0 = time.perf_counter(), cpu_s()
    with contextlib.redirect_stdout(io.StringIO()):
        rc = memsnav(
            [
                "simulate",
                "-o",
                str(work / "paper.mcap"),
                "--runs",
                str(runs),
                "--sensor-model",
                str(VEHICLE_MODEL),
            ]
        )
    if rc != 0:
        print("memsnav simulate failed", file=sys.stderr)
        return 1, ""
    simulate_s, t1, cpu1 = time.perf_counter() - t0, time.perf_counter(), cpu_s()
    paths = sorted(work.glob("paper-run*.mcap"))
    report = work / "report"
    result = evaluate(
        paths,
        sensor_model="rga300ca-paper",
        intervals=intervals,
        report_dir=report,
        workers=workers,
    )
    evaluate_s, cpu2 = time.perf_counter() - t1, cpu_s()
    load_after = os.getloadavg()[0]
    _copy_figures(report, DOCS / "paper")
    results = shape_checks(result.rows)
    fast = evaluate_s <= TIME_TARGET_S
    results.append(
        (
            f"evaluation ({len(paths)} drives x 6 intervals x 3 model sets) <= 2 min",
            fast,
            f"{evaluate_s:.0f} s wall, {cpu2 - cpu1:.0f} s CPU",
        )
    )
    lines = [
        "## The paper's experiment on simulated drives (`bench/bench_paper.py`)",
        "",
        f"`memsnav simulate --runs {runs} --sensor-model replay/models/rga300ca-vehicle.toml` "
        "(the paper's parking-lot drive, about 10 min each, RGA300CA 20 Hz, SiRF NMEA 1 Hz, "
        "HMR3300 8 Hz, PPS; vehicle-level accelerometer error) + `memsnav evaluate "
        "--sensor-model rga300ca-paper` (the filter gets the lab model, as the paper's did). "
        "RMS pooled over all drives; the paper's Table 4 (one set of real drives; X read as "
        "north, Y as east) alongside.",
        "",
        markdown_table4(result.rows),
        "",
        "| check | result | numbers |",
        "|---|---|---|",
        *[f"| {what} | {'PASS' if ok else 'FAIL'} | {nums} |" for what, ok, nums in results],
        "",
        f"Timing: simulate {simulate_s:.0f} s ({cpu1 - cpu0:.0f} s CPU), evaluate "
        f"{evaluate_s:.0f} s wall / {cpu2 - cpu1:.0f} s CPU on {os.cpu_count()} cores "
        f"({result.imu_samples:,} IMU samples filtered, "
        f"{result.imu_samples / max(result.filter_seconds, 1e-9):,.0f} IMU samples/s per "
        f"core in the filter). Load average {load_before:.1f} -> {load_after:.1f} during "
        "the run (the machine is shared with other engineers' tests: wall times are "
        "inflated when the load exceeds the core count; CPU time is the fair number).",
        "",
        "Horizontal RMS per drive at 60 s: "
        + "; ".join(
            f"{model}: " + ", ".join(f"{v:.0f}" for v in result.per_run.get((model, 60), []))
            for model in ("paper-ar", "paper-gm", "full")
        )
        + " m.",
        "",
        f"Figures (first drive): {_figure_links('paper')}.",
    ]
    markdown = "\n".join(lines)
    write_section("paper", markdown)
    print(markdown)
    return (0 if all(ok for _, ok, _ in results) else 1), markdown


def drive0708_experiment(workers: int | None, work: Path) -> int:
    data = drive0708()
    mcap = work / "drive0708.mcap"
    with contextlib.redirect_stdout(io.StringIO()):
        rc = memsnav(
            [
                "import",
                "--imu-csv",
                str(data / "imu.csv"),
                "--gnss-csv",
                str(data / "gnss_rtk.csv"),
                "-o",
                str(mcap),
            ]
        )
    if rc != 0:
        print("memsnav import failed", file=sys.stderr)
        return 1
    t0 = time.perf_counter()
    report = work / "report0708"
    result = evaluate([mcap], report_dir=report, workers=workers)
    seconds = time.perf_counter() - t0
    _copy_figures(report, DOCS / "drive0708")
    markdown = "\n".join(
        [
            "## Table 4 for the real drive0708-part1 (`bench/bench_paper.py`)",
            "",
            "`memsnav import` of `../shared/datasets/drive0708-part1` (TDK ICM-45686 at 100 Hz, "
            "300 s of residential streets; the RTK solution is both the GPS input and the "
            "truth; IMU mounted into the body frame, IMU times -65 ms; sensor model "
            "`icm45686-drive0708`) + `memsnav evaluate`. The paper's numbers (a different "
            "IMU, GPS and place) only for the layout.",
            "",
            markdown_table4(result.rows),
            "",
            f"Evaluation: {seconds:.0f} s wall. Figures: {_figure_links('drive0708')}.",
        ]
    )
    write_section("paper-drive0708", markdown)
    print(markdown)
    return 0


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench paper", description=__doc__)
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--workers", type=int, help="processes (default: all cores)")
    parser.add_argument("--no-drive0708", action="store_true", help="skip the real drive")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="memsnav-bench-paper-") as tmp:
        work = Path(tmp)
        rc, _ = paper_experiment(args.runs, args.workers, work)
        if not args.no_drive0708:
            rc = max(rc, drive0708_experiment(args.workers, work))
    return rc
