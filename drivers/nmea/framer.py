"""Sans-IO NMEA-0183 framer: bytes in, checksum-valid sentences out.

A sentence runs from ``$`` to the first CR or LF.  What does not fit is
counted and skipped, never raised:

* bytes outside sentences (junk before ``$``, NUL padding): ``junk``;
* a new ``$`` before the line ended (two sentences glued): ``unterminated``;
* a control or non-ASCII byte inside a sentence: ``non-printable``;
* no ``*hh`` at the end: ``no-checksum``; a wrong one: ``bad-checksum``;
* longer than ``max_sentence_bytes`` without a line end: ``too-long``;
* an address that is not 2+ upper-case letters/digits: ``bad-address``.

These rules reproduce the set of sentences gpsd accepts on its regression
captures (``tests/drivers/test_gpsd_corpus.py``).

The hot path has no per-byte Python loop and no regex: one ``split`` of the
chunk into CR LF lines (``bytes.find`` for ``$`` and the line end on the
unfinished tail), ``bytes.translate`` to see that a line holds nothing but
sentence bytes, and the checksum of every sentence from one running XOR of
the whole chunk (numpy), since XOR-ing ~70 bytes in Python costs more than
everything else a sentence needs.  Anything unusual takes the exact, slower
path (:meth:`NmeaFramer.step`), which also learns new addresses.
"""

from __future__ import annotations

import re
import string
from collections.abc import Callable

import numpy as np

from drivers.base import Frame, FramerStats
from drivers.framing import StreamFramer
from drivers.nmea.spec import checksum

# The first byte that cannot continue a sentence: anything outside printable
# ASCII, and '$' (the start of the next sentence).
_STOP = re.compile(rb"[^\x20-\x23\x25-\x7e]")
_SENTENCE_BYTES = bytes(b for b in range(0x20, 0x7F) if b != ord("$"))  # the complement
# "*4A", "*4a", ... -> 0x4A: finds and validates a checksum field in one look-up
_CHECKSUM_FIELDS = {
    f"*{a}{b}".encode(): int(a + b, 16) for a in string.hexdigits for b in string.hexdigits
}
_HEX = frozenset(b"0123456789ABCDEFabcdef")
_ADDRESS = re.compile(rb"[A-Z][A-Z0-9]+")
CR, LF, DOLLAR = 0x0D, 0x0A, 0x24
_TALKER_LEN = 5  # GPGGA: 2-letter talker + 3-letter sentence type
_MAX_KINDS = 256  # cache of address -> kind; bounded, since garbage can invent addresses


def sentence_kind(address: bytes) -> str:
    """``GPGGA`` -> ``GGA``; proprietary (``P...``) and odd addresses stay whole."""
    text = address.decode("ascii")
    if len(text) == _TALKER_LEN and text[0] != "P":
        return text[2:]
    return text


def holds_sentence(buf: bytes, start: int, end: int) -> bool:
    """Whether ``buf[start:end]`` holds a whole checksum-valid sentence (pure: no counts).

    The mixed GPS framer asks this of the bytes behind a SiRF header that is still
    waiting for its length: NMEA there means the header was a false start.
    """
    find, search = buf.find, _STOP.search
    at = find(b"$", start, end)
    while at >= 0:
        stop = search(buf, at + 1, end)
        if stop is None:
            return False
        line_end = stop.start()
        star = line_end - 3
        if (
            buf[line_end] in (CR, LF)
            and star > at
            and _CHECKSUM_FIELDS.get(buf[star:line_end]) == checksum(buf[at + 1 : star])
        ):
            return True
        at = find(b"$", at + 1, end)
    return False


class NmeaFramer(StreamFramer):
    """Splits a byte stream into NMEA sentences; see the module docstring for the rules."""

    protocol = "nmea"

    def __init__(self, max_sentence_bytes: int = 120, stats: FramerStats | None = None) -> None:
        super().__init__(stats)
        self.max_sentence_bytes = max_sentence_bytes
        # called with (reason, bytes) for every rejected sentence, when set (tests, tools)
        self.on_reject: Callable[[str, bytes], None] | None = None
        self._kinds: dict[bytes, str] = {}  # address seen valid -> frame kind

    def give_up(self, buf: bytes, pos: int) -> int:
        """A partial sentence at end of input: nothing complete can follow it."""
        self.stats.reject("truncated", len(buf) - pos)
        return len(buf)

    def junk(self, buf: bytes, start: int, end: int) -> None:
        """Count bytes between sentences as dropped; line ends there are not junk."""
        if end > start:
            n = end - start - buf.count(b"\r", start, end) - buf.count(b"\n", start, end)
            if n:
                self.stats.bytes_dropped["junk"] += n

    def scan(self, buf: bytes, pos: int, end: int, arrival_ns: int, out: list[Frame]) -> int:
        """Frame ``buf[pos:end]``; return where unconsumed input starts."""
        running_xor = _running_xor(buf)
        lines_end = buf.rfind(b"\r\n", pos, end)
        if lines_end >= 0:  # the whole CR LF lines first, the unfinished rest after
            self._lines(buf, pos, lines_end, arrival_ns, out, running_xor=running_xor)
            pos = lines_end + 2
        return self._sentences(buf, pos, end, arrival_ns, out, running_xor=running_xor)

    def _lines(
        self,
        buf: bytes,
        pos: int,
        stop: int,
        arrival_ns: int,
        out: list[Frame],
        *,
        running_xor: bytes,
    ) -> None:
        """Frame the CR LF lines of ``buf[pos:stop + 2]``.

        A line that is one well-formed sentence of a known address is a frame;
        any other line goes through the exact path, on its own: nothing in a
        line can change how the next one is framed.
        """
        kinds, frames, longest = self._kinds, self.stats.frames, self.max_sentence_bytes
        for line in buf[pos:stop].split(b"\r\n"):
            start, pos = pos, pos + len(line) + 2
            if line[:1] == b"$" and len(line) <= longest:
                declared = _CHECKSUM_FIELDS.get(line[-3:])
                body = line[1:-3]
                if declared is not None and not body.translate(None, _SENTENCE_BYTES):
                    kind = kinds.get(body.partition(b",")[0])
                    star = start + len(line) - 3
                    if kind is not None and running_xor[star - 1] ^ running_xor[start] == declared:
                        frames[kind] += 1
                        out.append(Frame("nmea", kind, line, arrival_ns))
                        continue
            self._sentences(buf, start, pos, arrival_ns, out, running_xor=running_xor)

    def _sentences(
        self,
        buf: bytes,
        pos: int,
        end: int,
        arrival_ns: int,
        out: list[Frame],
        *,
        running_xor: bytes,
    ) -> int:
        """Frame ``buf[pos:end]`` sentence by sentence; return where unconsumed input starts."""
        find, kinds, frames = buf.find, self._kinds, self.stats.frames
        longest = self.max_sentence_bytes
        while pos < end:
            start = find(b"$", pos, end)
            if start < 0:
                self.junk(buf, pos, end)
                return end
            if start > pos:
                self.junk(buf, pos, start)
            # Fast path: a well-formed sentence of a known address, ending in CR or LF.
            window = min(start + longest + 1, end)
            at = find(b"\r", start + 1, window)
            if at < 0:
                at = find(b"\n", start + 1, window)
            star = at - 3
            if star > start:
                declared = _CHECKSUM_FIELDS.get(buf[star:at])
                body = buf[start + 1 : star]
                if declared is not None and not body.translate(None, _SENTENCE_BYTES):
                    kind = kinds.get(body.partition(b",")[0])
                    if kind is not None and running_xor[star - 1] ^ running_xor[start] == declared:
                        frames[kind] += 1
                        out.append(Frame("nmea", kind, buf[start:at], arrival_ns))
                        # step over CR LF here, so the next gap is empty, not "junk"
                        pos = at + 2 if buf[at : at + 2] == b"\r\n" else at + 1
                        continue
            after = self.step(buf, start, end, arrival_ns, out)  # the slow, exact path
            if after is None:
                return start  # wait for the rest of the line
            pos = after
        return pos

    def step(
        self, buf: bytes, start: int, end: int, arrival_ns: int, out: list[Frame]
    ) -> int | None:
        """One sentence at ``buf[start] == '$'``: where to go on, or None: "need more"."""
        stop = _STOP.search(buf, start + 1, end)
        if stop is None:
            if end - start > self.max_sentence_bytes:
                self.reject("too-long", buf, start, end)
                return end
            return None
        stop_at = stop.start()
        byte = buf[stop_at]
        if byte in (CR, LF):
            self.sentence(buf, start, stop_at, arrival_ns, out)
            return stop_at + 1
        # '$' (glued) or a control/binary byte: the sentence so far is lost; the
        # stop byte itself is looked at again (it may start the next frame).
        self.broken(buf, start, stop_at, "unterminated" if byte == DOLLAR else "non-printable")
        return stop_at

    def broken(self, buf: bytes, start: int, stop: int, reason: str) -> None:
        if stop - start <= 1:  # a lone '$' (e.g. "$$GPGGA"): junk, not a sentence
            self.stats.bytes_dropped["junk"] += stop - start
        else:
            self.reject(reason, buf, start, stop)

    def reject(self, reason: str, buf: bytes, start: int, stop: int) -> None:
        self.stats.reject(reason, stop - start)
        if self.on_reject is not None:
            self.on_reject(reason, buf[start:stop])

    def sentence(
        self, buf: bytes, start: int, stop: int, arrival_ns: int, out: list[Frame]
    ) -> None:
        """Validate ``buf[start:stop]`` (``$`` to before the line end)."""
        n = stop - start
        if n <= 1:
            self.stats.bytes_dropped["junk"] += n
            return
        if n > self.max_sentence_bytes:
            self.reject("too-long", buf, start, stop)
            return
        star = stop - 3
        if (
            star <= start
            or buf[star] != 0x2A
            or buf[star + 1] not in _HEX
            or buf[star + 2] not in _HEX
        ):
            self.reject("no-checksum", buf, start, stop)
            return
        body = buf[start + 1 : star]
        if checksum(body) != int(buf[star + 1 : stop], 16):
            self.reject("bad-checksum", buf, start, stop)
            return
        comma = body.find(b",")
        address = body if comma < 0 else body[:comma]
        if _ADDRESS.fullmatch(address) is None:
            self.reject("bad-address", buf, start, stop)
            return
        kind = sentence_kind(address)
        if len(self._kinds) < _MAX_KINDS:
            self._kinds[address] = kind
        self.stats.frames[kind] += 1
        out.append(Frame("nmea", kind, buf[start:stop], arrival_ns))


def _running_xor(buf: bytes) -> bytes:
    """XOR of ``buf[0..i]`` at ``i``: the checksum of ``buf[a+1:b]`` is ``r[b-1] ^ r[a]``."""
    return np.bitwise_xor.accumulate(np.frombuffer(buf, np.uint8)).tobytes()
