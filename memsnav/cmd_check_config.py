"""``memsnav check-config``: validate a configuration file, naming the offending key.

It checks exactly what ``memsnav run`` checks before it starts: the file itself
(:func:`daemon.config.load_config`) and what it names (:func:`daemon.preflight.preflight`:
the MQTT secret and certificate files, the log file's directory, the sensor model
tried against ``[filter] model_set``).  Warnings (credentials over plain TCP, a device
not plugged in) are printed and leave the file valid.
"""

from __future__ import annotations

import argparse
import sys

from daemon.config import DEFAULT_PATH, load_config
from daemon.preflight import preflight
from drivers.tables import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path", nargs="?", default=DEFAULT_PATH, help=f"default {DEFAULT_PATH}")
    parser.add_argument(
        "--quiet", "-q", action="store_true", help="print nothing when valid (no warnings)"
    )


def run(args: argparse.Namespace) -> int:
    try:
        config = load_config(args.path)
    except ConfigError as exc:
        print(f"invalid: {exc}", file=sys.stderr)
        return 1
    verdict = preflight(config)
    if not args.quiet or verdict.errors:  # run logs the warnings too
        for warning in verdict.warnings:
            print(f"warning: {args.path}: {warning}", file=sys.stderr)
    if verdict.errors:
        for problem in verdict.errors:
            print(f"invalid: {args.path}: {problem}", file=sys.stderr)
        return 1
    if not args.quiet:
        mqtt = config.mqtt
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
        if config.daemon.run_filter:
            print(f"  sensor model: {config.daemon.sensor_model}")
        else:
            print("  sensor model: not loaded (run_filter = false)")
    return 0
