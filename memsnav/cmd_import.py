"""``memsnav import --imu-csv IMU.csv (--gnss-csv GNSS.csv | --rtklib-pos F.pos) -o F.mcap``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from drivers.tables import ConfigError
from memsnav.errors import BAD_INPUT, DONE, check_text_file, report
from memsnav.progress import ticking
from recorder.partial import check_output_path
from replay.importer import ImportSummary, import_dataset, load_import_config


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
        "recorded with the drive (default: none, the defaults)",
    )
    parser.add_argument(
        "-o", "--output", type=Path, required=True, metavar="FILE.mcap", help="the recording"
    )
    parser.add_argument(
        "--json", action="store_true", help="print the counts as JSON (default: a summary)"
    )


def run(args: argparse.Namespace) -> int:
    given = [g for g in (args.imu_csv, args.gnss_csv, args.rtklib_pos, args.config) if g]
    try:
        for path in given:
            check_text_file(path)
        check_output_path(args.output, given)
        config, filter_table = load_import_config(args.config)
        with ticking(f"importing {args.imu_csv.name}"):
            summary = import_dataset(
                args.output,
                args.imu_csv,
                gnss_csv=args.gnss_csv,
                rtklib_pos=args.rtklib_pos,
                config=config,
                filter_table=filter_table,
            )
    except (ConfigError, ValueError, OSError) as exc:
        return report("import", exc, BAD_INPUT)
    if args.json:
        print(json.dumps({"output": str(args.output), **summary.as_dict()}, indent=2))
    else:
        print(_summary_line(args.output, summary))
    if not summary.usable:  # bad input: one line naming the file that gave nothing
        errors = summary.as_dict()["errors"]
        first = f"; first error: {errors[0]}" if isinstance(errors, list) and errors else ""
        empty = args.imu_csv if summary.imu_samples == 0 else (args.gnss_csv or args.rtklib_pos)
        return report(
            "import",
            f"{empty}: nothing usable ({summary.imu_samples} IMU samples, "
            f"{summary.gps_fixes} GNSS fixes; both are needed), {args.output} not written"
            f"{first}",
            BAD_INPUT,
        )
    for warning in summary.warnings:  # also on stderr: the JSON alone is easy to miss
        print(f"memsnav import: warning: {warning}", file=sys.stderr)
    return DONE


def _summary_line(output: Path, s: ImportSummary) -> str:
    skipped = (
        s.imu_stats.duplicates
        + s.imu_stats.out_of_order
        + s.imu_stats.bad
        + s.gnss_stats.out_of_order
        + s.gnss_stats.bad
        + s.gnss_outside_imu
    )
    where = f"{output}: " if s.usable else "not written: "
    return (
        f"{where}{s.imu_samples} IMU samples, {s.gps_fixes} GNSS fixes, "
        f"{s.truth_states} truth states; {skipped} rows skipped (--json for the counts)"
    )
