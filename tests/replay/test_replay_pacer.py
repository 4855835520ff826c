"""The pacer: deterministic with an injected clock."""

from __future__ import annotations

import pytest

from replay.pacer import ManualClock, Pacer, parse_speed


def test_parse_speed() -> None:
    assert parse_speed("max").unpaced
    assert parse_speed("realtime").factor == 1.0
    assert parse_speed("x10").factor == 10.0
    assert parse_speed("X0.5").factor == 0.5
    assert str(parse_speed("x4")) == "x4"
    for bad in ("fast", "x0", "x-2", "xinf", "x", "10"):
        with pytest.raises(ValueError, match="speed"):
            parse_speed(bad)


def test_max_never_sleeps() -> None:
    clock = ManualClock()
    pacer = Pacer(parse_speed("max"), clock)
    for t in range(0, 10_000_000_000, 1_000_000_000):
        pacer.wait(t)
    assert clock.sleeps == []


def test_realtime_holds_each_message_until_due() -> None:
    clock = ManualClock(start_ns=5_000)
    pacer = Pacer(parse_speed("realtime"), clock)
    times = [100, 100 + 10_000_000, 100 + 50_000_000, 100 + 50_000_000]
    for t in times:
        pacer.wait(t)
    assert clock.sleeps == [10_000_000, 40_000_000]
    assert clock.now_ns() == 5_000 + 50_000_000


def test_speed_factor_scales_waits() -> None:
    clock = ManualClock()
    pacer = Pacer(parse_speed("x4"), clock)
    pacer.wait(0)
    pacer.wait(4_000_000_000)
    assert clock.sleeps == [1_000_000_000]


def test_late_messages_pass_at_once_and_schedule_does_not_slip() -> None:
    clock = ManualClock()
    pacer = Pacer(parse_speed("realtime"), clock)
    pacer.wait(0)
    clock.advance_ns(3_000_000_000)  # the consumer took 3 s on the first message
    pacer.wait(1_000_000_000)
    pacer.wait(2_000_000_000)
    assert clock.sleeps == []
    assert pacer.late == 2
    pacer.wait(4_000_000_000)  # due at 4 s on the original schedule
    assert clock.sleeps == [1_000_000_000]
