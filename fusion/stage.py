"""The filter stage: the one piece of code that drives the :class:`~fusion.navigator.Navigator`.

The daemon's pipeline, raw and decoded replay, evaluate (the Table 4 experiment), the RTS
smoother and the benchmarks all hand their records to a :class:`FilterStage`.  It owns
the rules that used to be copied between those loops:

* **time**: a record is used only with a measurement time of quality NMEA_ONLY or better
  (``skipped_untimed`` otherwise); an IMU sample not after the last one used is left out
  (``skipped_backwards``);
* **pose cadence**: a pose after the IMU sample that crosses each line of a grid of
  ``pose_period_ns`` on the measurement time, or after every IMU sample (period 0);
* **GPS withholding** (``gps_interval_s``, Table 4): once the filter runs, at most one fix
  per interval is used (``withheld_gps`` counts the others); before, every fix passes;
* **the error guard**: an exception from ``predict``, ``update`` or ``pose``, or a pose
  that is not finite, is a *fault*: counted by step, logged once per burst (a burst ends
  at the next good pose), and the navigator is replaced by a fresh one from the factory.
  No exception leaves the stage, and no non-finite pose either.  The consumers are told:
  the next IMU sample brings the last good pose again, at that sample's time, with
  integrity ``invalid``; the fresh navigator's poses of its first ``reset_hold_s`` (the
  ``[filter]`` key of the navigator's own resets) are marked ``reset``.

Counters that the navigator keeps (IMU gaps, measurements ahead of the IMU, resets by
kind, ...) are summed over the navigators a re-initialisation retired, so they never go
back.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from drivers.records import CompassReading, GpsFix, ImuSample, TimeQuality
from fusion.config import FilterConfig
from fusion.navigator import MagneticModel, Navigator, Phase
from fusion.pose import Integrity, Pose
from fusion.sensor_model import SensorModel

log = logging.getLogger(__name__)

NavigatorFactory = Callable[[], Navigator]
"""A fresh navigator per call: the stage's first one and one per re-initialisation."""

GPS_INTERVAL_SLACK_NS = 50_000_000  # a fix this early on the withholding grid still counts
# ints kept by a navigator, summed over re-initialisations
NAVIGATOR_COUNTS = ("imu_gaps", "ahead_of_imu", "repeated_fixes", "covariance_repairs")


def navigators(
    config: FilterConfig,
    sensor_model: SensorModel,
    *,
    magnetic_model: MagneticModel | None = None,
    record: bool = False,
) -> NavigatorFactory:
    """The default factory: navigators of one config and sensor model."""
    return functools.partial(
        Navigator, config, sensor_model, record=record, magnetic_model=magnetic_model
    )


@dataclass(slots=True)
class StageCounters:
    predicts: int = 0
    updates: Counter[str] = field(default_factory=Counter)  # by record type, used
    rejected_updates: Counter[str] = field(default_factory=Counter)  # refused by the filter
    skipped_untimed: int = 0  # no measurement time, or one worse than NMEA_ONLY
    skipped_backwards: int = 0  # an IMU time not after the filter's last
    withheld_gps: int = 0  # fixes left out by gps_interval_s
    poses: int = 0
    faults: Counter[str] = field(default_factory=Counter)  # by step: predict/update/pose/non_finite
    reinits: int = 0  # fresh navigators after faults
    integrity: Counter[str] = field(default_factory=Counter)  # poses delivered, by integrity

    def as_dict(self) -> dict[str, object]:
        faults = sum(self.faults.values())
        return {
            "predicts": self.predicts,
            "updates": dict(self.updates),
            "rejected_updates": dict(self.rejected_updates),
            "skipped_untimed": self.skipped_untimed,
            "skipped_backwards": self.skipped_backwards,
            "withheld_gps": self.withheld_gps,
            "errors": faults,  # the older name of faults
            "faults": faults,
            "faults_by_step": dict(sorted(self.faults.items())),
            "reinits": self.reinits,
            "poses": self.poses,
            "integrity": dict(sorted(self.integrity.items())),
        }


class FilterStage:
    """Records in, poses out: the navigator behind the time rules, the cadence and a guard."""

    def __init__(
        self,
        factory: NavigatorFactory,
        *,
        pose_period_ns: int = 0,
        gps_interval_s: float | None = None,
        navigator: Navigator | None = None,
        keep_retired: bool = False,
    ) -> None:
        """``navigator``: the first navigator (default: one from ``factory``).
        ``keep_retired``: keep the navigators a fault replaced in ``retired`` (the
        smoother smooths each one's stretch of the drive)."""
        self.factory = factory
        self.navigator = navigator if navigator is not None else factory()
        self.counters = StageCounters()
        self.pose_period_ns = pose_period_ns
        self.gps_interval_ns = None if gps_interval_s is None else round(gps_interval_s * 1e9)
        self.keep_retired = keep_retired
        self.retired: list[Navigator] = []
        self.last_fault: str | None = None
        self._retired_counts: Counter[str] = Counter()
        self._retired_resets: Counter[str] = Counter()
        self._time_ns: int | None = None  # of the last IMU sample predicted
        self._next_pose_ns: int | None = None
        self._next_gps_ns: int | None = None
        self._in_burst = False  # faults since the last good pose: logged already
        self._last_pose: Pose | None = None
        self._invalid_due = False  # a fault since the last pose: say so with the next sample
        self._reset_until_ns: int | None = None  # "reset" on poses before (None: unset yet)
        self._fresh = False  # the navigator is a re-initialised one that gave no pose yet

    # -- records in ------------------------------------------------------------

    def take(self, record: object) -> Pose | None:
        """Any record: IMU samples predict, fixes and compass readings update, the rest
        (truth, time marks, ...) is ignored.  The pose, when one is due."""
        if isinstance(record, ImuSample):
            return self.imu(record)
        if isinstance(record, GpsFix | CompassReading):
            self.measurement(record)
        return None

    def run(self, records: Iterable[object]) -> list[Pose]:
        """Every record in order (see :meth:`take`); the poses."""
        poses = []
        for record in records:
            pose = self.take(record)
            if pose is not None:
                poses.append(pose)
        return poses

    def imu(self, sample: ImuSample) -> Pose | None:
        """Predict with one IMU sample; the pose when one is due on the cadence."""
        stamp = sample.stamp
        time_ns = stamp.time_ns
        if time_ns is None or stamp.quality < TimeQuality.NMEA_ONLY:
            self.counters.skipped_untimed += 1
            return None
        last = self._time_ns
        if last is not None and time_ns <= last:
            self.counters.skipped_backwards += 1
            return None
        try:
            self.navigator.predict(sample)
        except Exception as exc:  # a filter bug must not stop recording: count it, go on
            self._fault("predict", exc)
            return self._invalid(time_ns)
        self._time_ns = time_ns
        self.counters.predicts += 1
        next_pose_ns = self._next_pose_ns
        pose = None
        if next_pose_ns is None or time_ns >= next_pose_ns or not self.pose_period_ns:
            pose = self._pose(time_ns)
        if pose is None and self._invalid_due:
            return self._invalid(time_ns)
        return pose

    def measurement(self, record: GpsFix | CompassReading) -> None:
        """Update with a GPS fix or a compass reading."""
        stamp = record.stamp
        time_ns = stamp.time_ns
        if time_ns is None or stamp.quality < TimeQuality.NMEA_ONLY:
            self.counters.skipped_untimed += 1
            return
        if (
            self.gps_interval_ns is not None
            and isinstance(record, GpsFix)
            and self._withheld(time_ns)
        ):
            self.counters.withheld_gps += 1
            return
        kind = type(record).__name__
        try:
            used = self.navigator.update(record)
        except Exception as exc:
            self._fault("update", exc)
            return
        if used:
            self.counters.updates[kind] += 1
        else:
            self.counters.rejected_updates[kind] += 1

    # -- what it says ------------------------------------------------------------

    def navigator_count(self, name: str) -> int:
        """A navigator counter (``NAVIGATOR_COUNTS``) summed over this and the retired ones."""
        return self._retired_counts[name] + int(getattr(self.navigator, name, 0))

    def resets(self) -> dict[str, int]:
        """The navigators' state resets by kind, over this and the retired ones."""
        return dict(sorted((self._retired_resets + self.navigator.resets).items()))

    def status(self) -> dict[str, object]:
        """The stage's counters, as the pipeline's status ``filter`` table shows them."""
        navigator = self.navigator
        degrees = navigator.declination_deg
        return {
            "running": True,
            "phase": navigator.phase.value,
            **self.counters.as_dict(),
            "last_fault": self.last_fault,
            "resets": self.resets(),
            "last_reset": navigator.last_reset,
            **{name: self.navigator_count(name) for name in NAVIGATOR_COUNTS},
            "declination_deg": None if degrees is None else round(degrees, 3),
            "declination_error": navigator.declination_error,
        }

    # -- internals -----------------------------------------------------------------

    def _withheld(self, time_ns: int) -> bool:
        """Table 4: after this fix, none until ``gps_interval_s`` later (once running)."""
        if self.navigator.phase is not Phase.RUNNING:
            return False
        next_gps_ns = self._next_gps_ns
        if next_gps_ns is not None and time_ns < next_gps_ns:
            return True
        assert self.gps_interval_ns is not None
        self._next_gps_ns = time_ns + self.gps_interval_ns - GPS_INTERVAL_SLACK_NS
        return False

    def _pose(self, time_ns: int) -> Pose | None:
        try:
            pose = self.navigator.pose()
        except Exception as exc:
            self._fault("pose", exc)
            return None
        if pose is None:
            return None
        if not _finite(pose):
            self._fault("non_finite", None)
            return None
        period = self.pose_period_ns
        if period:
            self._next_pose_ns = (time_ns // period + 1) * period
        self._in_burst = self._invalid_due = False
        if self._fresh:  # the first pose of a re-initialised navigator
            self._fresh = False
            hold_s = self.navigator.config.reset_hold_s
            self._reset_until_ns = pose.time_ns + round(hold_s * 1e9)
        until = self._reset_until_ns
        if until is not None and pose.time_ns < until and pose.integrity is not Integrity.INVALID:
            pose = dataclasses.replace(pose, integrity=Integrity.RESET)
        return self._deliver(pose)

    def _invalid(self, time_ns: int) -> Pose | None:
        """The last good pose again at ``time_ns``, marked invalid (once per fault burst)."""
        self._invalid_due = False
        last = self._last_pose
        if last is None:
            return None
        age = last.gps_age_s
        ahead_s = max(0, time_ns - last.time_ns) * 1e-9
        return self._deliver(
            dataclasses.replace(
                last,
                time_ns=max(time_ns, last.time_ns),
                gps_age_s=None if age is None else age + ahead_s,
                integrity=Integrity.INVALID,
            )
        )

    def _deliver(self, pose: Pose) -> Pose:
        c = self.counters
        c.poses += 1
        c.integrity[pose.integrity.value] += 1
        self._last_pose = pose
        return pose

    def _fault(self, step: str, exc: Exception | None) -> None:
        """Count, log once per burst, and start again from a fresh navigator."""
        c = self.counters
        c.faults[step] += 1
        what = "a non-finite pose" if exc is None else f"{type(exc).__name__}: {exc}"
        self.last_fault = f"{step}: {what}"
        if not self._in_burst:
            self._in_burst = True
            log.warning(
                "filter fault in %s (%s): navigator re-initialised (faults so far: %d; "
                "further faults before the next good pose are counted, not logged)",
                step, what, sum(c.faults.values()),
            )  # fmt: skip
        old = self.navigator
        try:
            fresh = self.factory()
        except Exception as error:  # keep the old one; the next fault tries again
            self.last_fault += f"; re-initialisation failed: {type(error).__name__}: {error}"
            return
        for name in NAVIGATOR_COUNTS:
            self._retired_counts[name] += int(getattr(old, name, 0))
        self._retired_resets += old.resets
        if self.keep_retired:
            self.retired.append(old)
        self.navigator = fresh
        c.reinits += 1
        self._next_gps_ns = None
        self._fresh = True
        self._reset_until_ns = None
        if self._last_pose is not None and self._last_pose.integrity is not Integrity.INVALID:
            self._invalid_due = True


def _finite(pose: Pose) -> bool:
    """Every number of the pose finite (a sum of finite floats is finite unless huge)."""
    return math.isfinite(
        pose.lat_rad + pose.lon_rad + pose.north_m + pose.east_m + pose.vel_n + pose.vel_e
        + pose.heading_rad + pose.sigma_north_m + pose.sigma_east_m + pose.sigma_vel_n
        + pose.sigma_vel_e + pose.sigma_heading_rad
    )  # fmt: skip


def run(
    records: Iterable[object],
    config: FilterConfig,
    sensor_model: SensorModel,
    gps_interval_s: float | None = None,
    navigator: Navigator | None = None,
) -> list[Pose]:
    """A stage of ``config`` and ``sensor_model`` over ``records``: a pose after every IMU
    sample once the filter runs (``navigator``: the first navigator, to look into after)."""
    stage = FilterStage(
        navigators(config, sensor_model), gps_interval_s=gps_interval_s, navigator=navigator
    )
    return stage.run(records)


def merge(*streams: Iterable[object]) -> list[object]:
    """Records of several time-sorted streams in measurement-time order (stable)."""

    def key(record: object) -> int:
        stamp = getattr(record, "stamp", None)
        t = getattr(stamp, "time_ns", None) if stamp is not None else getattr(record, "time_ns", 0)
        return int(t or 0)

    out = [r for s in streams for r in s]
    out.sort(key=key)
    return out
