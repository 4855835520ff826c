"""``memsnav evaluate`` of simulated drives in one process and on a local Dask cluster.

``python -m bench batch [--drives 8] [--duration 150] [--workers 2]``

The drives are simulated once (``memsnav simulate --runs N``); evaluate then runs the
paper's experiment on them (3 model sets x 6 intervals a drive) with ``--workers 1``
(every job in this process, no Dask) and with ``--workers N`` (a LocalCluster of N
processes, started and stopped by the run: its start-up is in the time).  Scaling =
time in one process / time on N workers; the two results must be the same numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from bench.report import write_section
from memsnav.cli import main as memsnav


def _evaluate(drives: list[str], workers: int, out: Path) -> tuple[float, str]:
    args = ["evaluate", *drives, "--json", "--quiet", "--workers", str(workers)]
    start = time.perf_counter()
    saved = sys.stdout
    with open(out, "w") as sys.stdout:
        rc = memsnav(args)
    sys.stdout = saved
    seconds = time.perf_counter() - start
    if rc != 0:
        raise SystemExit(f"evaluate --workers {workers} failed ({rc})")
    return seconds, out.read_text()


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench batch")
    parser.add_argument("--drives", type=int, default=8)
    parser.add_argument("--duration", type=float, default=150.0, help="driving time a drive")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="memsnav-bench-batch-") as tmp_name:
        tmp = Path(tmp_name)
        sim = ["simulate", "-o", str(tmp / "d.mcap"), "--runs", str(args.drives)]
        if memsnav([*sim, "--duration", str(args.duration)]) != 0:
            return 1
        drives = sorted(str(p) for p in tmp.glob("d-run*.mcap"))
        load_before = os.getloadavg()
        one_s, one = _evaluate(drives, 1, tmp / "one.json")
        many_s, many = _evaluate(drives, args.workers, tmp / "many.json")
        load_after = os.getloadavg()
    same = json.loads(one) == json.loads(many)
    scaling = one_s / many_s
    jobs = args.drives * 18
    print(
        f"{args.drives} drives, {jobs} jobs: 1 process {one_s:.1f} s, {args.workers} workers "
        f"{many_s:.1f} s, scaling {scaling:.2f}x, same results: {same}"
    )
    lines = [
        "## Batch evaluate on Dask (`bench_batch.py`)",
        "",
        f"`memsnav evaluate` of {args.drives} simulated drives ({args.duration:g} s of "
        f"driving each, the paper scenario; {jobs} filter runs: 3 model sets x 6 intervals "
        "a drive, after one decoding job a drive). *1 process*: `--workers 1`, every job in "
        f"the command's own process, no Dask. *{args.workers} workers*: `--workers "
        f"{args.workers}`, a Dask LocalCluster of {args.workers} single-thread processes "
        "started and stopped inside the timed run. Target: scaling >= 1.8x on 2 cores.",
        "",
        "| run | wall (s) | scaling | same numbers |",
        "|---|---:|---:|---|",
        f"| 1 process | {one_s:.1f} | 1.00x | |",
        f"| {args.workers} workers (LocalCluster) | {many_s:.1f} | {scaling:.2f}x "
        f"| {'yes' if same else 'NO'} |",
        "",
        f"Load average (1, 5, 15 min) before: {', '.join(f'{x:.1f}' for x in load_before)}; "
        f"after: {', '.join(f'{x:.1f}' for x in load_after)} (the machine is shared with "
        "other work: a loaded machine gives a second process less than a core).",
    ]
    write_section("batch", "\n".join(lines))
    return 0 if same else 1
