"""``memsnav run``: the vehicle daemon, as systemd starts it.

Before anything starts it checks what ``memsnav check-config`` checks (the file,
then :func:`daemon.preflight.preflight`), and refuses in one line per problem
with exit code 2: a config check-config accepts is one run starts with.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import sys

from daemon.config import DEFAULT_PATH, load_config
from daemon.logs import LogSetup
from daemon.preflight import preflight
from drivers.tables import ConfigError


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
    verdict = preflight(config)
    if verdict.errors:
        for problem in verdict.errors:
            print(f"memsnav run: {config.source}: {problem}", file=sys.stderr)
        return 2
    try:
        logs = LogSetup(config.daemon.log_level, config.daemon.log_file)
    except OSError as exc:  # the log file went away since the check above
        print(f"memsnav run: daemon.log_file: {exc.strerror or exc}", file=sys.stderr)
        return 2
    try:
        for warning in verdict.warnings:
            logging.getLogger("memsnav.daemon").warning("%s: %s", config.source, warning)
        # the daemon's modules are heavy (numpy, scipy): imported once the config is good
        from daemon.runtime import Daemon  # noqa: PLC0415

        try:
            daemon = Daemon(config, logs=logs)
        except ConfigError as exc:  # a secret file that went away since the check above
            print(f"memsnav run: {config.source}: {exc}", file=sys.stderr)
            return 2
        summary = asyncio.run(daemon.run())
    finally:
        logs.close()
    if args.summary:
        with open(args.summary, "w") as f:
            json.dump(summary, f, indent=2, default=str)
    return 0
