"""Reading recordings back as records, tolerating truncated files.

Payloads decode to what was written: ``drivers.records`` types (RawChunk,
ImuSample, GpsFix, PpsEdge, ClockState, TruthState, ...), ``fusion.pose.Pose``,
a dict for ``/status`` (JSON) and ``/log`` (``level`` as a logging level
number, ``name``, ``message``, ``time_ns``), and the protobuf message for the
Foxglove view channels (``/<port>/location``, ``/pose/local``, ``/tf``, ...).
Messages come in file order, which is the order the recorder received them.
"""

from __future__ import annotations

import functools
import json
import logging
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from google.protobuf import descriptor_pb2
from mcap.records import Channel, Schema

from recorder import topics as topic_names
from recorder import views
from recorder.mcapscan import DEFAULT_LIMITS, McapScan, ReadLimits
from recorder.schemas import MessageCodec

log = logging.getLogger("memsnav.recorder")


class RecordedMessage(NamedTuple):
    topic: str
    log_time_ns: int  # arrival, UTC ns
    publish_time_ns: int  # measurement time, UTC ns
    record: Any
    payload: bytes = b""  # the message's data as stored (``record`` decoded from it)
    schema: Schema | None = None  # its channel's schema record as stored


@dataclass(slots=True)
class ReadReport:
    """What a read_messages pass could not give: messages whose payload (or schema) does
    not decode, by topic with the first reason, and what its scan skipped."""

    path: str
    undecodable: Counter[str] = field(default_factory=Counter)
    reasons: dict[str, str] = field(default_factory=dict)  # topic -> the first failure
    skipped_chunks: int = 0
    skipped_records: int = 0
    skipped_bytes: int = 0
    damage: list[str] = field(default_factory=list)  # the scan's notes

    def count(self, topic: str, reason: str) -> None:
        self.undecodable[topic] += 1
        self.reasons.setdefault(topic, reason)

    def take_scan(self, scan: McapScan) -> None:
        self.skipped_chunks, self.skipped_records = scan.skipped_chunks, scan.skipped_records
        self.skipped_bytes, self.damage = scan.skipped_bytes, list(scan.damage)

    def line(self) -> str:
        """One line saying what was skipped ("" when nothing was)."""
        parts = []
        if self.undecodable:
            topic, reason = next(iter(self.reasons.items()))
            parts.append(
                f"{sum(self.undecodable.values())} messages undecodable, skipped "
                f"({topic}: {reason})"
            )
        counts = [(self.skipped_chunks, "chunks"), (self.skipped_records, "other records")]
        parts += [f"{n} {what} skipped" for n, what in counts if n]
        if self.skipped_bytes:
            parts.append(f"{self.skipped_bytes} bytes passed over")
        if self.damage and (self.skipped_chunks or self.skipped_records or self.skipped_bytes):
            parts.append(f"first: {self.damage[0]}")
        return f"{self.path}: {'; '.join(parts)}" if parts else ""

    def as_dict(self) -> dict[str, Any]:
        return {
            "undecodable": dict(self.undecodable),
            "undecodable_reasons": dict(self.reasons),
            "skipped_chunks": self.skipped_chunks,
            "skipped_records": self.skipped_records,
            "skipped_bytes": self.skipped_bytes,
            "damage": list(self.damage),
        }


class UndecodableError(ValueError):
    """A payload or a schema that does not decode (the file's, not the reader's, fault)."""


def decoder_for(
    channel: Channel, schema: Schema | None, limits: ReadLimits = DEFAULT_LIMITS
) -> Callable[[bytes], Any]:
    """Payload bytes -> Python object, for one channel (the decoder raises what protobuf,
    json or the record readers raise on a payload that does not decode); this raises
    UndecodableError on a schema that is garbage or over ``limits`` (schema_bytes,
    schema_depth)."""
    if channel.message_encoding == "json":
        return json.loads
    if channel.message_encoding != "protobuf" or schema is None:
        return bytes  # unknown encoding: hand back the payload as it is
    if len(schema.data) > limits.schema_bytes:
        raise UndecodableError(
            f"schema {schema.name!r} of {len(schema.data)} bytes, over the limit of "
            f"{limits.schema_bytes}"
        )
    try:
        codec = _codec(schema.name, schema.data, limits.schema_depth)
    except UndecodableError:
        raise
    except Exception as exc:  # whatever protobuf makes of garbage
        raise UndecodableError(f"schema {schema.name!r}: {type(exc).__name__}: {exc}") from None
    if schema.name == "foxglove.Log":

        def log_entry(data: bytes) -> dict[str, Any]:
            msg = codec.decode(data)
            return {
                "level": views.log_level_number(msg.level),
                "name": msg.name,
                "message": msg.message,
                "time_ns": msg.timestamp.seconds * 1_000_000_000 + msg.timestamp.nanos,
            }

        return log_entry
    return codec.decode


@functools.lru_cache(maxsize=128)
def _codec(name: str, data: bytes, max_depth: int) -> MessageCodec:
    depth = _nesting(descriptor_pb2.FileDescriptorSet.FromString(data))
    if depth > max_depth:
        raise UndecodableError(
            f"schema {name!r} nests message types {depth} deep, over the limit of {max_depth}"
        )
    return MessageCodec(name, data)  # building a descriptor pool is the costly part


def _nesting(fds: descriptor_pb2.FileDescriptorSet) -> int:
    """How deep message types nest in a schema (without recursion: it may be hostile)."""
    deepest = 0
    stack = [(message, 1) for file in fds.file for message in file.message_type]
    while stack:
        message, depth = stack.pop()
        deepest = max(deepest, depth)
        stack.extend((nested, depth + 1) for nested in message.nested_type)
    return deepest


def read_messages(
    path: str | Path,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
    *,
    report: ReadReport | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
) -> Iterator[RecordedMessage]:
    """Messages of ``topics`` (all if None) with ``start_ns <= log_time < end_ns``, in one
    tolerant, bounded pass (recorder.mcapscan); a finished file's chunks outside the
    window are not read.

    A message whose payload or schema does not decode is skipped and counted in
    ``report``; when the pass ends, what it skipped is logged in one warning line.
    """
    wanted = None if topics is None else set(topics)
    report = ReadReport(str(path)) if report is None else report
    with open(path, "rb") as f:
        scan = McapScan(f, limits)
        # a channel's topic, decoder (None: its schema does not decode, and why) and schema
        decoders: dict[int, tuple[str, Callable[[bytes], Any] | None, str, Schema | None]] = {}
        keep = None if wanted is None else (lambda channel: channel.topic in wanted)
        for message in scan.messages(keep, start_ns, end_ns):
            log_time = message.log_time
            if start_ns is not None and log_time < start_ns:
                continue
            if end_ns is not None and log_time >= end_ns:
                continue
            found = decoders.get(message.channel_id)
            if found is None:
                channel = scan.channels.get(message.channel_id)
                if channel is None:  # not declared (a damaged file): nothing to decode with
                    continue
                found = decoders[message.channel_id] = _decoder(channel, scan, limits)
            topic, decode, why, schema = found
            data = message.data
            if decode is None:
                report.count(topic, why)
                continue
            try:
                record = decode(data)
            except Exception as exc:  # the file's data: protobuf, json, ... each fail their way
                report.count(topic, f"{type(exc).__name__}: {exc}")
                continue
            yield RecordedMessage(topic, log_time, message.publish_time, record, data, schema)
        report.take_scan(scan)
    line = report.line()
    if line:
        log.warning("%s", line)


def _decoder(
    channel: Channel, scan: McapScan, limits: ReadLimits
) -> tuple[str, Callable[[bytes], Any] | None, str, Schema | None]:
    schema = scan.schemas.get(channel.schema_id)
    try:
        return channel.topic, decoder_for(channel, schema, limits), "", schema
    except UndecodableError as exc:
        return channel.topic, None, str(exc), schema


def port_of(topic: str) -> str | None:
    """The device port of a channel (``/gps/fix`` -> ``gps``), None for fixed channels."""
    return topic_names.port_of(topic)
