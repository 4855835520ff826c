"""What a recording holds: channels, schemas, counts, time range, rates, gaps.

Works on truncated and damaged files too (one pass, :mod:`recorder.mcapscan`): a
finished file is read through its summary, so ``finished`` stays true when a record
inside it is damaged; what was skipped is counted (``skipped_*``, ``damage``).
A gap is an interval between consecutive messages of a channel longer than
``gap_factor`` times the channel's 90th-percentile interval and longer than
``min_gap_s`` (1 s): a 1 Hz GPS is judged by its seconds, and a raw channel that
arrives in bursts (reads for a third of a second, then silence) is not flagged
for its pauses.
"""

from __future__ import annotations

import itertools
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from recorder.mcapscan import McapScan


@dataclass(frozen=True, slots=True)
class Gap:
    start_ns: int  # log time of the message before the gap
    end_ns: int

    @property
    def seconds(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9


@dataclass(slots=True)
class ChannelSummary:
    topic: str
    schema: str
    message_encoding: str
    metadata: dict[str, str]
    messages: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    bytes: int = 0
    median_interval_s: float | None = None
    gaps: list[Gap] = field(default_factory=list)

    @property
    def rate_hz(self) -> float | None:
        """Mean rate over the channel's own time span."""
        if self.messages < 2 or self.first_ns is None or self.last_ns is None:
            return None
        span = (self.last_ns - self.first_ns) / 1e9
        return (self.messages - 1) / span if span > 0 else None

    def as_dict(self) -> dict[str, Any]:
        return {
            "topic": self.topic,
            "schema": self.schema,
            "message_encoding": self.message_encoding,
            "metadata": self.metadata,
            "messages": self.messages,
            "bytes": self.bytes,
            "first_log_time_ns": self.first_ns,
            "last_log_time_ns": self.last_ns,
            "rate_hz": self.rate_hz,
            "median_interval_s": self.median_interval_s,
            "gaps": [
                {"start_ns": g.start_ns, "end_ns": g.end_ns, "s": g.seconds} for g in self.gaps
            ],
        }


@dataclass(slots=True)
class FileSummary:
    path: str
    size: int
    finished: bool
    stopped_at: str | None
    library: str
    chunks: int
    skipped_chunks: int
    metadata: dict[str, dict[str, str]]
    attachments: list[tuple[str, str, int]]  # name, media type, size
    channels: list[ChannelSummary]
    skipped_records: int = 0  # metadata, attachments, ... that could not be read
    skipped_bytes: int = 0  # passed over after damage, looking for the next chunk
    damage: list[str] = field(default_factory=list)  # what was skipped, and where
    summary_error: str | None = None  # why a finished file's summary was not used

    @property
    def messages(self) -> int:
        return sum(c.messages for c in self.channels)

    @property
    def time_range(self) -> tuple[int, int] | None:
        firsts = [c.first_ns for c in self.channels if c.first_ns is not None]
        lasts = [c.last_ns for c in self.channels if c.last_ns is not None]
        return (min(firsts), max(lasts)) if firsts and lasts else None

    def as_dict(self) -> dict[str, Any]:
        tr = self.time_range
        return {
            "path": self.path,
            "size": self.size,
            "finished": self.finished,
            "stopped_at": self.stopped_at,
            "library": self.library,
            "chunks": self.chunks,
            "skipped_chunks": self.skipped_chunks,
            "skipped_records": self.skipped_records,
            "skipped_bytes": self.skipped_bytes,
            "damage": list(self.damage),
            "summary_error": self.summary_error,
            "messages": self.messages,
            "start_ns": tr[0] if tr else None,
            "end_ns": tr[1] if tr else None,
            "metadata": self.metadata,
            "attachments": [
                {"name": n, "media_type": m, "size": s} for n, m, s in self.attachments
            ],
            "channels": [c.as_dict() for c in self.channels],
        }


def summarize(path: str | Path, gap_factor: float = 3.0, min_gap_s: float = 1.0) -> FileSummary:
    by_id: dict[int, ChannelSummary] = {}
    times: dict[int, list[int]] = {}
    with open(path, "rb") as f:
        scan = McapScan(f)
        for message in scan.messages():
            summary = by_id.get(message.channel_id)
            if summary is None:
                channel = scan.channels.get(message.channel_id)
                schema = scan.schemas.get(channel.schema_id) if channel else None
                summary = by_id[message.channel_id] = ChannelSummary(
                    topic=channel.topic if channel else f"<channel {message.channel_id}>",
                    schema=schema.name if schema else "",
                    message_encoding=channel.message_encoding if channel else "",
                    metadata=dict(channel.metadata) if channel else {},
                )
                times[message.channel_id] = []
            summary.messages += 1
            summary.bytes += len(message.data)
            times[message.channel_id].append(message.log_time)
    for channel_id, summary in by_id.items():
        _time_stats(summary, sorted(times[channel_id]), gap_factor, min_gap_s)
    return FileSummary(
        path=str(path),
        size=Path(path).stat().st_size,
        finished=scan.footer,
        stopped_at=scan.error,
        library=scan.header.library if scan.header else "",
        chunks=scan.chunks,
        skipped_chunks=scan.skipped_chunks,
        metadata={m.name: dict(m.metadata) for m in scan.metadata},
        attachments=[(a.name, a.media_type, len(a.data)) for a in scan.attachments],
        channels=sorted(by_id.values(), key=lambda c: c.topic),
        skipped_records=scan.skipped_records,
        skipped_bytes=scan.skipped_bytes,
        damage=list(scan.damage),
        summary_error=scan.summary_error,
    )


def _time_stats(summary: ChannelSummary, t: list[int], gap_factor: float, min_gap_s: float) -> None:
    summary.first_ns, summary.last_ns = t[0], t[-1]
    if len(t) < 2:
        return
    intervals = [b - a for a, b in itertools.pairwise(t)]
    summary.median_interval_s = statistics.median(intervals) / 1e9
    p90 = statistics.quantiles(intervals, n=10)[-1] if len(intervals) > 1 else intervals[0]
    threshold = max(gap_factor * p90, min_gap_s * 1e9)
    summary.gaps = [Gap(a, b) for a, b in itertools.pairwise(t) if b - a > threshold]
