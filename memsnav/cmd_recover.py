"""``memsnav recover FILE [-o OUT]``: rebuild a truncated recording with every complete message."""

from __future__ import annotations

import argparse
from pathlib import Path

from memsnav.errors import BAD_INPUT, DONE, FAILED, check_input_file, report
from recorder.mcapscan import NotMcapError
from recorder.partial import OutputPathError, check_output_path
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
        check_input_file(source)  # an empty file has nothing to recover: none written
        if args.in_place:
            target = source
            result = recover_in_place(source)
        else:
            target = (
                Path(args.output)
                if args.output
                else source.with_name(f"{source.stem}-recovered.mcap")
            )
            check_output_path(target, [source])
            result = recover(source, target)
    except OutputPathError as exc:
        hint = "; use --in-place to replace the file" if "is an input" in str(exc) else ""
        return report("recover", f"{exc}{hint}", BAD_INPUT)
    except (NotMcapError, ValueError) as exc:  # nothing to recover, and no file written
        return report("recover", exc, BAD_INPUT)
    except OSError as exc:
        return report("recover", exc, FAILED)
    ended = "cleanly" if result.stopped_at is None else f"at {result.stopped_at}"
    print(
        f"{target}: {result.messages} messages on {result.channels} channels, "
        f"{result.metadata} metadata, {result.attachments} attachments; "
        f"source {'was finished' if result.was_finished else 'was not finished'}, "
        f"reading ended {ended}; {result.skipped_chunks} bad chunks skipped"
    )
    return DONE
