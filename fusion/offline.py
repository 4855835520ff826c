"""Feed a time-ordered record stream through the Navigator (batch convenience).

``gps_interval_s`` withholds GPS position/velocity updates so that at most one fix per
interval is used once the filter runs (the Table-4 experiment: the filter coasts in
between).  Fixes before the filter runs (initial position and heading) always pass.
Truth records are ignored: the filter never sees them.
"""

from __future__ import annotations

from collections.abc import Iterable

from drivers.records import CompassReading, GpsFix, ImuSample
from fusion.config import FilterConfig
from fusion.navigator import Navigator, Phase
from fusion.pose import Pose
from fusion.sensor_model import SensorModel


def run(
    records: Iterable[object],
    config: FilterConfig,
    sensor_model: SensorModel,
    gps_interval_s: float | None = None,
    navigator: Navigator | None = None,
) -> list[Pose]:
    """Poses after every IMU sample once the filter runs."""
    nav = navigator if navigator is not None else Navigator(config, sensor_model)
    poses: list[Pose] = []
    next_gps_ns: int | None = None
    for record in records:
        if isinstance(record, ImuSample):
            nav.predict(record)
            pose = nav.pose()
            if pose is not None:
                poses.append(pose)
        elif isinstance(record, GpsFix):
            t = record.stamp.time_ns
            if t is None:
                continue
            if gps_interval_s is not None and nav.phase is Phase.RUNNING:
                if next_gps_ns is not None and t < next_gps_ns:
                    continue
                next_gps_ns = t + round(gps_interval_s * 1e9) - 50_000_000  # fix jitter slack
            nav.update(record)
        elif isinstance(record, CompassReading):
            nav.update(record)
    return poses


def merge(*streams: Iterable[object]) -> list[object]:
    """Records of several time-sorted streams in measurement-time order (stable)."""

    def key(record: object) -> int:
        stamp = getattr(record, "stamp", None)
        t = getattr(stamp, "time_ns", None) if stamp is not None else getattr(record, "time_ns", 0)
        return int(t or 0)

    out = [r for s in streams for r in s]
    out.sort(key=key)
    return out
