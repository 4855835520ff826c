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
    now: it starts over.  So does a gap of more than ``max_missing`` samples:
    that is a device restarting (a brownout, a replug) on a new phase, which
    the old line would pull up to 0.3 period off, with a small sigma, for a
    whole offset window.
    """

    def __init__(
        self,
        slope_window: int = 512,
        offset_window: int = 64,
        min_points: int = 8,
        max_missing: int = 8,
    ):
        self.slope_window = slope_window
        self.offset_window = offset_window
        self.min_points = min_points
        self._most_steps = max_missing + 1
        self._points: deque[tuple[int, int]] = deque()  # (index, host_ns - origin)
        self._origin = 0
        # exact sums over _points: x, y, x * x, x * y
        self._sx = self._sy = self._sxx = self._sxy = 0
        self._period_ns: float | None = None
        self._recent = _WindowHulls(min(offset_window, slope_window))
        self.restarts = 0

    def update(self, host_ns: int) -> tuple[int, float | None]:
        """(smoothed host ns, 1-sigma estimate ns or None while not yet fitted)."""
        pts = self._points
        if not pts:
            self._start(host_ns)
            return host_ns, None
        last_index, last_y = pts[-1]
        y = host_ns - self._origin
        gap = y - last_y
        period = self._period_ns
        if period is None:
            if gap <= 0:
                return host_ns, None
            self._period_ns = float(gap)
            self._add(last_index + 1, y)
            return host_ns, None
        steps = gap / period
        whole = round(steps)
        if whole < 1 or whole > self._most_steps or abs(steps - whole) > 0.3:
            self.restarts += 1
            self._start(host_ns)
            return host_ns, None
        x = last_index + whole
        self._add(x, y)
        n = len(pts)
        sx, sy = self._sx, self._sy
        slope = (n * self._sxy - sx * sy) / (n * self._sxx - sx * sx)
        self._period_ns = slope
        if n < self.min_points:
            return host_ns, None
        recent = self._recent
        lowest, highest = recent.envelope(slope, x)
        # RMS error of a minimum of m late-only delays spread over (max - min): ~ 1.4 spread/(m+1).
        sigma = 1.4 * (highest - lowest) / (recent.count + 1)
        return self._origin + round(lowest), sigma

    def _start(self, host_ns: int) -> None:
        """The first point of a (new) stream: index 0 at ``host_ns``."""
        self._points.clear()
        self._recent = _WindowHulls(self._recent.size)
        self._sx = self._sy = self._sxx = self._sxy = 0
        self._period_ns = None
        self._origin = host_ns
        self._add(0, 0)

    def _add(self, x: int, y: int) -> None:
        """Point (index ``x``, ``y`` = host_ns - origin) into the window and its sums."""
        pts = self._points
        pts.append((x, y))
        self._recent.append(x, y)
        sx, sy, sxx, sxy = self._sx + x, self._sy + y, self._sxx + x * x, self._sxy + x * y
        if len(pts) > self.slope_window:
            ox, oy = pts.popleft()
            sx, sy, sxx, sxy = sx - ox, sy - oy, sxx - ox * ox, sxy - ox * oy
        self._sx, self._sy, self._sxx, self._sxy = sx, sy, sxx, sxy


Point = tuple[int, int]


class _WindowHulls:
    """Lower and upper convex hulls of the last ``size`` points (x strictly increasing).

    Collinear points are kept on the hulls, so the minimum (maximum) of
    ``y - slope * x`` over the lower (upper) hull's vertices is the one over all
    the points, for any slope.  The window is a queue made of two stacks, each
    with its own hulls: new points go on the back (Andrew's monotone chain), the
    oldest leaves the front, whose hull was built from its newest point to its
    oldest with a note of what each point displaced, so that dropping a point
    undoes its insertion.  When the front is empty the back becomes the front.
    Amortised O(1) per point; exact integer arithmetic.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self.count = 0
        self._back: list[Point] = []
        self._back_lower: list[Point] = []
        self._back_upper: list[Point] = []
        # Front points, oldest last, each with the vertices it displaced from each hull.
        self._front: list[tuple[list[Point], list[Point]]] = []
        self._front_lower: list[Point] = []  # leftmost vertex last
        self._front_upper: list[Point] = []

    def envelope(self, slope: float, newest_x: int) -> tuple[float, float]:
        """(min over the lower hull, max over the upper hull) of y - slope * (x - newest_x).

        The extremes over all the points lie on the hulls (a handful of vertices),
        so only those are tried.
        """
        lower = self._front_lower + self._back_lower
        upper = self._front_upper + self._back_upper
        return (
            min([y - slope * (x - newest_x) for x, y in lower]),
            max([y - slope * (x - newest_x) for x, y in upper]),
        )

    def append(self, x: int, y: int) -> None:
        point = (x, y)
        self._back.append(point)
        _push_right(self._back_lower, point, 1)
        _push_right(self._back_upper, point, -1)
        self.count += 1
        if self.count > self.size:
            self._drop_oldest()

    def _drop_oldest(self) -> None:
        front = self._front
        if not front:
            front_lower, front_upper = self._front_lower, self._front_upper
            for point in reversed(self._back):
                front.append(
                    (_push_left(front_lower, point, 1), _push_left(front_upper, point, -1))
                )
            self._back.clear()
            self._back_lower.clear()
            self._back_upper.clear()
        lower_displaced, upper_displaced = front.pop()
        self._front_lower.pop()
        if lower_displaced:
            self._front_lower.extend(reversed(lower_displaced))
        self._front_upper.pop()
        if upper_displaced:
            self._front_upper.extend(reversed(upper_displaced))
        self.count -= 1


def _push_right(hull: list[Point], point: Point, sign: int) -> None:
    """Append ``point`` (right of all) to a lower (sign 1) or upper (sign -1) hull.

    Andrew's monotone chain: while the last vertex lies strictly above (lower hull)
    or below (upper hull) the line from the vertex before it to ``point``, it is no
    longer a vertex and is popped; collinear vertices stay.
    """
    px, py = point
    while len(hull) >= 2:
        (ox, oy), (ax, ay) = hull[-2], hull[-1]
        if sign * ((ax - ox) * (py - oy) - (ay - oy) * (px - ox)) < 0:
            hull.pop()
        else:
            break
    hull.append(point)


def _push_left(hull: list[Point], point: Point, sign: int) -> list[Point]:
    """Add ``point`` (left of all) to a hull stored leftmost last; the vertices it displaced."""
    px, py = point
    displaced: list[Point] = []
    while len(hull) >= 2:
        (ox, oy), (ax, ay) = hull[-2], hull[-1]
        if sign * ((ax - px) * (oy - py) - (ay - py) * (ox - px)) < 0:
            displaced.append(hull.pop())
        else:
            break
    hull.append(point)
    return displaced
