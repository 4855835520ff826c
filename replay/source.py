"""Reading a recording for replay: its raw channels, or its decoded ones on request.

A recording holds, per device port, the bytes exactly as read (``/<port>/raw``,
each chunk with its host monotonic arrival time) and the records decoded from
them (``/<port>/imu``, ``/<port>/fix``, ...), plus PPS edges, clock states,
poses and, for simulated or imported drives, the truth.  Replaying raw
channels re-runs everything from the bytes (framers, decoders, timebase,
filter); replaying decoded channels skips the drivers and the timebase and
takes the recorded measurement times as they are (the only way for imported
datasets, which have no device bytes).

Events come in file order, which is the order the recorder received them:
the order the daemon saw them in.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import NamedTuple

from drivers.records import PpsEdge, RawChunk, Record, TruthState
from recorder import schemas, topics
from recorder.mcapscan import McapScan
from recorder.reader import read_messages

RECORD_TYPES: tuple[type[Record], ...] = tuple(topics.RECORD_KINDS)


class Event(NamedTuple):
    """One input of a replay at its recorded log time (UTC ns).

    ``item`` is a RawChunk or PpsEdge (raw replay), a decoded record of
    ``port`` (decoded replay), or a TruthState (both).
    """

    log_time_ns: int
    item: RawChunk | PpsEdge | Record | TruthState
    port: str | None = None
    # a RawChunk's payload as recorded, when it is exactly what the recorder writes for
    # that chunk today (same schema): a replay copies it instead of encoding it again
    payload: bytes | None = None


def events(
    path: Path, decoded: bool = False, ports: Iterable[str] | None = None
) -> Iterator[Event]:
    """The recording's raw chunks and PPS edges (or its decoded records), and its truth.

    ``ports``: only these devices' channels (and the payloads of no other
    channel are decoded, which is most of the reading time); None: all.
    """
    wanted = None
    if ports is not None:
        names = list(ports)
        device = (
            [f"/{p}/{kind}" for p in names for kind in topics.RECORD_KINDS.values()]
            if decoded
            else [topics.raw(p) for p in names]
        )
        wanted = [*device, topics.PPS, topics.TRUTH]
    ours = schemas.own_schema(RawChunk)
    checked, same = None, False  # the last raw channel schema compared with ours
    for message in read_messages(path, topics=wanted):
        item = message.record
        if not decoded and isinstance(item, RawChunk):  # most of a raw replay
            schema = message.schema
            if schema is not checked:
                checked = schema
                same = schema is not None and (schema.name, schema.data) == (ours.name, ours.data)
            yield Event(message.log_time_ns, item, None, message.payload if same else None)
        elif not decoded and isinstance(item, PpsEdge):
            yield Event(message.log_time_ns, item)
        elif isinstance(item, TruthState):
            if message.topic == topics.TRUTH:
                yield Event(message.log_time_ns, item)
        elif decoded and isinstance(item, RECORD_TYPES):
            port = topics.port_of(message.topic)
            if port is not None:
                yield Event(message.log_time_ns, item, port)


def metadata(path: Path) -> dict[str, dict[str, str]]:
    """The recording's metadata records (written before its first message), by name."""
    with open(path, "rb") as f:
        scan = McapScan(f)
        next(scan.messages(), None)
        return {m.name: dict(m.metadata) for m in scan.metadata}
