"""``memsnav experiment paper`` for two truths side by side, and its 5-minute target.

``python -m bench experiment [--runs 20] [--truths pure-gm,composite]``: the paper's
procedure (replay/experiment.py) once per truth preset, as ``memsnav experiment
paper --runs N --truth PRESET`` runs it; Table 4 with 95 % CIs per truth, AR minus
GM per interval, the fitted models, and the wall and CPU time of each run against
the target (<= 5 minutes for ``--runs 20`` on this 2-core machine).  Writes the
``experiment`` section of BENCHMARKS.md and the last truth's figures to
docs/replay/experiment/.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from bench.report import write_section
from bench.timing import cpu_s
from replay.experiment import ExperimentConfig, ExperimentResult, run_experiment
from replay.experiment_report import markdown, write_report

REPO = Path(__file__).resolve().parent.parent
FIGURES = REPO / "docs" / "replay" / "experiment"
TARGET_S = 300.0


def _one(truth: str, runs: int) -> tuple[ExperimentResult, float, float, float]:
    load = os.getloadavg()[0]
    t0, cpu0 = time.perf_counter(), cpu_s()
    result = run_experiment(ExperimentConfig(runs=runs, truth=truth))
    return result, time.perf_counter() - t0, cpu_s() - cpu0, load


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench experiment")
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--truths", default="pure-gm,composite")
    args = parser.parse_args(argv)
    truths = [t for t in args.truths.split(",") if t]
    lines = [
        "## The paper's experiment, truths the filter does not know (`bench_experiment.py`)",
        "",
        f"`memsnav experiment paper --runs {args.runs} --truth PRESET` for each truth: 10 "
        "static records of 8 h at 20 Hz (first 3 h cut) fitted with `memsnav model`'s chain "
        "(Burg, residual-variance order rule at a 5 % plateau; GM from the autocorrelation), "
        "the fits averaged as the paper did, then paper-gm, paper-ar and full on simulated "
        "drives of the paper's lot (body motion on) with those fitted models. 95 % CI: "
        "Student t over the drives' horizontal RMS; AR - GM paired per drive.",
        "",
    ]
    ok = True
    for truth in truths:
        result, wall, cpu, load = _one(truth, args.runs)
        fast = wall <= TARGET_S
        ok = ok and fast
        lines += [
            f"### Truth `{truth}`",
            "",
            markdown(result),
            "",
            f"Time: {wall:.0f} s wall, {cpu:.0f} s CPU (static fits "
            f"{result.seconds['static_fits']:.0f} s, simulate {result.seconds['simulate']:.0f} s,"
            f" evaluate {result.seconds['evaluate']:.0f} s); target <= {TARGET_S:.0f} s for "
            f"{args.runs} runs: {'PASS' if fast else 'FAIL'} (load average {load:.1f} at the "
            "start: the machine may be shared, CPU time is the fair number).",
            "",
        ]
        if truth == truths[-1]:
            with tempfile.TemporaryDirectory() as tmp:
                written = write_report(Path(tmp), result)
                FIGURES.mkdir(parents=True, exist_ok=True)
                for path in written:
                    if path.suffix == ".png":
                        shutil.copy(path, FIGURES / path.name)
            lines.append(
                f"Figures ({truth}): [Table 4](docs/replay/experiment/table4.png), "
                "[residual variance](docs/replay/experiment/residual_variance.png)."
            )
            lines.append("")
    text = "\n".join(lines)
    write_section("experiment", text)
    print(text)
    return 0 if ok else 1
