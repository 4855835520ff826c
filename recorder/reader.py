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
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from mcap.reader import make_reader
from mcap.records import Channel, Schema

from recorder import topics as topic_names
from recorder import views
from recorder.mcapscan import McapScan, is_finished
from recorder.schemas import MessageCodec


class RecordedMessage(NamedTuple):
    topic: str
    log_time_ns: int  # arrival, UTC ns
    publish_time_ns: int  # measurement time, UTC ns
    record: Any
    payload: bytes = b""  # the message's data as stored (``record`` decoded from it)
    schema: Schema | None = None  # its channel's schema record as stored


def decoder_for(channel: Channel, schema: Schema | None) -> Callable[[bytes], Any]:
    """Payload bytes -> Python object, for one channel."""
    if channel.message_encoding == "json":
        return json.loads
    if channel.message_encoding != "protobuf" or schema is None:
        return bytes  # unknown encoding: hand back the payload as it is
    codec = _codec(schema.name, schema.data)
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
def _codec(name: str, data: bytes) -> MessageCodec:
    return MessageCodec(name, data)  # building a descriptor pool is the costly part


def read_messages(
    path: str | Path,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
) -> Iterator[RecordedMessage]:
    """Messages of ``topics`` (all if None) with ``start_ns <= log_time < end_ns``.

    A time window on a finished file uses its chunk index, so only the chunks that
    overlap the window are read; anything else is one tolerant pass over the file.
    """
    wanted = None if topics is None else set(topics)
    if (start_ns is not None or end_ns is not None) and is_finished(path):
        yield from _read_indexed(path, wanted, start_ns, end_ns)
        return
    with open(path, "rb") as f:
        scan = McapScan(f)
        decoders: dict[int, tuple[str, Callable[[bytes], Any], Schema | None]] = {}
        keep = None if wanted is None else (lambda channel: channel.topic in wanted)
        for message in scan.messages(keep):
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
                schema = scan.schemas.get(channel.schema_id)
                found = decoders[message.channel_id] = (
                    channel.topic, decoder_for(channel, schema), schema
                )  # fmt: skip
            topic, decode, schema = found
            data = message.data
            yield RecordedMessage(topic, log_time, message.publish_time, decode(data), data, schema)


def _read_indexed(
    path: str | Path, wanted: set[str] | None, start_ns: int | None, end_ns: int | None
) -> Iterator[RecordedMessage]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        decoders: dict[int, Callable[[bytes], Any]] = {}
        messages = reader.iter_messages(
            topics=None if wanted is None else sorted(wanted),
            log_time_order=False,  # file order, as the linear pass
            starting_at=start_ns,
            ending_before=end_ns,
        )
        for schema, channel, message in messages:
            decode = decoders.get(channel.id)
            if decode is None:
                decode = decoders[channel.id] = decoder_for(channel, schema)
            data = message.data
            yield RecordedMessage(
                channel.topic, message.log_time, message.publish_time, decode(data), data, schema
            )


def port_of(topic: str) -> str | None:
    """The device port of a channel (``/gps/fix`` -> ``gps``), None for fixed channels."""
    return topic_names.port_of(topic)
