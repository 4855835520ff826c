"""The buffering every scanning framer shares: keep the unfinished tail, give it up at the end.

A subclass implements ``scan(buf, pos, end, arrival_ns, out) -> int`` (frame
``buf[pos:end]``, return where unconsumed input starts) and
``give_up(buf, pos) -> int`` (at end of input, drop the waiting candidate at
``pos``, counting it, and return where to scan on).
"""

from __future__ import annotations

from drivers.base import Frame, FramerStats


class StreamFramer:
    def __init__(self, stats: FramerStats | None = None) -> None:
        self.stats = FramerStats() if stats is None else stats
        self._buf = b""
        self._last_arrival_ns = 0

    def feed(self, data: bytes, arrival_ns: int = 0) -> list[Frame]:
        self.stats.bytes_in += len(data)
        self._last_arrival_ns = arrival_ns
        buf = self._buf + data if self._buf else data
        frames: list[Frame] = []
        pos = self.scan(buf, 0, len(buf), arrival_ns, frames)
        self._buf = buf[pos:]
        return frames

    def flush(self) -> list[Frame]:
        """End of input: waiting candidates will never complete; frames behind them are kept."""
        buf, pos = self._buf, 0
        frames: list[Frame] = []
        self._buf = b""
        while pos < len(buf):
            pos = self.scan(buf, pos, len(buf), self._last_arrival_ns, frames)
            if pos < len(buf):
                pos = self.give_up(buf, pos)
        return frames

    def scan(self, buf: bytes, pos: int, end: int, arrival_ns: int, out: list[Frame]) -> int:
        raise NotImplementedError

    def give_up(self, buf: bytes, pos: int) -> int:
        raise NotImplementedError
