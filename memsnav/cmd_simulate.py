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
docs/simulator.md).  One line per file goes to stdout: a short summary, or with
``--json`` a JSON object (path, seed, samples per device); a progress bar on a terminal.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from daemon.pipeline import load_sensor_model
from memsnav.errors import BAD_INPUT, DONE, report
from memsnav.progress import bar, say, ticking
from recorder.partial import check_output_path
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
from replay.workers import ignore_interrupts, pool_context


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="FILE.mcap",
        help="the recording (with --runs N: FILE-run01.mcap ... beside it)",
    )
    parser.add_argument(
        "--scenario",
        default="paper",
        metavar="NAME",
        help=f"{', '.join(SCENARIOS)}, or a route .toml file (default %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="N",
        help="noise and route of the drive: the same seed, the same file (default %(default)s)",
    )
    parser.add_argument(
        "--runs",
        type=int,
        default=1,
        metavar="N",
        help="N drives, seeds SEED..SEED+N-1 (default %(default)s)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="driving time of the paper scenario / length of the static one (default 600)",
    )
    parser.add_argument(
        "--imu-rate",
        type=float,
        default=20.0,
        metavar="HZ",
        help="IMU output rate (default %(default)s, the paper's RGA300CA)",
    )
    parser.add_argument(
        "--imu-baud",
        type=int,
        default=38400,
        metavar="BAUD",
        help="IMU link (default %(default)s; 24-byte packets above ~150 Hz need 115200)",
    )
    parser.add_argument(
        "--gps", choices=("nmea", "sirf"), default="nmea", help="GPS output (default nmea)"
    )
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
    parser.add_argument(
        "--drift-ppm", type=float, default=50.0, help="host clock drift (default %(default)s)"
    )
    parser.add_argument(
        "--body-motion",
        action="store_true",
        help="body pitch/roll on the suspension and the lot's slope (gravity leaks into the "
        "horizontal accelerometers; default: a level, rigid vehicle)",
    )
    parser.add_argument(
        "--jobs", type=int, default=0, metavar="N", help="processes (default 0: one per core)"
    )
    parser.add_argument(
        "--json", action="store_true", help="one JSON object per file (default: a summary line)"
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
        raise ValueError(f"--gps-outage {text!r}: expected START:END") from None
    if end <= start:
        raise ValueError(f"--gps-outage {text!r}: END must be after START")
    return start, end


def run(args: argparse.Namespace) -> int:
    duration = args.duration
    problems = [
        ("--runs must be >= 1", args.runs < 1),
        ("--duration must be > 0", duration is not None and not duration > 0),  # 0: "unset"
        ("--imu-rate must be > 0 and finite", not 0 < args.imu_rate < math.inf),
        ("--duration must be finite", duration is not None and not math.isfinite(duration)),
        ("--imu-baud must be > 0", args.imu_baud <= 0),
        ("--drift-ppm must be finite", not math.isfinite(args.drift_ppm)),
        ("--jobs must be >= 0 (0: one per core)", args.jobs < 0),
    ]
    for message, bad in problems:
        if bad:
            return report("simulate", message, BAD_INPUT)
    try:
        outages = tuple(_outage(t) for t in args.gps_outage)
    except ValueError as exc:
        return report("simulate", exc, BAD_INPUT)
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
        for spec in specs:  # before any work: each run's file, and its .partial
            check_output_path(spec.path)
            check_output_path(f"{spec.path}.partial")
    except (ValueError, OSError) as exc:
        return report("simulate", exc, BAD_INPUT)
    jobs = args.jobs or os.cpu_count() or 1

    def show(result: dict[str, Any]) -> None:
        say(json.dumps(result) if args.json else _summary_line(result))

    try:
        if len(specs) == 1:
            with ticking(f"simulating {Path(specs[0].path).name}"):
                result = simulate_one(specs[0])
            show(result)
            return DONE
        with bar("simulating", total=len(specs), unit=" drives") as progress:
            if jobs == 1:
                for spec in specs:
                    result = simulate_one(spec)
                    progress.update()
                    show(result)
                return DONE
            # a multiprocessing pool, not concurrent.futures: leaving its block terminates
            # the workers, so Ctrl-C stops every run (the executor finished the queued ones
            # first, for half a minute, and then reported none of them)
            pool = pool_context().Pool(min(jobs, len(specs)), initializer=ignore_interrupts)
            with pool:
                for result in pool.imap(simulate_one, specs):
                    progress.update()
                    show(result)
    except KeyboardInterrupt:
        for spec in specs:  # a terminated worker leaves its unfinished .partial file
            Path(f"{spec.path}.partial").unlink(missing_ok=True)
        raise
    except LinkOverloadedError as exc:
        return report("simulate", f"{exc} (raise --imu-baud?)", BAD_INPUT)
    return DONE


def _summary_line(result: dict[str, Any]) -> str:
    samples = ", ".join(f"{n} {name}" for name, n in result["samples"].items())
    return (
        f"{result['path']}: {result['scenario']} seed {result['seed']}, "
        f"{result['duration_s']:.0f} s: {samples}, {result['pps_edges']} PPS edges"
    )
