"""The filter stage: time rules, pose cadence, GPS withholding and the error guard."""

from __future__ import annotations

import itertools
import logging
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import cast

import pytest

from drivers.records import (
    CompassReading,
    FixMode,
    GpsFix,
    ImuSample,
    ImuVariant,
    Stamp,
    TimeQuality,
)
from fusion import models, smoother, stage
from fusion.config import FilterConfig
from fusion.navigator import Navigator, Phase
from fusion.pose import Integrity, Pose
from fusion.stage import FilterStage, navigators
from replay.sim.sensors import SimulatedDrive, simulate_drive
from replay.sim.trajectory import paper_drive
from tests.support.faulty import FaultyNavigators

SM = models.load_default("rga300ca-paper")
T0 = 1_700_000_000 * 10**9
LOCKED = TimeQuality.PPS_LOCKED


def _pose(time_ns: int, north_m: float = 0.0) -> Pose:
    return Pose(
        time_ns, 0.7, -1.8, north_m, 0.0, 1.0, 0.0, 0.5, 1.0, 1.0, 0.1, 0.1, 0.01,
        "paper-ar", 0.5, LOCKED, 0.7, -1.8,
    )  # fmt: skip


@dataclass
class Scripted:
    """A navigator double that runs at once and fails where told (by call number)."""

    fail_predict: set[int] = field(default_factory=set)
    fail_update: set[int] = field(default_factory=set)
    fail_pose: set[int] = field(default_factory=set)
    nan_pose: set[int] = field(default_factory=set)
    phase: Phase = Phase.RUNNING
    time_ns: int = 0
    calls: list[tuple[str, int]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=lambda: {"predict": 0, "update": 0, "pose": 0})
    imu_gaps: int = 2
    ahead_of_imu: int = 0
    repeated_fixes: int = 0
    resets: Counter[str] = field(default_factory=lambda: Counter(position=1))
    last_reset: str | None = "position: a test"
    covariance_repairs: int = 0
    config: FilterConfig = field(default_factory=FilterConfig)
    declination_deg: float | None = 13.4
    declination_error: str | None = None

    def _call(self, step: str, failing: set[int]) -> int:
        self.counts[step] += 1
        if self.counts[step] in failing:
            raise RuntimeError(f"a bug in {step}")
        return self.counts[step]

    def predict(self, imu: ImuSample) -> None:
        self._call("predict", self.fail_predict)
        assert imu.stamp.time_ns is not None
        self.time_ns = imu.stamp.time_ns
        self.calls.append(("predict", self.time_ns))

    def update(self, record: GpsFix | CompassReading) -> bool:
        self._call("update", self.fail_update)
        assert record.stamp.time_ns is not None
        self.calls.append(("update", record.stamp.time_ns))
        return isinstance(record, GpsFix)

    def pose(self) -> Pose | None:
        n = self._call("pose", self.fail_pose)
        return _pose(self.time_ns, math.nan if n in self.nan_pose else 0.0)


class Doubles:
    """A factory of :class:`Scripted` navigators: the first as given, then sound ones."""

    def __init__(self, first: Scripted) -> None:
        self.made: list[Scripted] = []
        self.first: Scripted | None = first

    def __call__(self) -> Navigator:
        made, self.first = self.first or Scripted(), None
        self.made.append(made)
        return cast(Navigator, made)


def _imu(time_ns: int | None, quality: TimeQuality = LOCKED) -> ImuSample:
    return ImuSample(Stamp(0, time_ns, quality, 1000), ImuVariant.AA55, gyro_z=0.0)


def _fix(time_ns: int | None, quality: TimeQuality = LOCKED) -> GpsFix:
    return GpsFix(Stamp(0, time_ns, quality, 1000), "test", time_ns, FixMode.FIX_3D, 0.7, -1.8)


def test_only_timed_records_in_time_order_reach_the_navigator() -> None:
    doubles = Doubles(Scripted())
    st = FilterStage(doubles)
    records = [
        _imu(None), _imu(T0, TimeQuality.FREE_RUNNING), _fix(T0, TimeQuality.NONE),
        _imu(T0 + 10, TimeQuality.NMEA_ONLY), _imu(T0 + 10), _imu(T0 + 5), _imu(T0 + 20),
        _fix(T0 + 15), CompassReading(Stamp(0, None), 1.0, 0.0, 0.0), object(),
    ]  # fmt: skip
    poses = st.run(records)
    assert doubles.made[0].calls == [
        ("predict", T0 + 10),
        ("predict", T0 + 20),
        ("update", T0 + 15),
    ]
    c = st.counters
    assert (c.skipped_untimed, c.skipped_backwards, c.predicts, c.poses) == (4, 2, 2, 2)
    assert [p.time_ns for p in poses] == [T0 + 10, T0 + 20]
    assert st.status()["updates"] == {"GpsFix": 1}


@pytest.mark.parametrize("period_ms", [0, 10, 20])
def test_a_pose_after_the_sample_that_crosses_each_grid_line(period_ms: int) -> None:
    st = FilterStage(Doubles(Scripted()), pose_period_ns=period_ms * 1_000_000)
    times_ms = [0, 4, 9.999, 10, 10.5, 19, 20, 21, 35, 39, 41, 60]
    poses = st.run(_imu(T0 + round(t * 1e6)) for t in times_ms)
    got = [(p.time_ns - T0) / 1e6 for p in poses]
    expected = {
        0: times_ms,
        10: [0, 10, 20, 35, 41, 60],  # the first pose at once, then one per line crossed
        20: [0, 20, 41, 60],
    }[period_ms]
    assert got == pytest.approx(expected)


def test_gps_withheld_to_one_fix_per_interval_once_running() -> None:
    navigator = Scripted(phase=Phase.WAIT_HEADING)
    st = FilterStage(Doubles(navigator), gps_interval_s=5.0)
    for s in range(3):  # not yet running: every fix passes
        st.measurement(_fix(T0 + s * 10**9))
    navigator.phase = Phase.RUNNING
    # one a second, the one at 8 s 0.02 s early (within the slack): used at 3, 7.98, 13, 18
    for s in range(3, 21):
        st.measurement(_fix(T0 + s * 10**9 - (20_000_000 if s == 8 else 0)))
    used = [t for step, t in navigator.calls if step == "update"]
    assert [(t - T0) / 1e9 for t in used] == [0, 1, 2, 3, 7.98, 13, 18]
    assert st.counters.withheld_gps == 21 - len(used)


@pytest.mark.parametrize(
    ("script", "step"),
    [
        (Scripted(fail_predict={3}), "predict"),
        (Scripted(fail_update={2}), "update"),
        (Scripted(fail_pose={3}), "pose"),
        (Scripted(nan_pose={3}), "non_finite"),
    ],
)
def test_a_fault_in_any_step_is_counted_and_the_navigator_replaced(
    script: Scripted, step: str
) -> None:
    doubles = Doubles(script)
    st = FilterStage(doubles)
    poses = []
    for i in range(10):
        st.measurement(_fix(T0 + i * 10**8 + 5))
        pose = st.imu(_imu(T0 + (i + 1) * 10**8))
        if pose is not None:
            poses.append(pose)
    assert len(doubles.made) == 2 and st.navigator is doubles.made[1]
    status = st.status()
    assert status["faults"] == status["errors"] == 1 and status["reinits"] == 1
    assert status["faults_by_step"] == {step: 1}
    assert str(status["last_fault"]).startswith(step)
    assert status["imu_gaps"] == 4  # 2 of the retired navigator, 2 of the new one
    assert all(math.isfinite(p.north_m) for p in poses)
    assert status["resets"] == {"position": 2}  # 1 of the retired navigator, 1 of the new one
    # the stage goes on with the new navigator, its poses marked "reset"; where a pose went
    # missing (the fault was at an IMU sample) the last good one stands in, "invalid"
    assert [p.time_ns for p in poses] == [T0 + i * 10**8 for i in range(1, 11)]
    assert [p.integrity.value for p in poses] == (
        ["ok"] + ["reset"] * 9 if step == "update" else ["ok"] * 2 + ["invalid"] + ["reset"] * 7
    )
    if step != "update":
        assert poses[2].north_m == poses[1].north_m  # the last good pose, at the next time


def test_a_burst_of_faults_is_logged_once(caplog: pytest.LogCaptureFixture) -> None:
    failing = Scripted(fail_pose=set(range(1, 51)))
    st = FilterStage(lambda: cast(Navigator, failing))  # every navigator: the same broken one
    with caplog.at_level(logging.WARNING, logger="fusion.stage"):
        for i in range(60):
            st.imu(_imu(T0 + i))
        failing.fail_pose = {61}
        for i in range(60, 70):
            st.imu(_imu(T0 + i))
    assert st.counters.faults["pose"] == 51 and st.counters.poses == 20
    # no good pose before the first burst: nothing to repeat as "invalid"; one after
    assert st.counters.integrity == {"reset": 19, "invalid": 1}
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 2, [r.getMessage() for r in warnings]  # two bursts
    assert "math" not in warnings[0].getMessage() and "a bug in pose" in warnings[0].getMessage()


def test_a_factory_that_fails_keeps_the_old_navigator() -> None:
    made = [Scripted(fail_pose={2, 3})]

    def factory() -> Navigator:
        if made:
            return cast(Navigator, made.pop())
        raise OSError("no memory")

    st = FilterStage(factory)
    poses = st.run(_imu(T0 + i) for i in range(5))
    assert len(poses) == 3 and st.counters.faults["pose"] == 2 and st.counters.reinits == 0
    assert "re-initialisation failed: OSError" in str(st.last_fault)


# --- with the real navigator ------------------------------------------------------------


@pytest.fixture(scope="module")
def drive() -> SimulatedDrive:
    return simulate_drive(paper_drive(7, duration_s=60, static_start_s=20), SM, seed=7)


def _config(drive: SimulatedDrive) -> FilterConfig:
    return FilterConfig(
        model_set="paper-ar", declination_deg=math.degrees(drive.declination_rad),
        init_static_s=15.0,
    )  # fmt: skip


@pytest.mark.parametrize("fault", ["raise", "nan"])
def test_the_real_filter_starts_again_after_a_fault(drive: SimulatedDrive, fault: str) -> None:
    cfg = _config(drive)
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    sound = FilterStage(navigators(cfg, SM)).run(records)
    factory = FaultyNavigators(cfg, SM, (fault,), after=100)  # type: ignore[arg-type]
    st = FilterStage(factory)
    poses = st.run(records)
    assert factory.made == 2 and st.counters.reinits == 1
    assert st.counters.faults == {"pose" if fault == "raise" else "non_finite": 1}
    assert all(math.isfinite(p.north_m + p.lat_rad + p.sigma_vel_n) for p in poses)
    # the first navigator's poses as the sound run's, then the second one's, started again
    assert poses[:100] == sound[:100]
    invalid, fresh = poses[100], poses[101]
    assert invalid.integrity is Integrity.INVALID and invalid.north_m == poses[99].north_m
    assert invalid.time_ns > poses[99].time_ns and fresh.time_ns - invalid.time_ns > 10**9
    marked = [p for p in poses[101:] if p.time_ns < fresh.time_ns + round(cfg.reset_hold_s * 1e9)]
    assert {p.integrity for p in marked} == {Integrity.RESET} and len(marked) > 10
    assert poses[101 + len(marked)].integrity is not Integrity.RESET
    assert st.navigator.phase is Phase.RUNNING and poses[-1].time_ns == sound[-1].time_ns


def test_the_smoother_smooths_each_navigators_stretch(drive: SimulatedDrive) -> None:
    cfg = _config(drive)
    records = stage.merge(drive.imu, drive.gps, drive.compass)
    whole = smoother.run(records, cfg, SM)
    factory = FaultyNavigators(cfg, SM, ("raise",), after=1000, record=True)
    parts = smoother.run(records, cfg, SM, factory=factory)
    assert factory.made == 2
    times = [p.time_ns for p in parts]
    assert times == sorted(times) and len(set(times)) == len(times)
    # the first stretch is smoothed on its own: its end is its own filter's, not the whole's
    cut = next(i for i, (a, b) in enumerate(itertools.pairwise(times)) if b - a > 10**9)
    assert parts[cut].time_ns < whole[-1].time_ns and parts[-1].time_ns == whole[-1].time_ns
    assert all(math.isfinite(p.north_m + p.sigma_north_m) for p in parts)
