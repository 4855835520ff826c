"""``memsnav replay FILE.mcap -o OUT.mcap [--speed max|realtime|xN] [--config F] [--mqtt URL]``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from daemon.pipeline import NullOutput, PipelineOutput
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
from replay.mqtt import PosePublisher
from replay.pacer import parse_speed
from replay.runner import recording_config, replay


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", type=Path, metavar="FILE.mcap", help="a recording")
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="OUT.mcap",
        help="the new recording (raw, decoded, clock, poses, truth)",
    )
    parser.add_argument(
        "--speed", default="max", help="max (default), realtime, or xN (N times real time)"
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


def run(args: argparse.Namespace) -> int:
    try:
        speed = parse_speed(args.speed)
        check_input_file(args.input)
        if args.config is not None:
            check_text_file(args.config)
        check_output_path(args.output, [args.input, *([args.config] if args.config else [])])
        config = recording_config(args.input, args.config)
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
    result = summary.as_dict()
    if publisher is not None:
        result["mqtt"] = publisher.stats()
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
