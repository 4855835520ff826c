"""Line framer for the HMR3300: CR LF lines -> heading / magnetic / reply / banner frames.

Robust to garbage and partial lines: each line's tail is matched against the
sentence patterns (``spec.py``), so junk glued in front of a sentence (a line
cut by a power-up, noise on the wire) costs only the junk.  Junk that ends in
digits, ``.``, ``+`` or ``-`` is indistinguishable from the sentence's first
number and corrupts that line (the format has no start marker or checksum).

``Frame.data`` is the sentence without its CR LF.  Drops are counted by
reason: ``garbage`` (bytes before a sentence on its line), ``malformed``
(lines that match nothing), ``empty`` (blank lines), ``overlong`` (bytes
cut from the front of a line longer than ``spec.MAX_LINE``), ``truncated``
(a last line without line feed at ``flush()``).
"""

from __future__ import annotations

from drivers.base import Frame, FramerStats
from drivers.hmr3300 import spec

PROTOCOL = "hmr3300"
_PRINTABLE = frozenset(range(0x20, 0x7F))


def classify(line: bytes) -> tuple[str, int] | None:
    """(frame kind, start of the sentence in ``line``), or None."""
    m = spec.HEADING_LINE.search(line)
    if m:
        return "heading", m.start(1)
    m = spec.MAGNETIC_LINE.search(line)
    if m:
        return "magnetic", m.start(1)
    if line.endswith(spec.INVALID_COMMAND):
        return "invalid-command", len(line) - len(spec.INVALID_COMMAND)
    at = line.find(spec.BANNER_MARK)
    if at >= 0 and all(b in _PRINTABLE for b in line[at:]):
        return "banner", at
    return None


class Hmr3300Framer:
    def __init__(self) -> None:
        self.stats = FramerStats()
        self._pending = b""

    def feed(self, data: bytes, arrival_ns: int = 0) -> list[Frame]:
        self.stats.bytes_in += len(data)
        buf = self._pending + data
        frames: list[Frame] = []
        start = 0
        while True:
            end = buf.find(b"\n", start)
            if end < 0:
                break
            self._line(buf[start:end], arrival_ns, frames)
            start = end + 1
        rest = buf[start:]
        if len(rest) > spec.MAX_LINE:  # keep the newest bytes: the sentence is at the end
            self.stats.bytes_dropped["overlong"] += len(rest) - spec.MAX_LINE
            rest = rest[-spec.MAX_LINE :]
        self._pending = rest
        return frames

    def flush(self) -> list[Frame]:
        if self._pending:
            self.stats.reject("truncated", len(self._pending))
        self._pending = b""
        return []

    def _line(self, line: bytes, arrival_ns: int, frames: list[Frame]) -> None:
        stats = self.stats
        if len(line) > spec.MAX_LINE:
            stats.bytes_dropped["overlong"] += len(line) - spec.MAX_LINE
            line = line[-spec.MAX_LINE :]
        body = line[:-1] if line.endswith(b"\r") else line
        if not body.strip():
            stats.bytes_dropped["empty"] += len(line) + 1
            return
        found = classify(body)
        if found is None:
            stats.reject("malformed", len(line) + 1)
            return
        kind, at = found
        if body[:at].strip():  # leading blanks are formatting, anything else is junk
            stats.bytes_dropped["garbage"] += at
        frames.append(Frame(PROTOCOL, kind, body[at:], arrival_ns))
        stats.frames[kind] += 1
