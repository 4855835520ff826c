"""``memsnav export FILE --format csv|geojson|gpx``: positions and poses of a recording."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from recorder.export import FORMATS, export
from recorder.mcapscan import NotMcapError
from recorder.partial import refuse_writing_over_an_input, write_text_when_finished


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
        if args.output:
            refuse_writing_over_an_input(args.output, [args.file])
        text = export(args.file, args.format, args.topics)
    except OSError as exc:
        print(f"memsnav export: {exc}", file=sys.stderr)
        return 1
    except (NotMcapError, ValueError) as exc:  # NotMcapError is a ValueError
        print(f"memsnav export: {exc}", file=sys.stderr)
        return 2
    if not args.output:
        sys.stdout.write(text)
        return 0
    try:  # whole or not at all: an earlier export of that name stays until this one is
        write_text_when_finished(Path(args.output), text)
    except OSError as exc:
        print(f"memsnav export: {args.output}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    return 0
