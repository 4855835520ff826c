"""What body motion does to Table 4: level car against pitch, roll and the lot's slope.

``python -m bench bodymotion [--seeds 0,1]``: the paper's drive simulated as
``memsnav simulate`` does (default sensor model ``rga300ca-paper``), once level
and once with ``--body-motion``, evaluated as ``memsnav evaluate`` does (paper-ar,
paper-gm, full; GPS every 1, 10, 30, 60 s).  Writes the ``bodymotion`` section of
BENCHMARKS.md, which docs/simulator.md points to (a table in the docs went stale
when the filter changed; this one is rewritten by each run).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from bench.report import write_section
from fusion.models import load_default
from replay.evaluate import evaluate
from replay.sim.clock import HostClock
from replay.sim.devices import DEFAULT_PORTS, device_streams
from replay.sim.sensors import BodyMotion, simulate_drive
from replay.sim.to_mcap import write_drive_mcap
from replay.sim.trajectory import scenario

INTERVALS = (1, 10, 30, 60)
MODELS = ("paper-ar", "paper-gm", "full")


def _drive(path: Path, seed: int, body_motion: bool) -> Path:
    trajectory = scenario("paper", seed)
    drive = simulate_drive(
        trajectory,
        load_default("rga300ca-paper"),
        seed,
        clock=HostClock(utc0_ns=trajectory.start_utc_ns, drift_ppm=50.0),
        body_motion=BodyMotion() if body_motion else None,
    )
    write_drive_mcap(str(path), device_streams(drive, dict(DEFAULT_PORTS)), scenario="paper")
    return path


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench bodymotion")
    parser.add_argument("--seeds", default="0,1")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    per: dict[tuple[bool, str, int], list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for motion in (False, True):
            paths = [_drive(Path(tmp) / f"s{seed}-{motion}.mcap", seed, motion) for seed in seeds]
            result = evaluate(paths, models=MODELS, intervals=INTERVALS, progress=None)
            for (model, interval), values in result.per_run.items():
                per[(motion, model, interval)] = values
    head = "| interval | " + " | ".join(
        f"{m} {'body motion' if motion else 'level'}" for m in MODELS for motion in (False, True)
    )
    lines = [
        "## Body motion and Table 4 (`bench/bench_bodymotion.py`)",
        "",
        f"The paper's drive, seeds {', '.join(map(str, seeds))}, default sensor model "
        "(`rga300ca-paper`), level car against `--body-motion` (suspension pitch/roll, "
        "0.5 % lot slope, undulations); horizontal RMS per drive (m), as `memsnav simulate` "
        "+ `memsnav evaluate` give them.",
        "",
        head + " |",
        "|---" * (1 + 2 * len(MODELS)) + "|",
    ]
    for interval in INTERVALS:
        cells = [
            " / ".join(f"{v:.1f}" for v in per.get((motion, model, interval), []))
            for model in MODELS
            for motion in (False, True)
        ]
        lines.append(f"| {interval} s | " + " | ".join(cells) + " |")
    text = "\n".join(lines)
    write_section("bodymotion", text)
    print(text)
    return 0
