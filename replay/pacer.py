"""Pacing a replay: as fast as possible, real time, or N times real time.

The pacer only decides *when* the next message is handed on; it never
changes what is handed on.  Message times come from the recording, so the
replay's output is the same at every speed.  The clock is injected: the
command line uses the host's monotonic clock, tests use a :class:`ManualClock`
that advances only when the pacer sleeps, which makes pacing deterministic.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol


class Clock(Protocol):
    def now_ns(self) -> int:
        """Monotonic time, ns."""
        ...

    def sleep_ns(self, duration_ns: int) -> None:
        """Block for ``duration_ns`` (> 0)."""
        ...


class MonotonicClock:
    """The host's monotonic clock and a real sleep."""

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_ns(self, duration_ns: int) -> None:
        time.sleep(duration_ns / 1e9)


class ManualClock:
    """A clock that moves only when told to (or when someone sleeps on it)."""

    def __init__(self, start_ns: int = 0) -> None:
        self._now_ns = start_ns
        self.sleeps: list[int] = []  # every sleep asked for, in order

    def now_ns(self) -> int:
        return self._now_ns

    def sleep_ns(self, duration_ns: int) -> None:
        self.sleeps.append(duration_ns)
        self._now_ns += duration_ns

    def advance_ns(self, duration_ns: int) -> None:
        self._now_ns += duration_ns


@dataclass(frozen=True, slots=True)
class Speed:
    """A replay speed: ``factor`` times real time, or unpaced when ``factor`` is None."""

    factor: float | None

    @property
    def unpaced(self) -> bool:
        return self.factor is None

    def __str__(self) -> str:
        if self.factor is None:
            return "max"
        return "realtime" if self.factor == 1.0 else f"x{self.factor:g}"


def parse_speed(text: str) -> Speed:
    """``max`` | ``realtime`` | ``xN`` (N > 0, e.g. ``x10``, ``x0.5``)."""
    word = text.strip().lower()
    if word == "max":
        return Speed(None)
    if word == "realtime":
        return Speed(1.0)
    if word.startswith("x"):
        try:
            factor = float(word[1:])
        except ValueError:
            factor = float("nan")
        if factor > 0 and factor != float("inf"):
            return Speed(factor)
    raise ValueError(f"speed {text!r}: expected max, realtime or xN with N > 0 (e.g. x10)")


class Pacer:
    """Holds each message back until its recorded time, scaled by the speed, has come.

    The first message anchors recording time to clock time; message ``t``
    is then due at ``anchor_clock + (t - anchor_t) / factor``.  Messages
    that are late (the consumer is slower than the speed) are passed on at
    once and counted; the schedule does not slip, so the replay catches up.
    """

    def __init__(self, speed: Speed, clock: Clock | None = None) -> None:
        self.speed = speed
        self.clock: Clock = clock if clock is not None else MonotonicClock()
        self._anchor: tuple[int, int] | None = None  # (message time, clock time)
        self.waited_ns = 0
        self.late = 0  # messages that were already overdue when they came

    def wait(self, message_time_ns: int) -> None:
        """Return when the message recorded at ``message_time_ns`` is due."""
        factor = self.speed.factor
        if factor is None:
            return
        now = self.clock.now_ns()
        if self._anchor is None:
            self._anchor = (message_time_ns, now)
            return
        anchor_t, anchor_clock = self._anchor
        due = anchor_clock + round((message_time_ns - anchor_t) / factor)
        if due > now:
            self.clock.sleep_ns(due - now)
            self.waited_ns += due - now
        elif due < now:
            self.late += 1


MAX_SPEED = Speed(None)
