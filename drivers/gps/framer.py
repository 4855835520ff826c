"""NMEA and SiRF binary mixed on one stream (a SiRF receiver switching modes).

Like gpsd's packet lexer, the framer looks at the next byte that can start
a frame: ``$`` starts an NMEA sentence, ``A0 A2`` a SiRF frame; everything
in between is junk.  Each candidate is handed to the NMEA or SiRF framer's
single-step function, so the rules (resync, wait for more, reasons) are the
same as on a pure stream.  An NMEA sentence stops at the first non-printable
byte, so a binary frame right after a broken sentence is not lost.  The
next ``$`` and ``A0 A2`` are searched with ``bytes.find`` and remembered, so
the stream is scanned once, not once per frame.  A SiRF header still waiting
for its length while a whole NMEA sentence (or SiRF frame) has come in behind
it is taken as a false start, so noise that looks like ``A0 A2`` does not hold
the sentences behind it back and stamp them seconds late.
"""

from __future__ import annotations

from drivers.base import Frame
from drivers.framing import StreamFramer
from drivers.nmea.framer import NmeaFramer, holds_sentence
from drivers.sirf.framer import SirfFramer
from drivers.sirf.spec import START

_A0 = 0xA0


class GpsFramer(StreamFramer):
    protocol = "gps"

    def __init__(self, max_sentence_bytes: int = 120, max_payload: int = 2047) -> None:
        super().__init__()
        self._nmea = NmeaFramer(max_sentence_bytes, stats=self.stats)
        self._sirf = SirfFramer(max_payload, stats=self.stats)

    def give_up(self, buf: bytes, pos: int) -> int:
        """A waiting candidate at end of input: resync one byte on, keep what follows."""
        self.stats.reject("truncated", 1)
        return pos + 1

    def scan(self, buf: bytes, pos: int, end: int, arrival_ns: int, out: list[Frame]) -> int:
        dollar = sync = -2  # next '$' / A0 A2 at or after pos; -2: not searched yet
        while pos < end:
            if dollar != -1 and dollar < pos:
                dollar = buf.find(b"$", pos, end)
            if sync != -1 and sync < pos:
                sync = buf.find(START, pos, end)
            if dollar < 0 and sync < 0:
                keep = end - 1 if buf[end - 1] == _A0 else end
                self._nmea.junk(buf, pos, keep)
                return keep
            is_nmea = sync < 0 or 0 <= dollar < sync
            start = dollar if is_nmea else sync
            self._nmea.junk(buf, pos, start)
            if is_nmea:
                after = self._nmea.step(buf, start, end, arrival_ns, out)
            else:
                after = self._sirf.step(buf, start, end, arrival_ns, out)
                if after is None and dollar >= 0 and holds_sentence(buf, start + 2, end):
                    # a SiRF header waiting for its length while whole NMEA sentences
                    # come in behind it: a false start (line noise), not a frame
                    self.stats.reject("bad-length", 1)
                    after = start + 1
            if after is None:
                return start
            pos = after
        return pos
