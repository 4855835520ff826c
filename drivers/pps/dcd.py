"""PPS from a serial port's DCD line, in user space: TIOCMIWAIT in a thread.

The fallback when the kernel PPS line discipline (``ldattach 18``) is not
available.  A worker thread blocks in ``ioctl(fd, TIOCMIWAIT, TIOCM_CD)``
(CPython releases the GIL for this int-argument ioctl), stamps
``time.monotonic_ns()`` the moment it wakes, then reads the line level with
TIOCMGET: the edge that reaches the ``assert_level`` is the assert edge.

Sequence numbers come from the driver's interrupt counter (TIOCGICOUNT,
``serial_icounter_struct.dcd`` counts every DCD transition) when the driver
has one, so edges the thread slept through still show up as a sequence gap;
otherwise the source counts the asserts it saw.

Limits: the wake-up latency of a Python thread (UNCONFIRMED, to be measured
on the target) is in every stamp; a wait cannot be interrupted, so after
``close()`` the thread ends at the next DCD change.  Pseudo-terminals have
no modem lines: opening a pty here fails with ENOTTY at the first wait.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import struct
import termios
import time
from typing import Literal

from drivers.pps.source import ThreadedPpsSource
from drivers.records import PpsEdge

# struct serial_icounter_struct { int cts, dsr, rng, dcd; int rx, tx; int frame, overrun,
# parity, brk; int buf_overrun; int reserved[9]; }: 20 ints, dcd at offset 12.
ICOUNTER = struct.Struct("=20i")
ICOUNTER_DCD = 3


def dcd_is_asserted(modem_bits: int, assert_level: Literal["high", "low"]) -> bool:
    high = bool(modem_bits & termios.TIOCM_CD)
    return high if assert_level == "high" else not high


def next_sequence(sequence: int, last_count: int | None, count: int | None) -> int:
    """Assert sequence after a wake-up, from the DCD transition counter when known.

    Two transitions (assert + clear) separate consecutive asserts; a larger
    jump means the thread missed whole pulses.
    """
    if last_count is None or count is None:
        return sequence + 1
    transitions = count - last_count
    return sequence + max(1, transitions // 2)


def is_assert_wakeup(asserted: bool, transitions: int | None) -> bool:
    """Whether a TIOCMIWAIT wake-up stands for an assert edge.

    The level read after waking says which edge it was, except for a pulse shorter
    than the wake-up latency: the line is clear again by then, and the DCD counter
    (``transitions`` since the last wake-up, None without one) shows that both of
    its edges went by.  gpsd takes such an "invisible pulse" too.
    """
    if asserted:
        return True
    return transitions is not None and transitions >= 2


class DcdPpsSource(ThreadedPpsSource):
    def __init__(self, port: str | int, assert_level: Literal["high", "low"] = "high") -> None:
        super().__init__()
        if isinstance(port, int):
            self._fd, self._own_fd, name = port, False, f"fd{port}"
        else:
            self._fd = os.open(port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
            self._own_fd, name = True, port
        self.source_name = f"dcd:{name}"
        self._assert_level = assert_level
        self._sequence = 0
        self._last_count: int | None = None  # DCD transitions at the last assert
        self._wake_count: int | None = None  # ... and at the last wake-up

    def _dcd_count(self) -> int | None:
        buf = bytearray(ICOUNTER.size)
        try:
            fcntl.ioctl(self._fd, termios.TIOCGICOUNT, buf, True)
        except OSError:
            return None  # driver without interrupt counters
        return int(ICOUNTER.unpack(buf)[ICOUNTER_DCD])

    def wait_edge(self) -> PpsEdge | None:
        fcntl.ioctl(self._fd, termios.TIOCMIWAIT, termios.TIOCM_CD)
        host_ns = time.monotonic_ns()  # first thing after the wake-up
        if self._stop.is_set():
            return None
        bits = bytearray(4)
        fcntl.ioctl(self._fd, termios.TIOCMGET, bits, True)
        count = self._dcd_count()
        since_wake = None if count is None or self._wake_count is None else count - self._wake_count
        self._wake_count = count
        asserted = dcd_is_asserted(struct.unpack("=i", bits)[0], self._assert_level)
        if not is_assert_wakeup(asserted, since_wake):
            return None  # the clear edge
        self._sequence = next_sequence(self._sequence, self._last_count, count)
        self._last_count = count
        return PpsEdge(host_ns=host_ns, sequence=self._sequence, source=self.source_name)

    async def close(self) -> None:
        self._join_timeout_s = 0.0  # a blocked TIOCMIWAIT cannot be woken from here
        await super().close()

    def release(self) -> None:
        if self._own_fd:
            with contextlib.suppress(OSError):
                os.close(self._fd)
