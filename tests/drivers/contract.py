"""The framer/decoder/encoder contract every protocol driver must meet (hypothesis).

Use it from a protocol's test module::

    from tests.drivers.contract import FramerContract, ProtocolCase

    class TestNmeaContract(FramerContract):
        case = ProtocolCase("nmea", records=fix_records(), same=same_fix)

Properties checked, for the case's records:

* round trip: ``decode(encode(record))`` yields an equivalent record, stamped
  with the frame's arrival time and no measurement time yet;
* chunking: any split of an encoded stream into chunks gives the same frames
  as feeding it whole;
* garbage: random bytes inserted at any position never raise (framer,
  ``flush`` or decoder), and every frame that does not contain the insertion
  point is still recovered, in order;
* noise: arbitrary bytes never raise.

``ProtocolCase.trailer`` is how many bytes follow ``Frame.data`` on the wire
and still belong to the frame (NMEA's CR LF: 2; binary protocols: 0); a
mapping gives it per ``Frame.protocol`` for mixed streams.  ``encoder``
replaces the protocol's own ``encode`` (e.g. to interleave two formats).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers import registry
from drivers.base import Frame
from drivers.records import Record

ARRIVAL_NS = 1_234_567_890


@dataclass(frozen=True)
class ProtocolCase:
    protocol: str
    records: st.SearchStrategy[Any]  # records the protocol's encoder can write
    same: Callable[[Any, Any], bool]  # decoded record vs original
    options: Mapping[str, object] | None = None
    trailer: int | Mapping[str, int] = 0  # or per Frame.protocol, for mixed streams
    garbage: st.SearchStrategy[bytes] = field(
        default_factory=lambda: st.binary(min_size=1, max_size=48)
    )
    max_records: int = 6
    # record -> wire bytes, when not the protocol's own encode (e.g. a mixed NMEA+SiRF stream)
    encoder: Callable[[Any], bytes] | None = None

    def framer(self) -> Any:
        return registry.make_framer(self.protocol, self.options)

    def decoder(self) -> Any:
        return registry.make_decoder(self.protocol, self.options)

    def encode(self, record: Record) -> bytes:
        if self.encoder is not None:
            return self.encoder(record)
        return registry.encode(self.protocol, record, self.options)


def frames_of(case: ProtocolCase, chunks: Iterable[bytes], arrival_ns: int = 0) -> list[Frame]:
    framer = case.framer()
    frames: list[Frame] = []
    for chunk in chunks:
        frames += framer.feed(chunk, arrival_ns)
    frames += framer.flush()
    return frames


def feed_chunked(framer: Any, data: bytes, chunk: int | None = None) -> list[Frame]:
    """Every frame of ``data`` fed ``chunk`` bytes at a time (all at once for None), flushed."""
    chunks = [data] if chunk is None else [data[i : i + chunk] for i in range(0, len(data), chunk)]
    frames: list[Frame] = [f for c in chunks for f in framer.feed(c)]
    frames += framer.flush()
    return frames


def records_of(case: ProtocolCase, frames: Iterable[Frame]) -> list[Record]:
    decoder = case.decoder()
    out: list[Record] = []
    for frame in frames:
        out += decoder.decode(frame)
    flush = getattr(decoder, "flush", None)
    if flush is not None:
        out += flush()
    return out


def spans(case: ProtocolCase, stream: bytes, frames: list[Frame]) -> list[tuple[int, int]]:
    """Byte span of each frame in ``stream`` (frames found in order)."""
    out, cursor = [], 0
    for frame in frames:
        at = stream.find(frame.data, cursor)
        assert at >= 0, f"frame {frame.data!r} not in the stream"
        trailer = case.trailer if isinstance(case.trailer, int) else case.trailer[frame.protocol]
        out.append((at, at + len(frame.data) + trailer))
        cursor = at + len(frame.data)
    return out


def is_subsequence(wanted: list[bytes], got: list[bytes]) -> bool:
    it = iter(got)
    return all(any(w == g for g in it) for w in wanted)


_SETTINGS = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.differing_executors],
)


class FramerContract:
    """Subclass with ``case = ProtocolCase(...)``; pytest collects the properties."""

    case: ClassVar[ProtocolCase]

    @_SETTINGS
    @given(data=st.data())
    def test_round_trip(self, data: st.DataObject) -> None:
        case = self.case
        record = data.draw(case.records, label="record")
        wire = case.encode(record)
        frames = frames_of(case, [wire], ARRIVAL_NS)
        assert frames, f"no frame from {wire!r}"
        assert all(f.data in wire for f in frames)
        decoded = records_of(case, frames)
        same_type = [r for r in decoded if type(r) is type(record)]
        assert any(case.same(r, record) for r in same_type), (
            f"{record!r}\n-> {wire!r}\n-> {decoded!r}"
        )
        for r in decoded:
            assert r.stamp.arrival_ns == ARRIVAL_NS
            assert r.stamp.time_ns is None

    @_SETTINGS
    @given(data=st.data())
    def test_any_chunking_gives_the_same_frames(self, data: st.DataObject) -> None:
        case = self.case
        records = data.draw(st.lists(case.records, min_size=1, max_size=case.max_records))
        stream = b"".join(case.encode(r) for r in records)
        whole = frames_of(case, [stream])
        cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=12)))
        chunks = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)]
        assert [(f.kind, f.data) for f in frames_of(case, chunks)] == [
            (f.kind, f.data) for f in whole
        ]

    @_SETTINGS
    @given(data=st.data())
    def test_garbage_anywhere_never_raises_and_intact_frames_survive(
        self, data: st.DataObject
    ) -> None:
        case = self.case
        records = data.draw(st.lists(case.records, min_size=1, max_size=case.max_records))
        stream = b"".join(case.encode(r) for r in records)
        clean = frames_of(case, [stream])
        where = data.draw(st.integers(0, len(stream)), label="position")
        garbage = data.draw(case.garbage, label="garbage")
        dirty = stream[:where] + garbage + stream[where:]
        cut = data.draw(st.integers(0, len(dirty)), label="chunk cut")
        got = frames_of(case, [dirty[:cut], dirty[cut:]])
        records_of(case, got)  # decoding whatever was framed never raises either
        intact = [
            f.data
            for f, (a, b) in zip(clean, spans(case, stream, clean), strict=True)
            if not a < where < b
        ]
        assert is_subsequence(intact, [f.data for f in got]), (
            f"garbage {garbage!r} at {where} lost frames"
        )

    @_SETTINGS
    @given(noise=st.binary(max_size=512), cut=st.integers(0, 512))
    def test_noise_never_raises(self, noise: bytes, cut: int) -> None:
        frames = frames_of(self.case, [noise[:cut], noise[cut:]])
        records_of(self.case, frames)
