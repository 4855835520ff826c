"""Sans-IO framer for the RGA300CA byte stream: data packets and command replies.

Data packets are found by header candidate + checksum; on a checksum
failure the framer advances one byte and searches again, so a header
pattern inside a payload never costs more than that byte.

Command replies have no checksum of their own (``H``, ``Z``, ``C``, the
``v`` text), so they are only believed at a frame boundary: at the start of
the stream, right after a valid frame or reply, when a chunk arrives after
``idle_gap_ms`` of silence with nothing half-received (judged from the
chunks' arrival times, so a replay decides as the live run did), or after
:meth:`resync` (call it when you flushed the port's input before sending
commands, as the start-up sequence in ``commands.py`` does).  After garbage
the framer is out of sync and looks for data-packet headers only.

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


def version_end(buf: bytes, start: int, n: int, max_length: int, final: bool) -> int:
    """Index of the '$' ending a version text that starts at ``start``; -1 if the text may
    still be arriving; 0 if there is none (empty, too long, or a non-printable byte)."""
    limit = min(n, start + max_length + 1)
    at = start
    while at < limit and buf[at] in _PRINTABLE:
        at += 1
    if at < limit and buf[at] == spec.VERSION_TERMINATOR and at > start:
        return at
    if at == n and not final and at - start <= max_length:
        return -1
    return 0


def not_version_like(serial: int) -> bool:
    """False for the rare serial numbers whose reply reads as a version text: printable
    bytes up to a '$' (real serials have a zero high byte, which is not printable)."""
    reply = spec.SERIAL_REPLY
    body = serial.to_bytes(4, "big")
    data = reply.header + body + bytes([sum(body) & 0xFF])
    return version_end(data, 1, len(data), 80, final=True) == 0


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
        # in the DMU variant replies (serial, version) start with the packet header FF
        self._replies_share_header = layout.header[0] == spec.VERSION_PREFIX
        self._buf = b""
        self._synced = True  # the start of a stream is a frame boundary
        self._idle_gap_ns = round(options.idle_gap_ms * 1e6)
        self._last_arrival_ns = 0

    def resync(self) -> None:
        """The port's input was flushed: drop what is buffered, next byte starts a frame."""
        if self._buf:
            self.stats.bytes_dropped["resync"] += len(self._buf)
        self._buf = b""
        self._synced = True

    def feed(self, data: bytes, arrival_ns: int = 0) -> list[Frame]:
        buf = self._take(data, arrival_ns)
        if len(buf) < self._length and self._header.startswith(buf[: len(self._header)]):
            # the first part of a packet (a packet often comes in two reads): what
            # _scan would do (wait for the rest), without scanning
            self._buf = buf
            return []
        frames: list[Frame] = []
        pos = self._scan(buf, arrival_ns, frames, final=False)
        self._buf = buf[pos:]
        return frames

    def _take(self, data: bytes, arrival_ns: int) -> bytes:
        """A chunk in: counted, an idle gap noted; the buffered bytes with it appended."""
        self.stats.bytes_in += len(data)
        if (
            not self._buf
            and self._idle_gap_ns
            and self._last_arrival_ns
            and arrival_ns - self._last_arrival_ns >= self._idle_gap_ns
        ):
            self._synced = True  # the line was quiet: the device starts something new
        self._last_arrival_ns = arrival_ns
        return self._buf + data if self._buf else bytes(data)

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
                        choice = 1
                        if not (packets or self._synced):
                            choice = self._confirm_after_garbage(buf, pos, n, final)
                        # DMU variant at a boundary: could these bytes read as a reply too?
                        # (the cheap test first; the full one is rare)
                        elif self._replies_share_header and (
                            buf[pos + 1] in _PRINTABLE
                            or sum(buf[pos + 1 : pos + 5]) & 0xFF == buf[pos + 5]
                        ):
                            choice = self._packet_or_reply(buf, pos, n, final)
                        if choice > 0:
                            frames.append(Frame(PROTOCOL, kind, buf[pos:end], arrival_ns))
                            packets += 1
                            pos = end
                            continue
                        if choice < 0:
                            break  # cannot tell packet from reply yet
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
        kind, length = self._match_reply(buf, pos, n, final)
        if length > 0:
            self._emit(frames, kind, buf[pos : pos + length], arrival_ns)
        return length

    def _match_reply(self, buf: bytes, pos: int, n: int, final: bool) -> tuple[str, int]:
        """(kind, length) of the reply at ``pos``; length 0: none, -1: more bytes needed."""
        b = buf[pos]
        reply = spec.SINGLE_BYTE_REPLIES.get(b)
        if reply is not None:
            return reply, 1
        # version text first: printable ASCII up to '$', after an optional FF
        start = pos + 1 if b == spec.VERSION_PREFIX else pos
        end = version_end(buf, start, n, self._version_max, final)
        if end > 0:
            return "version", end + 1 - pos
        if end < 0:
            return "", -1  # text still arriving
        if b == spec.VERSION_PREFIX:  # serial number: FF, U32, sum of the 4 bytes mod 256
            serial = spec.SERIAL_REPLY
            end = pos + serial.length
            if end > n:
                return "", 0 if final else -1
            if sum(buf[pos + 1 : end - 1]) & 0xFF == buf[end - 1]:
                return serial.kind, serial.length
        return "", 0

    def _checks_out(self, buf: bytes, at: int) -> bool:
        """The checksum of the whole packet starting at ``at`` (bytes present) is right."""
        end = at + self._length
        sent = (buf[end - 2] << 8 | buf[end - 1]) if self._wide_sum else buf[end - 1]
        return sum(buf[at + self._sum_from : at + self._sum_to]) & self._mask == sent

    def _confirm_after_garbage(self, buf: bytes, pos: int, n: int, final: bool) -> int:
        """The first packet after garbage may be a chance checksum match (1 in 256 with
        the DMU's 8-bit sum) that overlaps the real next packet.  It loses only when no
        valid frame follows it and a packet starting inside it checks out.
        1: accept, 0: reject (advance one byte), -1: wait for more bytes."""
        after = self._next_frame(buf, pos + self._length, n, final)
        if after in ("packet", "reply", "end"):
            return 1
        header, length = self._header, self._length
        inner = buf.find(header, pos + 1, pos + length)
        while inner >= 0:
            end = inner + length
            if end > n:
                return 1 if final else -1  # the overlapping candidate cannot be checked yet
            if self._checks_out(buf, inner):
                return 0
            inner = buf.find(header, inner + 1, pos + length)
        return 1

    def _packet_or_reply(self, buf: bytes, pos: int, n: int, final: bool) -> int:
        """At a boundary, FF-led bytes that check out as a DMU packet may also read as a
        serial or version reply.  Rare (1 in 256), so only then look one frame further:
        a reading not followed by a valid frame loses; a packet followed by a packet
        wins; otherwise replies win when a reply follows them (commands are answered
        together, e.g. ``RSv``) and the frame after that is valid too, the packet in
        any other case.
        1: the packet, 0: the reply, -1: wait for more bytes."""
        _, reply_length = self._match_reply(buf, pos, n, final)
        if reply_length == 0:
            return 1
        if reply_length < 0:
            return 1 if final else -1  # a reply may still be arriving
        after_reply = self._next_frame(buf, pos + reply_length, n, final)
        after_packet = self._next_frame(buf, pos + self._length, n, final)
        if after_reply == "" or after_packet == "packet":
            return 1
        if after_reply is None or after_packet is None:
            return -1
        if after_reply == "reply":
            # the reply reading must hold one frame further: a packet whose first bytes
            # read as a version text and a one-byte reply leaves garbage after them
            _, second = self._match_reply(buf, pos + reply_length, n, final)
            if second <= 0:  # (0 cannot be: _next_frame found a reply there)
                return -1 if second < 0 else 1
            beyond = self._next_frame(buf, pos + reply_length + second, n, final)
            if beyond is None:
                return -1
            return 1 if beyond == "" else 0
        return 0 if after_packet == "" else 1

    def _next_frame(self, buf: bytes, at: int, n: int, final: bool) -> str | None:
        """What starts at ``at``: "packet", "reply", "end" (of the stream, at flush),
        "" (nothing valid), or None (the bytes are not there yet).  A version text
        without its FF is too weak a sign to decide on and counts as nothing."""
        if at >= n:
            return "end" if final else None
        b = buf[at]
        if b in spec.SINGLE_BYTE_REPLIES:
            return "reply"
        pending = False
        if b == self._h0:
            if at + self._length <= n:
                if buf.startswith(self._header, at) and self._checks_out(buf, at):
                    return "packet"
            elif not final and self._header.startswith(buf[at : at + len(self._header)]):
                pending = True
        if b == spec.VERSION_PREFIX:
            _, length = self._match_reply(buf, at, n, final)
            if length > 0:
                return "reply"
            if length < 0:
                return None
        return None if pending else ""

    def _emit(self, frames: list[Frame], kind: str, data: bytes, arrival_ns: int) -> None:
        frames.append(Frame(PROTOCOL, kind, data, arrival_ns))
        self.stats.frames[kind] += 1
        self._synced = True
