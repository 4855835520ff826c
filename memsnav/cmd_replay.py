"""``memsnav replay FILE.mcap -o OUT.mcap [--speed max|realtime|xN] [--config F] [--mqtt URL]``,
``memsnav replay A.mcap B.mcap ... --output-dir DIR [--workers N | --scheduler URL]``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from daemon.foxglove import DEFAULT_LISTEN, FoxgloveConfig, FoxgloveServer
from daemon.pipeline import NullOutput, PipelineOutput
from drivers.records import TruthState
from drivers.tables import ConfigError
from fusion.pose import Pose
from memsnav.errors import (
    BAD_INPUT,
    DONE,
    FAILED,
    INTERRUPTED,
    check_input_file,
    check_text_file,
    report,
)
from memsnav.progress import bar
from recorder.partial import check_output_path
from replay import batch, source
from replay.batch_replay import ReplayJob, outputs_for, replay_all
from replay.mqtt import PosePublisher
from replay.pacer import parse_speed
from replay.runner import host_time, recording_config, replay


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "inputs",
        nargs="+",
        metavar="FILE.mcap",
        help="a recording (several, or fsspec URLs, with --output-dir)",
    )
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="OUT.mcap",
        help="the new recording (raw, decoded, clock, poses, truth)",
    )
    parser.add_argument(
        "--output-dir",
        metavar="DIR",
        help="batch: each FILE.mcap replayed into DIR/FILE.mcap, on a Dask cluster "
        "(a path or an fsspec URL; one JSON line per file)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        help="batch: local worker processes (default: all cores; 1: in this process)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="tcp://HOST:8786",
        help="batch: run on this Dask cluster instead (see docs/fleet.md)",
    )
    parser.add_argument(
        "--speed",
        help="max (default), realtime (default with --foxglove), or xN (N times real time)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="memsnav config to replay with (default: the recorded one)",
    )
    parser.add_argument(
        "--decoded",
        action="store_true",
        help="replay the decoded channels instead of the raw bytes",
    )
    parser.add_argument(
        "--mqtt",
        metavar="URL",
        help="also publish poses, e.g. mqtt://localhost:1883 (vehicle from config)",
    )
    parser.add_argument(
        "--json", action="store_true", help="print the counts as JSON (default: a summary)"
    )
    parser.add_argument(
        "--foxglove",
        nargs="?",
        const=DEFAULT_LISTEN,
        metavar="HOST:PORT",
        help=f"serve the replay to Foxglove over WebSocket (default {DEFAULT_LISTEN}), "
        "at the recording's pace; -o is then optional (docs/foxglove.md)",
    )


def run(args: argparse.Namespace) -> int:
    if args.output_dir is not None:
        return run_batch(args)
    if len(args.inputs) > 1 or (args.output is None and args.foxglove is None):
        what = "several recordings need" if len(args.inputs) > 1 else "give -o OUT.mcap, or"
        print(f"memsnav replay: {what} --output-dir DIR", file=sys.stderr)
        return 2
    args.input = Path(args.inputs[0])
    try:
        speed = parse_speed(args.speed or ("realtime" if args.foxglove else "max"))
        check_input_file(args.input)
        if args.config is not None:
            check_text_file(args.config)
        if args.output is not None:
            check_output_path(args.output, [args.input, *([args.config] if args.config else [])])
        config = recording_config(args.input, args.config)
        live = None if args.foxglove is None else FoxgloveConfig(True, args.foxglove)
    except (ValueError, ConfigError, OSError) as exc:
        return report("replay", exc, BAD_INPUT)
    if not args.decoded and not config.devices:
        return report(
            "replay",
            f"{args.input} has no recorded config naming its devices: pass --config, or --decoded",
            BAD_INPUT,
        )
    outputs: list[PipelineOutput] = []
    publisher: PosePublisher | None = None
    server: FoxgloveServer | None = None
    if live is not None:
        offset = _arrival_to_log_offset(args.input)
        server = FoxgloveServer(live, lambda host_ns: host_ns + offset, "memsnav replay")
        try:
            server.start()
        except (RuntimeError, OSError, ValueError) as exc:  # the port is taken, ...
            print(f"memsnav replay: --foxglove {args.foxglove}: {exc}", file=sys.stderr)
            return 2
        print(f"memsnav replay: serving ws://{server.stats.listening}", file=sys.stderr)
        outputs.append(server)
    if args.mqtt:
        try:
            publisher = PosePublisher(args.mqtt, config)
        except ValueError as exc:
            return report("replay", exc, BAD_INPUT)
        outputs.append(publisher)
    try:
        with bar(f"replaying {args.input.name}", unit=" poses") as progress:
            outputs.append(_PoseProgress(progress))
            summary = replay(
                args.input, args.output, config, speed=speed, decoded=args.decoded, outputs=outputs
            )
    except ValueError as exc:  # the recording's content
        return report("replay", exc, BAD_INPUT)
    except OSError as exc:  # a write that fails midway
        return report("replay", exc, FAILED)
    finally:
        if publisher is not None:
            publisher.close()
        if server is not None:
            server.close()
    result = summary.as_dict()
    if publisher is not None:
        result["mqtt"] = publisher.stats()
    if server is not None:
        result["foxglove"] = server.as_dict()
    if args.json:
        print(json.dumps(result, indent=2, default=str))
    else:
        print(
            f"{summary.output}: {summary.events} events replayed ({summary.mode}, "
            f"speed {summary.speed}): {summary.imu_samples} IMU samples, {summary.poses} "
            f"poses, {summary.late} late; {summary.wall_s:.1f} s (--json for the counts)"
        )
    if summary.interrupted:
        return INTERRUPTED
    if not summary.events:
        return report("replay", f"{args.input}: no events to replay", FAILED)
    return DONE


class _PoseProgress(NullOutput):
    """Counts the poses on the progress bar (a realtime replay takes as long as the drive)."""

    def __init__(self, progress: Any) -> None:
        self.progress = progress

    def on_pose(self, pose: Pose) -> None:
        self.progress.update()


def run_batch(args: argparse.Namespace) -> int:
    """Every input into ``--output-dir`` on a Dask cluster: one JSON line per file, in
    the order given; 2 when one failed (its line says why), 1 when one had no events."""
    refused = [
        ("-o and --output-dir", args.output is not None),
        ("--mqtt", args.mqtt is not None),
        ("--speed other than max", args.speed not in (None, "max")),
        ("--foxglove", args.foxglove is not None),
    ]
    for what, given in refused:
        if given:
            print(f"memsnav replay: {what}: not with a batch (--output-dir)", file=sys.stderr)
            return 2
    missing = batch.missing(args.inputs, args.config)
    if missing:
        print(f"memsnav replay: no such file: {', '.join(missing)}", file=sys.stderr)
        return 2
    try:
        outputs = outputs_for(args.inputs, args.output_dir)
        batch.make_directory(args.output_dir)
    except (ValueError, OSError) as exc:
        print(f"memsnav replay: {exc}", file=sys.stderr)
        return 2
    config = None if args.config is None else str(args.config)
    jobs = [
        ReplayJob(i, o, config, args.decoded) for i, o in zip(args.inputs, outputs, strict=True)
    ]
    rc = 0
    for outcome in replay_all(jobs, batch.Where(args.scheduler, args.workers), sys.stderr):
        print(json.dumps(outcome, default=str), flush=True)
        if "error" in outcome:
            print(f"memsnav replay: {outcome['input']}: {outcome['error']}", file=sys.stderr)
            rc = 2
        elif not outcome["events"]:
            rc = max(rc, 1)
    return rc


def _arrival_to_log_offset(path: Path) -> int:
    """Host arrival -> log time of the recording's first device event (what the
    recorder's clock said), for the live view's log times."""
    for event in source.events(path):
        if not isinstance(event.item, TruthState):
            return event.log_time_ns - host_time(event)
    return 0
