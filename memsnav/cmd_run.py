"""``memsnav run``: the vehicle daemon, as systemd starts it."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys

from daemon.config import DEFAULT_PATH, load_config
from daemon.logs import LogSetup
from daemon.runtime import Daemon
from drivers.tables import ConfigError
from memsnav.cmd_check_config import sensor_model_problem


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", "-c", default=DEFAULT_PATH, help=f"the TOML file (default {DEFAULT_PATH})"
    )
    parser.add_argument(
        "--summary", metavar="PATH", help="also write the final summary as JSON to PATH"
    )


def run(args: argparse.Namespace) -> int:
    try:
        config = load_config(args.config)
    except ConfigError as exc:
        print(f"memsnav run: {exc}", file=sys.stderr)
        return 2
    problem = sensor_model_problem(config)  # as check-config: one line, not a traceback
    if problem is not None:
        print(f"memsnav run: {config.source}: {problem}", file=sys.stderr)
        return 2
    logs = LogSetup(config.daemon.log_level, config.daemon.log_file)
    try:
        daemon = Daemon(config, logs=logs)
        summary = asyncio.run(daemon.run())
    finally:
        logs.close()
    if args.summary:
        with open(args.summary, "w") as f:
            json.dump(summary, f, indent=2, default=str)
    return 0
