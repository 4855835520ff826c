"""Replay throughput end to end, in IMU samples per second on one core.

``python -m bench replay [--duration 180]``: a simulated drive (``memsnav simulate``,
IMU at 20 Hz as in the paper and at 100 Hz) is replayed from its raw channels
(``memsnav replay``: MCAP read, framers + decoders, timebase, filter, MCAP write
of everything the daemon records), and the same input through each stage alone,
to show where the time goes:

* read: the raw chunks, PPS edges and truth out of the MCAP file;
* decode + timebase: the pipeline with the filter off, no output;
* + filter: the pipeline with the filter (``[filter]`` as recorded), no output;
* end to end: + the recorder's ``FileWriter`` (raw, decoded, clock, poses with
  their Foxglove views, truth, status).

Target (issue 7): >= 50,000 IMU samples/s end to end (>= 500x real time at 100 Hz).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from bench.report import write_section
from daemon.config import Config
from daemon.pipeline import Pipeline
from drivers.records import PpsEdge, RawChunk
from memsnav.cli import main as memsnav
from replay import source
from replay.runner import recording_config, replay

TARGET = 50_000.0


def _best(fn: Callable[[], object], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def stages(path: Path, repeat: int) -> dict[str, float]:
    """CPU seconds (best of ``repeat``) of each stage over the recording."""
    config = recording_config(path)
    ports = list(config.devices)
    no_filter = dataclasses.replace(
        config, daemon=dataclasses.replace(config.daemon, run_filter=False)
    )
    events = list(source.events(path, ports=ports))

    def read() -> None:
        for _ in source.events(path, ports=ports):
            pass

    def through(cfg: Config) -> None:
        pipeline = Pipeline(cfg)
        for event in events:
            item = event.item
            if isinstance(item, RawChunk):
                pipeline.feed(item.port, item.arrival_ns, item.data)
            elif isinstance(item, PpsEdge):
                pipeline.pps(item)
        pipeline.close()

    out = path.with_suffix(".replayed.mcap")
    return {
        "read": _best(read, repeat),
        "decode + timebase": _best(lambda: through(no_filter), repeat),
        "+ filter": _best(lambda: through(config), repeat),
        "end to end (memsnav replay)": _best(lambda: replay(path, out, config), repeat),
    }


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench replay", description=__doc__)
    parser.add_argument("--duration", type=float, default=180.0, help="driving time (s)")
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args(argv)
    rows = []
    end_to_end: dict[float, float] = {}
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="memsnav-bench-replay-") as tmp:
        for rate in (20.0, 100.0):
            path = Path(tmp) / f"drive{rate:g}.mcap"
            with contextlib.redirect_stdout(io.StringIO()):
                memsnav(
                    [
                        "simulate",
                        "-o",
                        str(path),
                        "--duration",
                        str(args.duration),
                        "--imu-rate",
                        str(rate),
                    ]
                )
            config = recording_config(path)
            imu = sum(
                1
                for e in source.events(path, decoded=True, ports=list(config.devices))
                if type(e.item).__name__ == "ImuSample"
            )
            span_s = imu / rate
            for stage, seconds in stages(path, args.repeat).items():
                per_s = imu / seconds
                rows.append(
                    f"| {rate:g} Hz | {stage} | {imu:,} | {seconds:.2f} | {per_s:,.0f} "
                    f"| {span_s / seconds:,.0f}x |"
                )
                end_to_end[rate] = per_s
    ok = min(end_to_end.values()) >= TARGET
    markdown = "\n".join(
        [
            "## Replay throughput (`bench/bench_replay.py`)",
            "",
            "A simulated drive (`memsnav simulate --duration "
            f"{args.duration:g}`, IMU + SiRF NMEA GPS + compass + PPS) replayed from its raw "
            "channels; CPU seconds of one process (best of "
            f"{args.repeat}). Each row adds a stage; the last is `memsnav replay` itself.",
            "",
            "| IMU rate | stage | IMU samples | CPU s | IMU samples/s | x real time |",
            "|---|---|---|---|---|---|",
            *rows,
            "",
            f"Target >= {TARGET:,.0f} IMU samples/s end to end: "
            f"{'PASS' if ok else 'FAIL'} (measured {min(end_to_end.values()):,.0f}/s). "
            f"Load average {load:.1f} at the start (shared machine; CPU time is measured, "
            "not wall time, so the numbers hold under load).",
        ]
    )
    write_section("replay", markdown)
    print(markdown)
    return 0 if ok else 1
