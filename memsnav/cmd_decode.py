"""``memsnav decode --protocol P FILE``: a raw device capture -> one JSON object per record.

Like gpsd's gpsdecode: records go to stdout as JSON lines, and a final JSON
summary (frames, rejected frames and dropped bytes, by reason; decoder
counts) to stderr.  ``#`` lines at the start of a gpsd capture are its
header, not receiver output; its ``Date:`` is the GPS protocols' reference date
(10-bit weeks, RMC dates) unless ``-o reference_date=...`` is given.  FILE ``-`` is stdin.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from collections import Counter
from typing import Any

from drivers import registry
from drivers.gps.capture import capture_date, capture_date_problem, split_capture
from drivers.jsonout import record_to_json
from drivers.records import Record

CHUNK = 4096  # fed like a serial port would: the framers do not care where chunks end
_WEEK_PROTOCOLS = ("nmea", "sirf", "gps")  # their reference_date: 10-bit weeks, RMC dates


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--protocol", required=True, choices=list(registry.PROTOCOLS))
    parser.add_argument("file", metavar="FILE", help="capture to decode, '-' for stdin")
    parser.add_argument(
        "-o",
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a protocol option, VALUE in TOML syntax (e.g. -o leap_seconds=18 "
        "-o reference_date='\"2005-06-08\"'; bare words are taken as strings)",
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


def run(args: argparse.Namespace) -> int:
    try:
        options = dict(parse_option(o) for o in args.option)
        data = sys.stdin.buffer.read() if args.file == "-" else open(args.file, "rb").read()  # noqa: SIM115
    except (OSError, ValueError) as exc:
        print(f"memsnav decode: {exc}", file=sys.stderr)
        return 2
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
        print(f"memsnav decode: {exc}", file=sys.stderr)
        return 2
    counts: Counter[str] = Counter()
    out = sys.stdout

    def emit(records: list[Record]) -> None:
        for record in records:
            counts[type(record).__name__] += 1
            out.write(json.dumps(record_to_json(record)) + "\n")

    for at in range(0, len(payload), CHUNK):
        for frame in framer.feed(payload[at : at + CHUNK]):
            emit(list(decoder.decode(frame)))
    for frame in framer.flush():
        emit(list(decoder.decode(frame)))
    flush = getattr(decoder, "flush", None)
    if flush is not None:
        emit(list(flush()))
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
    return 0
