"""Sans-IO SiRF binary framer.

Candidates start at ``A0 A2`` (found with ``bytes.find``).  A candidate whose
length runs past the data so far waits for more bytes; one that fails
(length 0 or above ``max_payload``, wrong checksum, no ``B0 B3``) is
counted and the search resumes **one byte** later, because ``A0 A2`` also
occurs inside payloads.  A candidate still waiting for its length while a whole
valid frame has come in behind it is a false start too (``bad-length``): a
corrupted length byte must not hold good frames back for up to 2 KB.  At end
of input (``flush``), waiting candidates are given up the same way, so frames
behind a false start are recovered.
"""

from __future__ import annotations

from drivers.base import Frame, FramerStats
from drivers.framing import StreamFramer
from drivers.sirf.spec import END, HEADER_LEN, MAX_PAYLOAD, START, TRAILER_LEN, checksum

_A0 = 0xA0


class SirfFramer(StreamFramer):
    protocol = "sirf"

    def __init__(self, max_payload: int = MAX_PAYLOAD, stats: FramerStats | None = None) -> None:
        super().__init__(stats)
        self.max_payload = max_payload

    def holds_frame(self, buf: bytes, start: int, end: int) -> bool:
        """Whether ``buf[start:end]`` holds a whole valid frame (pure: no counts)."""
        at = buf.find(START, start, end)
        while at >= 0 and end - at >= HEADER_LEN:
            n = (buf[at + 2] << 8) | buf[at + 3]
            stop = at + HEADER_LEN + n + TRAILER_LEN
            if 0 < n <= self.max_payload and stop <= end and buf[stop - 2 : stop] == END:
                body = buf[at + HEADER_LEN : at + HEADER_LEN + n]
                if ((buf[stop - 4] << 8) | buf[stop - 3]) == checksum(body):
                    return True
            at = buf.find(START, at + 1, end)
        return False

    def give_up(self, buf: bytes, pos: int) -> int:
        self.stats.reject("truncated", 1)
        return pos + 1  # resync one byte on, like any failed candidate

    def scan(self, buf: bytes, pos: int, end: int, arrival_ns: int, out: list[Frame]) -> int:
        while pos < end:
            start = buf.find(START, pos, end)
            if start < 0:
                keep = end - 1 if buf[end - 1] == _A0 else end  # maybe the first sync byte
                self.stats.bytes_dropped["junk"] += keep - pos
                return keep
            self.stats.bytes_dropped["junk"] += start - pos
            after = self.step(buf, start, end, arrival_ns, out)
            if after is None:
                return start
            pos = after
        return pos

    def step(
        self, buf: bytes, start: int, end: int, arrival_ns: int, out: list[Frame]
    ) -> int | None:
        """One candidate at ``buf[start:start+2] == A0 A2``: where to go on, or None: need more."""
        if end - start < HEADER_LEN:
            return None
        n = (buf[start + 2] << 8) | buf[start + 3]
        if n == 0 or n > self.max_payload:
            self.stats.reject("bad-length", 1)
            return start + 1
        stop = start + HEADER_LEN + n + TRAILER_LEN
        if stop > end:
            if self.holds_frame(buf, start + 2, end):
                # a whole frame behind a header still waiting for its length: the header
                # was a false start (line noise, a corrupted length), and waiting for it
                # would hold good frames back and stamp them with a later arrival
                self.stats.reject("bad-length", 1)
                return start + 1
            return None
        body = start + HEADER_LEN
        payload = buf[body : body + n]
        if buf[stop - 2 : stop] != END:
            self.stats.reject("bad-end", 1)
            return start + 1
        if ((buf[body + n] << 8) | buf[body + n + 1]) != checksum(payload):
            self.stats.reject("bad-checksum", 1)
            return start + 1
        kind = str(payload[0])
        self.stats.frames[kind] += 1
        out.append(Frame("sirf", kind, buf[start:stop], arrival_ns))
        return stop
