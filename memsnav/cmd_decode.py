"""``memsnav decode --protocol P FILE``: a raw device capture -> one JSON object per record.

Like gpsd's gpsdecode: records go to stdout as JSON lines, and a final JSON
summary (frames, rejected frames and dropped bytes, by reason; decoder
counts) to stderr.  ``#`` lines at the start of a gpsd capture are its
header, not receiver output; its ``Date:`` is the GPS protocols' reference date
(10-bit weeks, RMC dates) unless ``--option reference_date=...`` is given.  FILE ``-`` is
stdin; ``-o FILE`` writes the records there instead of stdout (``-o`` is the output, as
in every other command; the protocol options are ``--option`` only).

A capture that gives no record at all (garbage, or the wrong ``--protocol``) exits with
2 and a hint on stderr naming the protocols its first bytes do decode as.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tomllib
from collections import Counter
from collections.abc import Iterator
from typing import IO, Any

from drivers import registry
from drivers.base import Decoder, Framer
from drivers.gps.capture import capture_date, capture_date_problem, split_capture
from drivers.jsonout import record_to_json
from drivers.records import Record
from memsnav.errors import BAD_INPUT, DONE, check_input_file, report
from recorder.partial import check_output_path, written_when_finished

CHUNK = 4096  # fed like a serial port would: the framers do not care where chunks end
_WEEK_PROTOCOLS = ("nmea", "sirf", "gps")  # their reference_date: 10-bit weeks, RMC dates
SNIFF_BYTES = 65536  # how much of a capture the wrong-protocol hint tries each protocol on


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--protocol", required=True, choices=list(registry.PROTOCOLS), help="the device's"
    )
    parser.add_argument("file", metavar="FILE", help="capture to decode, '-' for stdin")
    parser.add_argument(
        "-o", "--output", metavar="FILE", help="write the records here (default: stdout)"
    )
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a protocol option, VALUE in TOML syntax (e.g. --option leap_seconds=18 "
        "--option reference_date='\"2005-06-08\"'; bare words are taken as strings; "
        "repeatable; default: none)",
    )


def parse_option(text: str) -> tuple[str, Any]:
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ValueError(f"option {text!r}: expected KEY=VALUE")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word
    return key.strip(), value


def decode_records(framer: Framer, decoder: Decoder, payload: bytes) -> Iterator[Record]:
    """Every record of ``payload``, fed to the framer in serial-port-sized chunks."""
    for at in range(0, len(payload), CHUNK):
        for frame in framer.feed(payload[at : at + CHUNK]):
            yield from decoder.decode(frame)
    for frame in framer.flush():
        yield from decoder.decode(frame)
    flush = getattr(decoder, "flush", None)
    if flush is not None:
        yield from flush()


def protocols_that_decode(payload: bytes, tried: str) -> list[str]:
    """The other protocols that find records in the start of ``payload`` (for the hint)."""
    head = payload[:SNIFF_BYTES]
    return [
        name
        for name in registry.PROTOCOLS
        if name != tried
        and next(
            decode_records(registry.make_framer(name), registry.make_decoder(name), head), None
        )
        is not None
    ]


def run(args: argparse.Namespace) -> int:
    try:
        options = dict(parse_option(o) for o in args.option)
        if args.file == "-":
            data = sys.stdin.buffer.read()
        else:
            data = check_input_file(args.file).read_bytes()
        output = None if args.output is None else check_output_path(args.output, [args.file])
    except (OSError, ValueError) as exc:
        return report("decode", exc, BAD_INPUT)
    header, payload = split_capture(data)
    date, problem = capture_date(header), capture_date_problem(header)
    if problem is not None and args.protocol in _WEEK_PROTOCOLS:
        print(f"memsnav decode: {args.file}: {problem}", file=sys.stderr)
    if args.protocol in _WEEK_PROTOCOLS and date and "reference_date" not in options:
        options["reference_date"] = date
    try:
        framer = registry.make_framer(args.protocol, options)
        decoder = registry.make_decoder(args.protocol, options)
    except ValueError as exc:
        return report("decode", exc, BAD_INPUT)
    counts: Counter[str] = Counter()
    with contextlib.ExitStack() as stack:
        if output is None:
            out: IO[bytes] = sys.stdout.buffer
        else:
            out = stack.enter_context(written_when_finished(output)).file

        for record in decode_records(framer, decoder, payload):
            counts[type(record).__name__] += 1
            out.write((json.dumps(record_to_json(record)) + "\n").encode())
        out.flush()
    summary: dict[str, Any] = {
        "protocol": args.protocol,
        "header_bytes": len(data) - len(payload),
        **framer.stats.as_dict(),
        "records": dict(sorted(counts.items())),
        "decoder": dict(sorted(getattr(decoder, "stats", Counter()).items())),
        "options": options,
    }
    print(json.dumps(summary), file=sys.stderr)
    if counts:
        return DONE
    others = protocols_that_decode(payload, args.protocol)
    hint = (
        f"it decodes as {' or '.join(others)}: try --protocol {others[0]}"
        if others
        else "no protocol finds records in it: is it a raw capture of the device?"
    )
    name = "stdin" if args.file == "-" else args.file
    return report("decode", f"{name}: no {args.protocol} records in {len(payload)} B; {hint}")
