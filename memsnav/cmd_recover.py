"""``memsnav recover FILE [-o OUT]``: rebuild a truncated recording with every complete message."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from recorder.mcapscan import NotMcapError
from recorder.partial import refuse_writing_over_an_input
from recorder.recovery import recover, recover_in_place


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="the damaged or truncated MCAP file")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("-o", "--output", help="where to write (default: FILE-recovered.mcap)")
    where.add_argument(
        "--in-place", action="store_true", help="replace FILE (atomically, once rebuilt)"
    )


def run(args: argparse.Namespace) -> int:
    source = Path(args.file)
    try:
        if args.in_place:
            target = source
            report = recover_in_place(source)
        else:
            target = (
                Path(args.output)
                if args.output
                else source.with_name(f"{source.stem}-recovered.mcap")
            )
            try:
                refuse_writing_over_an_input(target, [source])
            except ValueError:
                print("memsnav recover: use --in-place to replace the file", file=sys.stderr)
                return 2
            report = recover(source, target)
    except OSError as exc:
        print(f"memsnav recover: {exc}", file=sys.stderr)
        return 1
    except NotMcapError as exc:  # nothing to recover, and no file written
        print(f"memsnav recover: {exc}", file=sys.stderr)
        return 2
    ended = "cleanly" if report.stopped_at is None else f"at {report.stopped_at}"
    print(
        f"{target}: {report.messages} messages on {report.channels} channels, "
        f"{report.metadata} metadata, {report.attachments} attachments; "
        f"source {'was finished' if report.was_finished else 'was not finished'}, "
        f"reading ended {ended}; {report.skipped_chunks} bad chunks skipped"
    )
    return 0
