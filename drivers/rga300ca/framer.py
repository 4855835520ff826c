"""Sans-IO framer for the RGA300CA byte stream: data packets and command replies.

Data packets are found by header candidate + checksum; on a checksum
failure the framer advances one byte and searches again, so a header
pattern inside a payload never costs more than that byte.

Command replies have no checksum of their own (``H``, ``Z``, ``C``, the
``v`` text), so they are only believed at a frame boundary: at the start of
the stream, right after a valid frame or reply, or after :meth:`resync`
(call it when you flushed the port's input before sending commands, as the
start-up sequence in ``commands.py`` does).  After garbage the framer is
out of sync and looks for data-packet headers only.

Drops are counted in ``stats`` by reason: ``checksum`` (a header candidate
whose checksum failed; 1 byte), ``garbage`` (bytes with no header),
``truncated`` (bytes left at ``flush()``), ``resync`` (bytes discarded by
``resync()``).
"""

from __future__ import annotations

from drivers.base import Frame, FramerStats
from drivers.rga300ca import spec
from drivers.rga300ca.options import Rga300caOptions

PROTOCOL = "rga300ca"
_PRINTABLE = frozenset(range(0x20, 0x7F)) - {spec.VERSION_TERMINATOR}


class Rga300caFramer:
    def __init__(self, options: Rga300caOptions) -> None:
        self.stats = FramerStats()
        layout = spec.AA55 if options.variant == "aa55" else spec.DMU_SCALED
        self._layout = layout
        self._kind = layout.kind
        self._header = layout.header
        self._h0 = layout.header[0]
        self._length = layout.length
        self._sum_from = layout.checksum_from
        self._sum_to = layout.length - layout.checksum_size
        self._mask = layout.checksum_mask
        self._wide_sum = layout.checksum_size == 2
        self._version_max = options.version_max_length
        self._buf = b""
        self._synced = True  # the start of a stream is a frame boundary

    def resync(self) -> None:
        """The port's input was flushed: drop what is buffered, next byte starts a frame."""
        if self._buf:
            self.stats.bytes_dropped["resync"] += len(self._buf)
        self._buf = b""
        self._synced = True

    def feed(self, data: bytes, arrival_ns: int = 0) -> list[Frame]:
        self.stats.bytes_in += len(data)
        buf = self._buf + data if self._buf else bytes(data)
        frames: list[Frame] = []
        pos = self._scan(buf, arrival_ns, frames, final=False)
        self._buf = buf[pos:]
        return frames

    def flush(self) -> list[Frame]:
        frames: list[Frame] = []
        buf = self._buf
        pos = self._scan(buf, 0, frames, final=True)
        if pos < len(buf):
            self.stats.reject("truncated", len(buf) - pos)
        self._buf = b""
        self._synced = True
        return frames

    def _scan(self, buf: bytes, arrival_ns: int, frames: list[Frame], final: bool) -> int:
        """Frame ``buf`` from 0; return where the unconsumed tail starts."""
        n = len(buf)
        pos = 0
        header, h0, length = self._header, self._h0, self._length
        sum_from, sum_to, mask = self._sum_from, self._sum_to, self._mask
        kind, counts = self._kind, self.stats.frames
        packets = 0
        while pos < n:
            # the common case: a data packet right here
            if buf[pos] == h0:
                end = pos + length
                if end > n:
                    if not final and header.startswith(buf[pos : pos + len(header)]):
                        break  # wait for the rest of the packet
                elif buf.startswith(header, pos):
                    sent = (buf[end - 2] << 8 | buf[end - 1]) if self._wide_sum else buf[end - 1]
                    if sum(buf[pos + sum_from : pos + sum_to]) & mask == sent:
                        frames.append(Frame(PROTOCOL, kind, buf[pos:end], arrival_ns))
                        packets += 1
                        pos = end
                        continue
            if packets:
                self._synced = True
                counts[kind] += packets
                packets = 0
            if self._synced:
                taken = self._reply(buf, pos, n, arrival_ns, frames, final=final)
                if taken > 0:
                    pos += taken
                    continue
                if taken < 0:
                    break  # a reply may be arriving: wait
            pos = self._skip(buf, pos, n, final)
        if packets:
            self._synced = True
            counts[kind] += packets
        return pos

    def _skip(self, buf: bytes, pos: int, n: int, final: bool) -> int:
        """Drop the byte at ``pos`` and the garbage after it; go out of sync."""
        self._synced = False
        stats = self.stats
        header = self._header
        if buf.startswith(header, pos) or (final and header.startswith(buf[pos:])):
            if pos + self._length > n:  # only at flush(): a packet cut short
                stats.reject("truncated", n - pos)
                return n
            stats.reject("checksum", 1)  # advance one byte and search again
        else:
            stats.bytes_dropped["garbage"] += 1
        nxt = buf.find(header, pos + 1)
        if nxt < 0:
            # keep a tail that may be the start of a header
            nxt = n
            for keep in range(len(header) - 1, 0, -1):
                if n - keep > pos and buf.endswith(header[:keep]):
                    nxt = n - keep
                    break
        if nxt > pos + 1:
            stats.bytes_dropped["garbage"] += nxt - pos - 1
        return nxt

    def _reply(
        self, buf: bytes, pos: int, n: int, arrival_ns: int, frames: list[Frame], *, final: bool
    ) -> int:
        """A command reply at ``pos``: its length, 0 if none, -1 if more bytes are needed."""
        b = buf[pos]
        reply = spec.SINGLE_BYTE_REPLIES.get(b)
        if reply is not None:
            self._emit(frames, reply, buf[pos : pos + 1], arrival_ns)
            return 1
        start = pos
        if b == spec.VERSION_PREFIX:
            serial = spec.SERIAL_REPLY
            end = pos + serial.length
            if end > n:
                if not final:
                    return -1
            elif sum(buf[pos + 1 : end - 1]) & 0xFF == buf[end - 1]:
                self._emit(frames, serial.kind, buf[pos:end], arrival_ns)
                return serial.length
            start = pos + 1
        # version text: printable ASCII up to '$'
        limit = min(n, start + self._version_max + 1)
        at = start
        while at < limit and buf[at] in _PRINTABLE:
            at += 1
        if at < limit and buf[at] == spec.VERSION_TERMINATOR and at > start:
            self._emit(frames, "version", buf[pos : at + 1], arrival_ns)
            return at + 1 - pos
        if at == n and not final and at - start <= self._version_max:
            return -1  # text still arriving
        return 0

    def _emit(self, frames: list[Frame], kind: str, data: bytes, arrival_ns: int) -> None:
        frames.append(Frame(PROTOCOL, kind, data, arrival_ns))
        self.stats.frames[kind] += 1
        self._synced = True
