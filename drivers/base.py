"""What every protocol driver provides: a sans-IO framer and a decoder.

A framer turns arbitrary byte chunks into frames.  It buffers partial input,
resynchronises on garbage, never blocks and never raises on bad input: what
it cannot use it counts in :class:`FramerStats` under a reason.

A decoder turns one frame into zero or more typed records
(:mod:`drivers.records`).  It is pure: the only context it gets is the
frame's arrival time and the decoder's own configuration/state (e.g. the
NMEA date carried from RMC to GGA, the IMU timer unwrapping).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

from drivers.records import Record


class Frame(NamedTuple):
    """One complete, checksum-valid unit of a device's wire protocol.

    Immutable and typed like the records, but a named tuple: every framer
    builds one per frame on its hot path, and a frozen dataclass costs about
    four times as much to construct.
    """

    protocol: str  # "nmea", "sirf", "rga300ca", "hmr3300"
    kind: str  # sentence type or message id, e.g. "GGA", "41", "aa55", "heading"
    data: bytes  # the frame's exact wire bytes, header and checksum included
    arrival_ns: int = 0  # arrival time of the chunk that completed the frame


@dataclass(slots=True)
class FramerStats:
    """What a framer accepted and what it dropped, and why."""

    frames: Counter[str] = field(default_factory=Counter)  # by frame kind
    rejected: Counter[str] = field(default_factory=Counter)  # frames dropped, by reason
    bytes_dropped: Counter[str] = field(default_factory=Counter)  # by reason
    bytes_in: int = 0

    def reject(self, reason: str, nbytes: int) -> None:
        self.rejected[reason] += 1
        self.bytes_dropped[reason] += nbytes

    def as_dict(self) -> dict[str, object]:
        return {
            "bytes_in": self.bytes_in,
            "frames": sum(self.frames.values()),
            "frames_by_kind": dict(sorted(self.frames.items())),
            "rejected": sum(self.rejected.values()),
            "rejected_by_reason": dict(sorted(self.rejected.items())),
            "bytes_dropped": sum(self.bytes_dropped.values()),
            "bytes_dropped_by_reason": dict(sorted(self.bytes_dropped.items())),
        }


class Framer(Protocol):
    stats: FramerStats

    def feed(self, data: bytes, arrival_ns: int = 0) -> list[Frame]:
        """Consume a chunk; return the frames it completed, in stream order."""
        ...

    def flush(self) -> list[Frame]:
        """End of stream: drop (and count) what is buffered; return any last frames."""
        ...


class Decoder(Protocol):
    def decode(self, frame: Frame) -> Iterable[Record]:
        """Records carried by one frame (possibly none, e.g. a GSV part)."""
        ...
