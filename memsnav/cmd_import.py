"""``memsnav import --imu-csv IMU.csv (--gnss-csv GNSS.csv | --rtklib-pos F.pos) -o F.mcap``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from drivers.tables import ConfigError
from recorder.partial import refuse_writing_over_an_input
from replay.importer import import_dataset, load_import_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--imu-csv",
        type=Path,
        required=True,
        metavar="IMU.csv",
        help="IMU rows: gps_week, gps_sow_s, acc, gyro, counter (a header may name the "
        "columns in another order)",
    )
    gnss = parser.add_mutually_exclusive_group(required=True)
    gnss.add_argument(
        "--gnss-csv",
        type=Path,
        metavar="GNSS.csv",
        help="GNSS solution CSV (drive0708 gnss_rtk.csv layout)",
    )
    gnss.add_argument(
        "--rtklib-pos",
        type=Path,
        metavar="FILE.pos",
        help="GNSS solution as an RTKLIB .pos file (any layout, GPST, UTC or JST)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="TOML: an [import] table (see docs/replay.md) and a [filter] table "
        "recorded with the drive",
    )
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="FILE.mcap")


def run(args: argparse.Namespace) -> int:
    try:
        given = [args.imu_csv, args.gnss_csv, args.rtklib_pos, args.config]
        refuse_writing_over_an_input(args.output, [g for g in given if g is not None])
        config, filter_table = load_import_config(args.config)
        summary = import_dataset(
            args.output,
            args.imu_csv,
            gnss_csv=args.gnss_csv,
            rtklib_pos=args.rtklib_pos,
            config=config,
            filter_table=filter_table,
        )
    except (ConfigError, ValueError, OSError) as exc:
        print(f"memsnav import: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"output": str(args.output), **summary.as_dict()}, indent=2))
    for warning in summary.warnings:  # also on stderr: the JSON alone is easy to miss
        print(f"memsnav import: warning: {warning}", file=sys.stderr)
    return 0 if summary.usable else 1
