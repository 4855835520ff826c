"""``memsnav info FILE...``: channels, schemas, counts, time range, rate per channel, gaps."""

from __future__ import annotations

import argparse
import json

from drivers.gpstime import utc_ns_to_iso
from memsnav.errors import BAD_INPUT, check_input_file, report
from recorder.info import FileSummary, summarize


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "files", nargs="+", metavar="FILE", help="MCAP recordings (finished or not)"
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument(
        "--gap-factor",
        type=float,
        default=3.0,
        help="a gap: longer than this many 90th-percentile intervals (default 3)",
    )
    parser.add_argument(
        "--min-gap", type=float, default=1.0, help="and longer than this (s, default 1)"
    )
    parser.add_argument(
        "--max-gaps", type=int, default=3, help="gaps listed per channel (default 3)"
    )


def _time(ns: int | None) -> str:
    return "-" if ns is None else utc_ns_to_iso(ns, 3)


def _one_line(value: object) -> str:
    """A metadata value on one line of the layout: a text of several lines (the recorded
    config) is summarised by its size; ``--json`` gives it whole."""
    text = str(value)
    if "\n" not in text.strip():
        return text.strip()
    return f"<{len(text.strip().splitlines())} lines, {len(text)} chars; --json shows it>"


def format_summary(s: FileSummary, max_gaps: int) -> str:
    state = "finished" if s.finished else f"NOT finished (truncated: {s.stopped_at or 'no footer'})"
    lines = [f"file:        {s.path}", f"size:        {s.size} B, {state}"]
    lines.append(f"library:     {s.library}")
    tr = s.time_range
    if tr:
        lines.append(
            f"time range:  {_time(tr[0])} .. {_time(tr[1])} ({(tr[1] - tr[0]) / 1e9:.3f} s)"
        )
    lines.append(
        f"messages:    {s.messages} in {s.chunks} chunks ({s.skipped_chunks} bad, skipped)"
    )
    if s.skipped_records or s.skipped_bytes or s.damage:
        lines.append(
            f"damage:      {s.skipped_records} other records skipped, {s.skipped_bytes} B "
            f"passed over; {'; '.join(s.damage[:3])}{' ...' if len(s.damage) > 3 else ''}"
        )
    if s.summary_error:
        lines.append(f"summary:     not used ({s.summary_error}): read record by record")
    for name, table in s.metadata.items():
        items = ", ".join(f"{k}={_one_line(v)}" for k, v in table.items())
        lines.append(f"metadata:    {name}: {items[:200]}{'...' if len(items) > 200 else ''}")
    for name, media_type, size in s.attachments:
        lines.append(f"attachment:  {name} ({media_type}, {size} B)")
    lines.append("")
    header = f"{'topic':<22} {'schema':<24} {'count':>8} {'rate Hz':>9} {'gaps':>5}  first .. last"
    lines.append(header)
    for c in s.channels:
        rate = "-" if c.rate_hz is None else f"{c.rate_hz:.2f}"
        lines.append(
            f"{c.topic:<22} {c.schema:<24} {c.messages:>8} {rate:>9} {len(c.gaps):>5}  "
            f"{_time(c.first_ns)} .. {_time(c.last_ns)}"
        )
        for g in sorted(c.gaps, key=lambda g: -g.seconds)[:max_gaps]:
            lines.append(f"{'':<22}   gap {g.seconds:.3f} s after {_time(g.start_ns)}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    summaries = []
    status = 0
    for path in args.files:
        try:
            check_input_file(path, empty_ok=True)  # empty: a recording cut before its magic
            summaries.append(summarize(path, gap_factor=args.gap_factor, min_gap_s=args.min_gap))
        except (OSError, ValueError) as exc:  # NotMcapError too: the other files are listed
            status = report("info", exc, BAD_INPUT)
    if not summaries:
        return status
    if args.json:
        data = [s.as_dict() for s in summaries]
        print(json.dumps(data[0] if len(data) == 1 else data, indent=1))
    else:
        print("\n\n".join(format_summary(s, args.max_gaps) for s in summaries))
    return status
