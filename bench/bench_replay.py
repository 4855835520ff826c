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

Target (issue 15): single-stream ``memsnav replay`` >= 100x real time at 100 Hz
(10,000 IMU samples/s end to end).  The earlier target of 50,000 IMU samples/s (500x,
issue 7) is withdrawn: the per-message pipeline stays the one exact path, and Python's
per-message floor (the bare MCAP record walk, no payload decoding) is itself only about
as fast as that target.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import os
import tempfile
from pathlib import Path
from typing import Any

from bench.report import write_section
from bench.timing import best_of_interleaved
from daemon.config import Config
from daemon.pipeline import NullOutput, Pipeline
from drivers.records import ClockState, PpsEdge, RawChunk, Record, TruthState
from fusion.pose import Pose
from memsnav.cli import main as memsnav
from recorder.mcapscan import McapScan
from recorder.writer import FileWriter
from replay import source
from replay.runner import recording_config, replay

TARGET_X_REAL_TIME = 100.0  # at 100 Hz
TARGET = TARGET_X_REAL_TIME * 100.0  # IMU samples/s end to end at 100 Hz


def stages(path: Path, repeat: int) -> dict[str, float]:
    """CPU seconds (best of ``repeat``) of each stage over the recording."""
    config = recording_config(path)
    ports = list(config.devices)
    no_filter = dataclasses.replace(
        config, daemon=dataclasses.replace(config.daemon, run_filter=False)
    )
    events = list(source.events(path, ports=ports))

    def walk() -> None:
        with open(path, "rb") as f:
            for _ in McapScan(f).messages():
                pass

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
    calls = _recorded_calls(path, config)

    def write() -> None:
        with open(out, "wb") as f:
            writer = FileWriter(f, to_utc=lambda ns: ns)
            for name, args in calls:
                getattr(writer, name)(*args)
            writer.finish()

    return best_of_interleaved(
        repeat,
        {
            "MCAP record walk alone": walk,
            "read": read,
            "decode + timebase": lambda: through(no_filter),
            "+ filter": lambda: through(config),
            "MCAP write alone": write,
            "end to end (memsnav replay)": lambda: replay(path, out, config),
        },
    )


class _CallLog(NullOutput):
    """What the pipeline hands the recorder in a replay, as FileWriter calls."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple[Any, ...]]] = []

    def on_raw(self, chunk: RawChunk) -> None:
        self.calls.append(("write_raw", (chunk,)))

    def on_record(self, port: str, record: Record) -> None:
        self.calls.append(("write_record", (port, record)))

    def on_pps(self, edge: PpsEdge) -> None:
        self.calls.append(("write_pps", (edge,)))

    def on_clock(self, state: ClockState) -> None:
        self.calls.append(("write_clock", (state,)))

    def on_pose(self, pose: Pose) -> None:
        self.calls.append(("write_pose", (pose,)))


def _recorded_calls(path: Path, config: Config) -> list[tuple[str, tuple[Any, ...]]]:
    log = _CallLog()
    replay(path, None, config, outputs=[log])
    truth = [e.item for e in source.events(path, ports=[]) if isinstance(e.item, TruthState)]
    return log.calls + [("write_truth", (t,)) for t in truth]


def _budget(rate: float, imu: int, seconds: dict[str, float]) -> str:
    def us(s: float) -> str:
        return f"{s / imu * 1e6:.1f}"

    filter_share = seconds["+ filter"] - seconds["decode + timebase"]
    return (
        f"{rate:g} Hz: walk {us(seconds['MCAP record walk alone'])}, read "
        f"{us(seconds['read'])}, decode + timebase "
        f"{us(seconds['decode + timebase'])}, filter {us(filter_share)}, write "
        f"{us(seconds['MCAP write alone'])}, end to end "
        f"{us(seconds['end to end (memsnav replay)'])}"
    )


def _split(cost: dict[float, tuple[int, float]]) -> str:
    """The end-to-end time split into a cost per IMU sample and a cost of the rest.

    The two drives differ only in the IMU rate: the GPS, compass, PPS, truth and
    poses are the same, so a straight line through the two end-to-end times gives
    what each IMU sample costs and what everything else costs per drive.
    """
    (n_low, t_low), (n_high, t_high) = cost[20.0], cost[100.0]
    per_imu = (t_high - t_low) / (n_high - n_low)
    rest = t_high - per_imu * n_high
    return (
        f"Split of the end-to-end time (a line through the two rates, same drive): each "
        f"IMU sample costs {per_imu * 1e6:.1f} us, everything else (GPS, compass, PPS, "
        f"truth, poses and their views, status) {rest:.2f} s per drive, which is "
        f"{rest / n_high * 1e6:.1f} us per IMU sample at 100 Hz, against "
        f"{1e6 / TARGET:.0f} us for everything."
    )


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench replay", description=__doc__)
    parser.add_argument("--duration", type=float, default=180.0, help="driving time (s)")
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args(argv)
    rows = []
    end_to_end: dict[float, float] = {}
    cost: dict[float, tuple[int, float]] = {}  # rate -> (IMU samples, end-to-end CPU s)
    cost_walk: dict[float, float] = {}  # rate -> IMU samples/s of the bare record walk
    budgets: list[str] = []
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
            measured = stages(path, args.repeat)
            for stage, seconds in measured.items():
                per_s = imu / seconds
                rows.append(
                    f"| {rate:g} Hz | {stage} | {imu:,} | {seconds:.2f} | {per_s:,.0f} "
                    f"| {span_s / seconds:,.0f}x |"
                )
            end_to_end[rate] = imu / measured["end to end (memsnav replay)"]
            cost_walk[rate] = imu / measured["MCAP record walk alone"]
            cost[rate] = (imu, measured["end to end (memsnav replay)"])
            budgets.append(_budget(rate, imu, measured))
    ok = end_to_end[100.0] >= TARGET  # the rate: ">= 100x real time at 100 Hz"
    walk = cost_walk[100.0]
    markdown = "\n".join(
        [
            "## Replay throughput (`bench/bench_replay.py`)",
            "",
            "A simulated drive (`memsnav simulate --duration "
            f"{args.duration:g}`, IMU + SiRF NMEA GPS + compass + PPS) replayed from its raw "
            "channels; CPU seconds of one process (best of "
            f"{args.repeat}, the stages run in turn). Each row adds a stage; the last is "
            "`memsnav replay` itself.",
            "",
            "| IMU rate | stage | IMU samples | CPU s | IMU samples/s | x real time |",
            "|---|---|---|---|---|---|",
            *rows,
            "",
            f"Target: single-stream `memsnav replay` >= {TARGET_X_REAL_TIME:.0f}x real time "
            f"at 100 Hz (>= {TARGET:,.0f} IMU samples/s end to end): "
            f"{'PASS' if ok else 'FAIL'} (measured {end_to_end[100.0]:,.0f}/s, "
            f"{end_to_end[100.0] / 100.0:,.0f}x; at 20 Hz, where "
            f"the GPS, compass and PPS weigh five times more per IMU sample, "
            f"{end_to_end[20.0]:,.0f}/s). The earlier target of 50,000 IMU samples/s (500x) "
            "is withdrawn: the per-message pipeline stays the one exact path (no second, "
            "columnar one), and the bare MCAP record walk, Python's per-message floor, "
            f"manages {walk:,.0f} IMU samples/s here on its own. "
            f"Load average {load:.1f} at the start (shared machine; CPU time is measured, "
            "not wall time, so the numbers hold under load).",
            "",
            f"Where the time goes, in CPU microseconds per IMU sample (the target allows "
            f"{1e6 / TARGET:.0f} us for everything): " + "; ".join(budgets) + ". "
            "'walk' is the MCAP record walk alone (every message of the file, no payload "
            "decoding): the floor of any design that handles messages one by one in Python. "
            "'read' is the MCAP scan and payload decoding, 'decode + timebase' the daemon's "
            "framers, decoders and timebase (daemon.pipeline), 'filter' the Kalman filter's "
            "share (fusion), 'write' the recorder's FileWriter alone (protobuf payloads, MCAP "
            "records, zstd chunks; raw chunks encoded, where the replay copies their recorded "
            "payloads).",
            "",
            _split(cost),
        ]
    )
    write_section("replay", markdown)
    print(markdown)
    return 0 if ok else 1
