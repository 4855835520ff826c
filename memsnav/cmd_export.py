"""``memsnav export FILE --format csv|geojson|gpx``: positions and poses of a recording."""

from __future__ import annotations

import argparse
import sys

from memsnav.errors import BAD_INPUT, DONE, FAILED, check_input_file, report
from recorder.export import FORMATS, format_points, track_points
from recorder.partial import OutputPathError, check_output_path, write_text_when_finished


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="an MCAP recording")
    parser.add_argument("--format", choices=FORMATS, default="csv", help="(default csv)")
    parser.add_argument("-o", "--output", help="output file (default: standard output)")
    parser.add_argument(
        "--topic",
        action="append",
        dest="topics",
        help="only this channel (repeatable), e.g. /pose or /gps/fix; default: all tracks",
    )


def run(args: argparse.Namespace) -> int:
    try:
        check_input_file(args.file)
        output = None if args.output is None else check_output_path(args.output, [args.file])
        points = track_points(args.file, args.topics)
        if args.topics:
            found = {p.track for p in points}
            missing = [t for t in args.topics if t not in found]
            if missing:
                known = sorted({p.track for p in track_points(args.file)})
                raise ValueError(
                    f"{args.file}: no positions on {', '.join(missing)}; "
                    f"tracks in this recording: {', '.join(known) or 'none'}"
                )
        text = format_points(points, args.format)
    except (OSError, ValueError) as exc:  # NotMcapError, OutputPathError are ValueErrors
        return report("export", exc, BAD_INPUT)
    if output is None:
        sys.stdout.write(text)
        return DONE
    try:  # whole or not at all: an earlier export of that name stays until this one is
        write_text_when_finished(output, text)
    except OutputPathError as exc:
        return report("export", exc, BAD_INPUT)
    except OSError as exc:
        return report("export", f"{output}: {exc.strerror or exc}", FAILED)
    return DONE
