"""``memsnav export FILE --format csv|geojson|gpx``: positions and poses of a recording."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from recorder.export import FORMATS, export
from recorder.mcapscan import NotMcapError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="an MCAP recording")
    parser.add_argument("--format", choices=FORMATS, default="csv")
    parser.add_argument("-o", "--output", help="output file (default: standard output)")
    parser.add_argument(
        "--topic",
        action="append",
        dest="topics",
        help="only this channel (repeatable), e.g. /pose or /gps/fix; default: all tracks",
    )


def run(args: argparse.Namespace) -> int:
    try:
        text = export(args.file, args.format, args.topics)
    except OSError as exc:
        print(f"memsnav export: {exc}", file=sys.stderr)
        return 1
    except NotMcapError as exc:
        print(f"memsnav export: {exc}", file=sys.stderr)
        return 2
    if args.output:
        Path(args.output).write_text(text)
    else:
        sys.stdout.write(text)
    return 0
