"""Regression (found by the soak): a host clock step under NMEA-only time.

Without PPS the timebase fits a line through the receiver's time marks.  When
the host clock jumps (a VM pause, a suspend), the marks after the jump sit a
whole step off that line; the line used to fit straight through them, so for
the whole window (32 marks) every stamp was off by a fraction of the step
while claiming ``nmea_sigma_ms``, and the status showed nothing.  Now marks
that stay off the line restart it (counted in ``nmea_restarts``).
"""

from __future__ import annotations

import datetime as dt

from daemon.timebase import Timebase, TimebaseConfig
from drivers.gpstime import NS_PER_S, utc_datetime_to_ns
from drivers.records import GpsTimeMark, Stamp, TimeQuality

UTC0 = utc_datetime_to_ns(dt.datetime(2026, 5, 1, 10, 0, 0, tzinfo=dt.UTC))
H0 = 1_000 * NS_PER_S
JITTER_NS = (0, 7_000_000, -4_000_000, 12_000_000, -9_000_000, 3_000_000)  # serial reads, ms


def _feed(tb: Timebase, seconds: range, step_ns: int, step_at_s: int) -> None:
    for s in seconds:
        host = (
            H0 + s * NS_PER_S + JITTER_NS[s % len(JITTER_NS)] + (step_ns if s >= step_at_s else 0)
        )
        mark = GpsTimeMark(
            stamp=Stamp(arrival_ns=host), source="nmea:RMC", utc_ns=UTC0 + s * NS_PER_S
        )
        tb.time_mark(mark, host)


def _error_ns(tb: Timebase, s: float, step_ns: int) -> int:
    host = H0 + round(s * NS_PER_S) + step_ns
    found = tb.to_utc(host)
    assert found is not None and found[1] == TimeQuality.NMEA_ONLY
    return abs(found[0] - (UTC0 + round(s * NS_PER_S)))


def test_nmea_line_restarts_after_a_host_clock_step() -> None:
    step = 2 * NS_PER_S
    for last in (32, 35, 45, 55):  # before the fix: 1.21 s, 0.61 s, 0.50 s, 0.57 s off
        tb = Timebase(TimebaseConfig())
        _feed(tb, range(last + 1), step, step_at_s=30)
        assert tb.stats.nmea_restarts == 1
        assert tb.as_dict(H0 + last * NS_PER_S + step)["nmea_restarts"] == 1
        # Two marks after the step, time is right again (well inside the stated 100 ms).
        assert _error_ns(tb, last + 0.5, step) < 30_000_000, last


def test_jitter_alone_never_restarts_the_line() -> None:
    tb = Timebase(TimebaseConfig())
    _feed(tb, range(200), 0, step_at_s=1 << 30)
    assert tb.stats.nmea_restarts == 0
    assert _error_ns(tb, 199.5, 0) < 30_000_000


def test_one_late_mark_is_an_outlier_not_a_step() -> None:
    tb = Timebase(TimebaseConfig())
    _feed(tb, range(20), 0, step_at_s=1 << 30)
    late = H0 + 20 * NS_PER_S + 900_000_000  # one read held up by 0.9 s
    tb.time_mark(
        GpsTimeMark(stamp=Stamp(arrival_ns=late), source="nmea:RMC", utc_ns=UTC0 + 20 * NS_PER_S),
        late,
    )
    _feed(tb, range(21, 30), 0, step_at_s=1 << 30)
    assert tb.stats.nmea_restarts == 0
    assert _error_ns(tb, 29.5, 0) < 30_000_000
