"""``memsnav check-config``: validate a configuration file, naming the offending key."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from daemon.config import DEFAULT_PATH, load_config
from drivers.tables import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path", nargs="?", default=DEFAULT_PATH, help=f"default {DEFAULT_PATH}")
    parser.add_argument("--quiet", "-q", action="store_true", help="print nothing when valid")


def run(args: argparse.Namespace) -> int:
    try:
        config = load_config(args.path)
    except ConfigError as exc:
        print(f"invalid: {exc}", file=sys.stderr)
        return 1
    problems = []
    mqtt = config.mqtt
    for key in ("password_file", "ca_file", "cert_file", "key_file"):
        value = getattr(mqtt, key)
        if mqtt.enabled and value is not None and not Path(value).is_file():
            problems.append(f"mqtt.{key}: {value} does not exist")
    if problems:
        for problem in problems:
            print(f"invalid: {args.path}: {problem}", file=sys.stderr)
        return 1
    if not args.quiet:
        devices = ", ".join(
            f"{name} ({dev.protocol} on {dev.port} at {dev.baud})"
            for name, dev in config.devices.items()
        )
        print(f"{args.path}: valid")
        print(f"  vehicle {config.daemon.vehicle}; devices: {devices or 'none'}")
        print(f"  pps: {config.pps.source} {config.pps.path}".rstrip())
        if mqtt.enabled:
            print(f"  mqtt: {mqtt.host}:{mqtt.port} tls={mqtt.tls} qos={mqtt.qos}")
        else:
            print("  mqtt: disabled")
        print(f"  filter: {config.filter.model_set}; recorder: {config.recorder.directory}")
    return 0
