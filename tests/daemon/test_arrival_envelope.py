"""The smoother's hull-based envelope gives exactly what a scan of the window gives."""

from __future__ import annotations

import dataclasses
import random
from collections import deque

import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from daemon.arrival import PeriodicSmoother, _push_left, _push_right
from daemon.pipeline import _restamper
from drivers.records import CompassReading, ImuSample, ImuVariant, Stamp, TimeQuality


def _scan(smoother: PeriodicSmoother, slope: float) -> tuple[float, float, int]:
    """(lowest, highest, count) of y - slope (x - newest x) over the recent points, by a scan."""
    recent = list(smoother._points)[-smoother.offset_window :]
    newest_x = recent[-1][0]
    values = [y - slope * (x - newest_x) for x, y in recent]
    return min(values), max(values), len(values)


@pytest.mark.parametrize("seed", range(12))
def test_envelope_matches_a_scan_of_the_window(seed: int) -> None:
    rng = random.Random(seed)
    offset_window = rng.choice([1, 2, 5, 64])
    smoother = PeriodicSmoother(slope_window=rng.choice([64, 512]), offset_window=offset_window)
    period = rng.choice([10_000_000, 125_000_000])
    jitter = rng.choice([0, 1_000, 300_000])
    t = rng.randrange(10**12)
    fitted = 0
    for _ in range(1500):
        t += period * (2 if rng.random() < 0.01 else 1)
        if rng.random() < 0.003:
            t += period // 2  # not a whole number of periods: a restart
        host = t + (int(rng.expovariate(1 / jitter)) if jitter else rng.choice([0, 1]))
        smoothed, sigma = smoother.update(host)
        if sigma is None:
            continue
        fitted += 1
        assert smoother._period_ns is not None
        lowest, highest, count = _scan(smoother, smoother._period_ns)
        assert smoothed == smoother._origin + round(lowest)
        assert sigma == 1.4 * (highest - lowest) / (count + 1)
    assert fitted > 500


def test_restamp_equals_dataclasses_replace() -> None:
    stamp = Stamp(arrival_ns=5, time_ns=7, quality=TimeQuality.PPS_LOCKED, sigma_ns=3)
    for record in (
        ImuSample(stamp=Stamp(arrival_ns=5), variant=ImuVariant.AA55, gyro_z=0.1, accel_x=9.8),
        CompassReading(stamp=Stamp(arrival_ns=5), heading_rad=1.0, pitch_rad=None, roll_rad=0.2),
    ):
        restamped = _restamper(type(record))(record, stamp)
        expected = dataclasses.replace(record, stamp=stamp)
        assert type(restamped) is type(expected)
        assert restamped == expected
        with pytest.raises(dataclasses.FrozenInstanceError):
            restamped.stamp = stamp  # type: ignore[misc]


# -- the smoother against its implementation before the speed-up ------------------------

Point = tuple[int, int]


@st.composite
def _host_times(draw: st.DrawFn) -> list[int]:
    """Arrivals of a periodic stream: late jitter, dropped samples, now and then an odd
    gap or a step back (a restart), over runs long enough for the fit to take over."""
    period = draw(st.sampled_from([1, 3, 1_000_003, 10_000_000, 125_000_000]))
    jitter = draw(st.sampled_from([0, 2, 1_000, 3_000_000]))
    odd = draw(st.sampled_from([0.0, 0.002, 0.02]))  # chance of a gap that restarts the fit
    rng = random.Random(draw(st.integers(0, 2**32)))
    t = draw(st.integers(-(10**15), 10**15))
    out = []
    for _ in range(draw(st.sampled_from([1, 9, 70, 300, 900]))):
        chance = rng.random()
        if chance < odd:
            step = rng.choice([0.0, 0.5, 1.29, 1.31, -1.0, rng.uniform(-2.0, 5.0)])
        else:
            step = 2.0 if chance < 0.02 else 1.0  # 2: a dropped sample
        t += round(period * step)
        out.append(t + rng.randint(0, jitter))
    return out


@settings(max_examples=150, deadline=None)
@given(
    hosts=_host_times(),
    slope_window=st.sampled_from([2, 3, 8, 64, 512]),
    offset_window=st.sampled_from([1, 2, 5, 64]),
    min_points=st.sampled_from([1, 2, 8]),
)
def test_smoother_gives_what_the_old_implementation_gives(
    hosts: list[int], slope_window: int, offset_window: int, min_points: int
) -> None:
    new = PeriodicSmoother(slope_window, offset_window, min_points)
    old = OldSmoother(slope_window, offset_window, min_points)
    fitted = 0
    for host in hosts:
        got, want = new.update(host), old.update(host)
        assert repr(got) == repr(want)  # the same floats, to the bit (and the sign of zero)
        fitted += want[1] is not None
    event("fitted " + ("none" if not fitted else "some" if fitted < 100 else "many"))
    assert new.restarts == old.restarts
    assert list(new._points) == list(old._points)


class OldSmoother:
    """daemon.arrival.PeriodicSmoother before its hot path was written out (the oracle;
    the hull insertions are daemon.arrival's own, which came back unchanged)."""

    def __init__(self, slope_window: int = 512, offset_window: int = 64, min_points: int = 8):
        self.slope_window = slope_window
        self.offset_window = offset_window
        self.min_points = min_points
        self._points: deque[tuple[int, int]] = deque()  # (index, host_ns - origin)
        self._origin = 0
        self._sums = [0, 0, 0, 0]  # sum x, sum y, sum xx, sum xy
        self._period_ns: float | None = None
        self._recent = _OldHulls(min(offset_window, slope_window))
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
        if whole < 1 or whole > 9 or abs(steps - whole) > 0.3:  # max_missing = 8
            self.restarts += 1
            pts.clear()
            self._recent = _OldHulls(self._recent.size)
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
        # The extremes of y - slope * (x - newest_x) over the recent points lie on
        # their lower and upper hulls (a handful of points), so only those are tried.
        lowest = min([y - slope * (x - newest_x) for x, y in self._recent.lower])
        highest = max([y - slope * (x - newest_x) for x, y in self._recent.upper])
        # RMS error of a minimum of m late-only delays spread over (max - min): ~ 1.4 spread/(m+1).
        sigma = 1.4 * (highest - lowest) / (self._recent.count + 1)
        return self._origin + round(lowest), sigma

    def _add(self, x: int, host_ns: int) -> None:
        y = host_ns - self._origin
        pts, sums = self._points, self._sums
        pts.append((x, y))
        self._recent.append(x, y)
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


class _OldHulls:
    """The old smoother's window hulls."""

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

    @property
    def lower(self) -> list[Point]:
        return self._front_lower + self._back_lower

    @property
    def upper(self) -> list[Point]:
        return self._front_upper + self._back_upper

    def append(self, x: int, y: int) -> None:
        point = (x, y)
        self._back.append(point)
        _push_right(self._back_lower, point, 1)
        _push_right(self._back_upper, point, -1)
        self.count += 1
        if self.count > self.size:
            self._drop_oldest()

    def _drop_oldest(self) -> None:
        if not self._front:
            for point in reversed(self._back):
                self._front.append(
                    (
                        _push_left(self._front_lower, point, 1),
                        _push_left(self._front_upper, point, -1),
                    )
                )
            self._back.clear()
            self._back_lower.clear()
            self._back_upper.clear()
        lower_displaced, upper_displaced = self._front.pop()
        self._front_lower.pop()
        if lower_displaced:
            self._front_lower.extend(reversed(lower_displaced))
        self._front_upper.pop()
        if upper_displaced:
            self._front_upper.extend(reversed(upper_displaced))
        self.count -= 1


@pytest.mark.parametrize("rate_hz", [100.0, 8.0])
def test_a_device_restarting_on_a_new_phase_is_not_held_to_the_old_grid(rate_hz: float) -> None:
    # A brownout: 3 s silent, then the device samples again 0.25 period off its old
    # phase. Kept on the old grid, the stamps were a quarter period early (31 ms at 8 Hz)
    # for a whole offset window, with a sigma of under a millisecond.
    period = round(1e9 / rate_hz)
    rng = random.Random(7)
    smoother = PeriodicSmoother()

    def jitter() -> int:
        return rng.randrange(0, 500_000)  # late only, 0-0.5 ms

    for k in range(600):
        smoother.update(k * period + jitter())
    restart = 600 * period + 3_000_000_000 + period // 4
    errors = []
    for k in range(100):
        true = restart + k * period
        stamped, sigma = smoother.update(true + jitter())
        errors.append((stamped - true, sigma))
    assert smoother.restarts == 1
    assert max(abs(e) for e, _ in errors) < 600_000  # within the arrival jitter
    # where a sigma is stated, it covers the error
    assert all(s is None or abs(e) < 4 * s + 100_000 for e, s in errors)


def test_a_few_missing_samples_keep_the_grid() -> None:
    period = 10_000_000
    smoother = PeriodicSmoother()
    for k in [*range(100), *range(108, 200)]:  # 7 samples lost: still the same device clock
        smoother.update(k * period)
    assert smoother.restarts == 0
