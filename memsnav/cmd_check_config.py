"""``memsnav check-config``: validate a configuration file, naming the offending key.

It checks what the daemon checks at start: the file itself, the MQTT credential
files, and (when the filter runs) the ``[daemon] sensor_model``, loaded as the
daemon loads it and tried against ``[filter] model_set``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from daemon.config import DEFAULT_PATH, Config, load_config
from daemon.pipeline import load_sensor_model
from drivers.tables import ConfigError
from fusion.navigator import Navigator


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
    model_problem = sensor_model_problem(config)
    if model_problem is not None:
        problems.append(model_problem)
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
        if config.daemon.run_filter:
            print(f"  sensor model: {config.daemon.sensor_model}")
        else:
            print("  sensor model: not loaded (run_filter = false)")
    return 0


def sensor_model_problem(config: Config) -> str | None:
    """Why the daemon would fail to start its filter with this sensor model, or None."""
    if not config.daemon.run_filter:
        return None  # the daemon does not load the model then
    name = config.daemon.sensor_model
    where = f"daemon.sensor_model = {name!r}"
    try:
        model = load_sensor_model(name)
    except OSError as exc:
        return f"{where}: cannot read it ({exc.strerror or exc})"
    except UnicodeDecodeError:
        return f"{where}: not a TOML file (not UTF-8 text)"
    except ValueError as exc:  # SensorModelError, naming the key
        return f"{where}: {str(exc).removeprefix(name + ': ')}"
    try:
        # the daemon's pipeline builds this navigator at start: the model set's needs
        Navigator(config.filter, model)
    except ValueError as exc:
        return f"{where}: {exc} (filter.model_set = {config.filter.model_set!r})"
    return None
