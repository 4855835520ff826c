"""``memsnav simulate -o FILE.mcap``: simulated drives written as recordings.

Examples::

    memsnav simulate -o drive.mcap                      # the paper's parking-lot drive, seed 0
    memsnav simulate -o paper.mcap --runs 10            # paper-run01.mcap ... paper-run10.mcap
    memsnav simulate -o static.mcap --scenario static --duration 3600
    memsnav simulate -o loop.mcap --scenario my-route.toml --gps sirf --gps-outage 120:180

With ``--runs N`` run k (1..N) uses seed ``SEED + k - 1`` and goes to
``<stem>-runKK<suffix>`` (two digits, more for N >= 100); with one run the
file is exactly ``-o``.  Runs are simulated in parallel (``--jobs``).  Each
file holds the raw device bytes, the decoded records, PPS, the clock model,
the truth and the daemon configuration for the simulated devices (see
docs/simulator.md).  A one-line JSON summary per file goes to stdout.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from daemon.pipeline import load_sensor_model
from replay.batch import Batch, Where
from replay.sim.clock import HostClock
from replay.sim.devices import (
    DEFAULT_PORTS,
    SIRF_GPS_PORT,
    LinkOverloadedError,
    device_streams,
)
from replay.sim.sensors import BodyMotion, simulate_drive
from replay.sim.to_mcap import write_drive_mcap
from replay.sim.trajectory import SCENARIOS, scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", required=True, metavar="FILE.mcap")
    parser.add_argument(
        "--scenario",
        default="paper",
        metavar="NAME",
        help=f"{', '.join(SCENARIOS)}, or a route .toml file (default %(default)s)",
    )
    parser.add_argument("--seed", type=int, default=0, metavar="N")
    parser.add_argument("--runs", type=int, default=1, metavar="N", help="N drives, seeds SEED..")
    parser.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="driving time of the paper scenario / length of the static one (default 600)",
    )
    parser.add_argument("--imu-rate", type=float, default=20.0, metavar="HZ")
    parser.add_argument(
        "--imu-baud",
        type=int,
        default=38400,
        metavar="BAUD",
        help="IMU link (default %(default)s; 24-byte packets above ~150 Hz need 115200)",
    )
    parser.add_argument("--gps", choices=("nmea", "sirf"), default="nmea", help="GPS output")
    parser.add_argument(
        "--sensor-model",
        default="rga300ca-paper",
        metavar="NAME|FILE",
        help="shipped model name or sensor-model TOML (default %(default)s)",
    )
    parser.add_argument(
        "--gps-outage",
        action="append",
        default=[],
        metavar="START:END",
        help="no GPS fix from START to END seconds after the drive's start (repeatable)",
    )
    parser.add_argument("--drift-ppm", type=float, default=50.0, help="host clock drift")
    parser.add_argument(
        "--body-motion",
        action="store_true",
        help="body pitch/roll on the suspension and the lot's slope (gravity leaks into the "
        "horizontal accelerometers; default: a level, rigid vehicle)",
    )
    parser.add_argument(
        "--jobs", type=int, default=0, metavar="N", help="local processes (0: the cores)"
    )


@dataclass(frozen=True, slots=True)
class RunSpec:
    path: str
    scenario: str
    seed: int
    duration_s: float | None
    imu_rate_hz: float
    imu_baud: int
    gps: str
    sensor_model: str
    outages: tuple[tuple[float, float], ...]
    drift_ppm: float
    body_motion: bool = False


def run_paths(output: str, runs: int) -> list[str]:
    """Where each run goes (see the module docstring)."""
    if runs == 1:
        return [output]
    path = Path(output)
    width = max(2, len(str(runs)))
    return [
        str(path.with_name(f"{path.stem}-run{k:0{width}d}{path.suffix}"))
        for k in range(1, runs + 1)
    ]


def simulate_one(spec: RunSpec) -> dict[str, Any]:
    traj = scenario(spec.scenario, spec.seed, duration_s=spec.duration_s)
    model = load_sensor_model(spec.sensor_model)
    clock = HostClock(utc0_ns=traj.start_utc_ns, drift_ppm=spec.drift_ppm)
    drive = simulate_drive(
        traj,
        model,
        spec.seed,
        imu_rate_hz=spec.imu_rate_hz,
        gps_outages=spec.outages,
        clock=clock,
        body_motion=BodyMotion() if spec.body_motion else None,
    )
    ports = dict(DEFAULT_PORTS)
    ports["imu"] = dataclasses.replace(ports["imu"], baud=spec.imu_baud)
    if spec.gps == "sirf":
        ports["gps"] = SIRF_GPS_PORT
    streams = device_streams(drive, ports)
    Path(spec.path).parent.mkdir(parents=True, exist_ok=True)
    summary = write_drive_mcap(spec.path, streams, scenario=spec.scenario)
    return {
        "path": summary["path"],
        "scenario": spec.scenario,
        "seed": spec.seed,
        "duration_s": round(traj.duration_s, 3),
        "samples": summary["samples"],
        "pps_edges": summary["pps_edges"],
        "truth": summary["truth"],
    }


def _outage(text: str) -> tuple[float, float]:
    try:
        start, end = (float(x) for x in text.split(":"))
    except ValueError:
        raise SystemExit(f"memsnav simulate: --gps-outage {text!r}: expected START:END") from None
    if end <= start:
        raise SystemExit(f"memsnav simulate: --gps-outage {text!r}: END must be after START")
    return start, end


def run(args: argparse.Namespace) -> int:
    duration = args.duration
    problems = [
        ("--runs must be >= 1", args.runs < 1),
        ("--duration must be > 0", duration is not None and not duration > 0),  # 0: "unset"
        ("--imu-rate must be > 0", not args.imu_rate > 0),
        ("--duration must be finite", duration is not None and not math.isfinite(duration)),
        ("--imu-baud must be > 0", args.imu_baud <= 0),
        ("--drift-ppm must be finite", not math.isfinite(args.drift_ppm)),
        ("--jobs must be >= 0 (0: one per core)", args.jobs < 0),
    ]
    for message, bad in problems:
        if bad:
            print(f"memsnav simulate: {message}", file=sys.stderr)
            return 2
    outages = tuple(_outage(t) for t in args.gps_outage)
    specs = [
        RunSpec(
            path=path,
            scenario=args.scenario,
            seed=args.seed + k,
            duration_s=args.duration,
            imu_rate_hz=args.imu_rate,
            imu_baud=args.imu_baud,
            gps=args.gps,
            sensor_model=args.sensor_model,
            outages=outages,
            drift_ppm=args.drift_ppm,
            body_motion=args.body_motion,
        )
        for k, path in enumerate(run_paths(args.output, args.runs))
    ]
    try:
        scenario(args.scenario, args.seed, duration_s=5.0)  # a bad name fails before any work
        load_sensor_model(args.sensor_model)
    except (ValueError, OSError) as exc:
        print(f"memsnav simulate: {exc}", file=sys.stderr)
        return 2
    try:
        # a LocalCluster of --jobs processes (replay.batch); leaving the block stops the
        # workers, so Ctrl-C stops every run at once
        with Batch(Where(workers=args.jobs or None), len(specs)) as batch:
            handles = [batch.submit(simulate_one, spec) for spec in specs]
            for result in batch.in_order(handles):
                print(json.dumps(result), flush=True)
    except KeyboardInterrupt:
        for spec in specs:  # a terminated worker leaves its unfinished .partial file
            Path(f"{spec.path}.partial").unlink(missing_ok=True)
        raise
    except LinkOverloadedError as exc:
        print(f"memsnav simulate: {exc} (raise --imu-baud?)", file=sys.stderr)
        return 2
    return 0
