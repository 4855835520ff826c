"""``memsnav replay FILE.mcap -o OUT.mcap [--speed max|realtime|xN] [--config F] [--mqtt URL]``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from drivers.tables import ConfigError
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


def run(args: argparse.Namespace) -> int:
    try:
        speed = parse_speed(args.speed)
        config = recording_config(args.input, args.config)
    except (ValueError, ConfigError, OSError) as exc:
        print(f"memsnav replay: {exc}", file=sys.stderr)
        return 2
    if not args.decoded and not config.devices:
        print(
            f"memsnav replay: {args.input} has no recorded config naming its devices: "
            "pass --config, or --decoded",
            file=sys.stderr,
        )
        return 2
    outputs: list[PosePublisher] = []
    publisher: PosePublisher | None = None
    if args.mqtt:
        try:
            publisher = PosePublisher(args.mqtt, config)
        except ValueError as exc:
            print(f"memsnav replay: {exc}", file=sys.stderr)
            return 2
        outputs.append(publisher)
    try:
        summary = replay(
            args.input, args.output, config, speed=speed, decoded=args.decoded, outputs=outputs
        )
    except (ValueError, OSError) as exc:  # the output is the input, cannot be written, ...
        print(f"memsnav replay: {exc}", file=sys.stderr)
        return 2
    finally:
        if publisher is not None:
            publisher.close()
    report = summary.as_dict()
    if publisher is not None:
        report["mqtt"] = publisher.stats()
    print(json.dumps(report, indent=2, default=str))
    if summary.interrupted:
        return 130  # as a shell reports Ctrl-C
    return 0 if summary.events else 1
