"""When did a frame's bytes leave the device?  Arrival corrections per port.

A read() returns a chunk at ``arrival_ns``; the chunk's last byte finished on
the wire a fixed latency earlier (USB adapter, driver), and every byte before
it a further 10 bit times (8N1) earlier.  So the first byte of a frame that
ends ``after`` bytes before the end of its chunk started at::

    arrival_ns - latency - (after + len(frame)) * 10 / baud

That still carries the host's scheduling jitter (late only, up to a few ms).
Devices that send on their own clock (the IMU in continuous mode, the
compass) send periodically, so :class:`PeriodicSmoother` fits a line through
the sample index and keeps its lower envelope: the earliest arrivals are the
least delayed ones.
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Sequence

from drivers.base import Frame

BITS_PER_BYTE = 10  # 8N1: start bit, 8 data bits, stop bit


def frame_end_offsets(data: bytes, frames: Sequence[Frame]) -> list[int]:
    """For each frame completed by chunk ``data``: bytes of the chunk after its last byte.

    Frames come in stream order; a frame may have begun in an earlier chunk.
    """
    offsets: list[int] = []
    start = 0
    for frame in frames:
        end = _find_end(data, frame.data, start)
        offsets.append(len(data) - end)
        start = end
    return offsets


def _find_end(data: bytes, wire: bytes, start: int) -> int:
    tail = wire[-16:]
    pos = data.find(tail, start)
    if pos >= 0:
        return pos + len(tail)
    # The frame ends within the first 16 bytes of what is left: its end is the
    # longest prefix of the rest that the frame ends with.
    for end in range(min(len(data), start + len(tail)), start, -1):
        if wire.endswith(data[start:end]):
            return end
    return len(data)


def first_byte_host_ns(
    arrival_ns: int, after: int, frame_len: int, baud: int, latency_ns: int
) -> int:
    """Host time at which the frame's first byte started on the wire."""
    wire_ns = (after + frame_len) * BITS_PER_BYTE * 1_000_000_000 // baud
    return arrival_ns - latency_ns - wire_ns


class PeriodicSmoother:
    """Measurement times of a periodic stream from late-jittered arrival times.

    The index of each sample is inferred from the gaps (a dropped sample is a
    gap of two periods).  The period is the least-squares slope of arrival
    against index over the last ``slope_window`` samples (exact integer sums,
    so hours of data lose no precision); the line is then lowered onto the
    earliest arrival among the last ``offset_window`` samples, because the
    earliest arrivals are the least delayed ones.  A gap that is not a whole
    number of periods (within 30 %) means the stream is not periodic right
    now: it starts over.
    """

    def __init__(self, slope_window: int = 512, offset_window: int = 64, min_points: int = 8):
        self.slope_window = slope_window
        self.offset_window = offset_window
        self.min_points = min_points
        self._points: deque[tuple[int, int]] = deque()  # (index, host_ns - origin)
        self._origin = 0
        self._sums = [0, 0, 0, 0]  # sum x, sum y, sum xx, sum xy
        self._period_ns: float | None = None
        self.restarts = 0

    def update(self, host_ns: int) -> tuple[int, float | None]:
        """(smoothed host ns, 1-sigma estimate ns or None while not yet fitted)."""
        pts = self._points
        if not pts:
            self._origin = host_ns
            self._add(0, host_ns)
            return host_ns, None
        last_index, last_y = pts[-1]
        gap = host_ns - self._origin - last_y
        period = self._period_ns
        if period is None:
            if gap <= 0:
                return host_ns, None
            self._period_ns = float(gap)
            self._add(last_index + 1, host_ns)
            return host_ns, None
        steps = gap / period
        whole = round(steps)
        if whole < 1 or abs(steps - whole) > 0.3:
            self.restarts += 1
            pts.clear()
            self._sums = [0, 0, 0, 0]
            self._period_ns = None
            self._origin = host_ns
            self._add(0, host_ns)
            return host_ns, None
        self._add(last_index + whole, host_ns)
        n = len(pts)
        sx, sy, sxx, sxy = self._sums
        slope = (n * sxy - sx * sy) / (n * sxx - sx * sx)
        self._period_ns = slope
        if n < self.min_points:
            return host_ns, None
        newest_x = pts[-1][0]
        recent = [
            y - slope * (x - newest_x)
            for x, y in itertools.islice(reversed(pts), self.offset_window)
        ]
        lowest = min(recent)
        # RMS error of a minimum of m late-only delays spread over (max - min): ~ 1.4 spread/(m+1).
        sigma = 1.4 * (max(recent) - lowest) / (len(recent) + 1)
        return self._origin + round(lowest), sigma

    def _add(self, x: int, host_ns: int) -> None:
        y = host_ns - self._origin
        pts, sums = self._points, self._sums
        pts.append((x, y))
        sums[0] += x
        sums[1] += y
        sums[2] += x * x
        sums[3] += x * y
        if len(pts) > self.slope_window:
            ox, oy = pts.popleft()
            sums[0] -= ox
            sums[1] -= oy
            sums[2] -= ox * ox
            sums[3] -= ox * oy
