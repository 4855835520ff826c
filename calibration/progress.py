"""Progress of long computations on stderr, throttled, one line per update off a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class StderrProgress:
    """Callable ``(text, fraction)``; what the modelling functions take as ``progress``."""

    def __init__(self, prefix: str, stream: TextIO | None = None, interval_s: float = 0.5):
        self.prefix = prefix
        self.stream = stream if stream is not None else sys.stderr
        self.interval_s = interval_s
        self._last = 0.0
        self._tty = self.stream.isatty()

    def __call__(self, text: str, fraction: float) -> None:
        now = time.monotonic()
        if fraction < 1.0 and now - self._last < self.interval_s:
            return
        self._last = now
        line = f"[{self.prefix}] {text} ({fraction:4.0%})"
        if self._tty:
            self.stream.write("\r" + line.ljust(78)[:78])
            if fraction >= 1.0:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def note(self, text: str) -> None:
        self.stream.write(f"[{self.prefix}] {text}\n")
        self.stream.flush()
