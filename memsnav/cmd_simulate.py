"""``memsnav simulate -o FILE.mcap``: simulated drives written as recordings.

Examples::

    memsnav simulate -o drive.mcap                      # the paper's parking-lot drive, seed 0
    memsnav simulate -o paper.mcap --runs 10            # paper-run01.mcap ... paper-run10.mcap
    memsnav simulate -o static.mcap --scenario static --duration 3600
    memsnav simulate -o loop.mcap --scenario my-route.toml --gps sirf --gps-outage 120:180
    memsnav simulate -o city.mcap --scenario city --runs 20   # hard: consumer IMU, faults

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
from memsnav.progress import bar, say
from recorder.partial import check_output_path
from replay.batch import Batch, Where
from replay.sim.clock import HostClock
from replay.sim.devices import (
    DEFAULT_PORTS,
    SIRF_GPS_PORT,
    LinkOverloadedError,
    PortSpec,
    device_streams,
)
from replay.sim.scenarios import (
    HARD_DURATION_S,
    HARD_SCENARIOS,
    SCENARIOS,
    SimSetup,
    setup,
    simulate,
)
from replay.sim.sensors import BodyMotion
from replay.sim.to_mcap import write_drive_mcap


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
        help=f"{', '.join(SCENARIOS)}, or a route .toml file (default %(default)s; "
        f"hard ones: {', '.join(HARD_SCENARIOS)}: see docs/simulator.md)",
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
        help="driving time of the paper scenario / length of the static one (default 600) / "
        f"driving time of a hard scenario (default {HARD_DURATION_S:g})",
    )
    parser.add_argument(
        "--imu-rate", type=float, metavar="HZ", help="default: the scenario's (20, hard: 100)"
    )
    parser.add_argument(
        "--gps-rate", type=float, metavar="HZ", help="default: the scenario's (1, hard: 4)"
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
        metavar="NAME|FILE",
        help="shipped model name or sensor-model TOML (default: the scenario's, "
        "rga300ca-paper; hard scenarios icm45686-drive0708)",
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
        "--jobs", type=int, default=0, metavar="N", help="local processes (default 0: the cores)"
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
    imu_rate_hz: float | None  # None: the scenario's
    imu_baud: int
    gps: str
    sensor_model: str | None  # None: the scenario's
    outages: tuple[tuple[float, float], ...]
    drift_ppm: float
    body_motion: bool = False
    gps_rate_hz: float | None = None  # None: the scenario's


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


# the consumer IMU of the hard scenarios goes out as DMU-scaled packets (all six axes)
CONSUMER_IMU_OPTIONS = {"variant": "dmu-scaled", "rate_range_dps": 250.0, "g_range": 4.0}


def simulate_one(spec: RunSpec) -> dict[str, Any]:
    sim = setup(spec.scenario, spec.seed, duration_s=spec.duration_s)
    traj = sim.trajectory
    model_name = sim.sensor_model if spec.sensor_model is None else spec.sensor_model
    model = load_sensor_model(model_name)
    clock = HostClock(utc0_ns=traj.start_utc_ns, drift_ppm=spec.drift_ppm)
    drive = simulate(
        sim,
        model,
        spec.seed,
        clock=clock,
        imu_rate_hz=spec.imu_rate_hz,
        gps_rate_hz=spec.gps_rate_hz,
        extra_outages=spec.outages,
        body_motion=BodyMotion() if spec.body_motion else None,
    )
    streams = device_streams(drive, ports_for(sim, spec))
    summary = write_drive_mcap(
        spec.path,
        streams,
        scenario=spec.scenario,
        filter_sensor_model=sim.sensor_model,  # the filter's; --sensor-model is the truth's
        extra_metadata={"scenario": scenario_metadata(sim)},
    )
    return {
        "path": summary["path"],
        "scenario": spec.scenario,
        "seed": spec.seed,
        "duration_s": round(traj.duration_s, 3),
        "samples": summary["samples"],
        "pps_edges": summary["pps_edges"],
        "truth": summary["truth"],
    }


def ports_for(sim: SimSetup, spec: RunSpec) -> dict[str, PortSpec]:
    """The device ports of a scenario (the hard ones: DMU packets, SiRF binary, no compass)."""
    ports = dict(DEFAULT_PORTS)
    imu = ports["imu"]
    if sim.imu == "consumer":
        imu = dataclasses.replace(imu, options=CONSUMER_IMU_OPTIONS)
    ports["imu"] = dataclasses.replace(imu, baud=spec.imu_baud)
    if spec.gps == "sirf" or sim.imu == "consumer":  # SiRF binary carries the stated sigma
        ports["gps"] = SIRF_GPS_PORT
    if not sim.compass:
        del ports["compass"]
    return ports


def scenario_metadata(sim: SimSetup) -> dict[str, str]:
    """What was drawn for this seed, for the ``scenario`` metadata record."""
    return {
        "name": sim.name,
        "features": ",".join(sim.features),
        "imu": sim.imu,
        "gps_rate_hz": f"{sim.gps_rate_hz:g}",
        "gps_reported_sigma_m": repr(sim.gps_model.reported_sigma_m),
        "compass": str(sim.compass).lower(),
        "gps_outages": ";".join(f"{a:.1f}:{b:.1f}" for a, b in sim.gps_outages),
        "gps_jumps": ";".join(
            f"{j.start_s:.1f}+{j.fixes}:{j.north_m:.1f},{j.east_m:.1f}" for j in sim.gps_jumps
        ),
        "imu_gaps": ";".join(f"{a:.2f}:{b:.2f}" for a, b in sim.imu_gaps),
        "imu_time_offset_s": f"{sim.imu_time_offset_s:.4f}",
        "mounting_error_rpy_deg": ",".join(f"{a:.3f}" for a in sim.mounting_error_rpy_deg),
        "vibration": repr(sim.vibration) if sim.vibration else "",
        "body_motion": repr(sim.body_motion) if sim.body_motion else "",
        "imu_repeat_share": f"{sim.imu_repeat_share:g}",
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
        (
            "--imu-rate must be > 0 and finite",
            args.imu_rate is not None and not 0 < args.imu_rate < math.inf,
        ),
        (
            "--gps-rate must be > 0 and finite",
            args.gps_rate is not None and not 0 < args.gps_rate < math.inf,
        ),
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
            gps_rate_hz=args.gps_rate,
        )
        for k, path in enumerate(run_paths(args.output, args.runs))
    ]
    try:
        setup(args.scenario, args.seed, duration_s=5.0)  # a bad name fails before any work
        if args.sensor_model is not None:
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
        if len(specs) == 1 or jobs == 1:
            with bar("simulating", total=len(specs), unit=" drives") as progress:
                for spec in specs:
                    result = simulate_one(spec)
                    progress.update()
                    show(result)
            return DONE
        # a LocalCluster of --jobs processes (replay.batch); leaving the block stops the
        # workers, so Ctrl-C stops every run at once
        with (
            bar("simulating", total=len(specs), unit=" drives") as progress,
            Batch(Where(workers=args.jobs or None), len(specs)) as batch,
        ):
            handles = [batch.submit(simulate_one, spec) for spec in specs]
            for result in batch.in_order(handles):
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
