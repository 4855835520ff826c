"""The smoother's hull-based envelope gives exactly what a scan of the window gives."""

from __future__ import annotations

import dataclasses
import random

import pytest

from daemon.arrival import PeriodicSmoother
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
