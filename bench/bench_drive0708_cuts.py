"""drive0708-part1 cut every way: no exception, no non-finite pose, no divergence.

``python -m bench drive0708_cuts [--quick]`` writes the ``drive0708-cuts`` section of
BENCHMARKS.md.

A cut starts the drive at a given second (a start while driving after the first tens of
seconds), optionally thins the 4 Hz RTK fixes to 1 Hz at one of their four phases within
the second, and withholds fixes to one every ``interval`` seconds (the Table-4 experiment),
for every model set.  Divergence (the issue's rule): the horizontal error above max(50 m,
10 x the pose's stated horizontal sigma) for more than 10 s.  The part split: the first
150 s are the tune part (thresholds were checked there), cuts starting at 150 s or later
see only the report part.
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from bench import bench_drive0708 as drive
from bench.report import write_section
from drivers.records import GpsFix, ImuSample, TruthState
from fusion import models, stage
from fusion.config import FilterConfig
from fusion.pose import Pose
from fusion.stage import FilterStage, navigators
from replay.metrics import Track, pose_track, position_errors, truth_track

MODEL_SETS = ("paper-rc", "paper-gm", "paper-ar", "full")
INTERVALS = (1, 2, 3, 4, 5, 10, 20, 30, 60)
PHASES: tuple[int | None, ...] = (None, 0, 1, 2, 3)  # None: every fix (4 Hz)
STARTS = (0, 20, 45, 70, 95, 120, 150, 175, 200, 230)
DIVERGED_M, DIVERGED_SIGMAS, DIVERGED_S = 50.0, 10.0, 10.0


@dataclass(frozen=True)
class Cut:
    model_set: str
    start_s: float
    phase: int | None
    interval_s: float


@dataclass
class Outcome:
    cut: Cut
    error: str | None = None
    poses: int = 0
    non_finite: int = 0
    diverged_s: float = 0.0  # longest run beyond the divergence threshold
    rms_h_m: float = math.nan
    max_h_m: float = math.nan
    resets: Counter[str] = field(default_factory=Counter)

    @property
    def failed(self) -> bool:
        return self.error is not None or self.non_finite > 0 or self.diverged_s > DIVERGED_S


class Drive:
    """drive0708-part1 loaded once, with its timing constants and sensor model."""

    def __init__(self) -> None:
        self.imu, self.fixes, truth = drive.load()
        self.offset, self.latency = drive.calibrate_timing(self.imu, self.fixes)
        self.truth: Track = truth_track(truth)
        self.truth_states: list[TruthState] = truth
        self.sensor_model = models.load_default("icm45686-drive0708")
        self.t0 = self.imu[0].stamp.time_ns or 0

    def config(self, model_set: str) -> FilterConfig:
        return FilterConfig(
            model_set=model_set,  # type: ignore[arg-type]
            mounting_rpy_deg=drive.MOUNTING,
            init_static_s=drive.STATIC_S,
            imu_time_offset_s=self.offset,
            gps_velocity_latency_s=self.latency,
            heading_init="gps-course",
        )

    def records(self, cut: Cut) -> list[object]:
        start = self.t0 + round(cut.start_s * 1e9)
        imu: list[ImuSample] = [s for s in self.imu if (s.stamp.time_ns or 0) >= start]
        fixes: list[GpsFix] = [f for f in self.fixes if (f.stamp.time_ns or 0) >= start]
        if cut.phase is not None:
            quarter = cut.phase
            fixes = [f for f in fixes if (f.stamp.time_ns or 0) % 10**9 // 250_000_000 == quarter]
        return stage.merge(imu, fixes)


def _finite(pose: Pose) -> bool:
    values = (pose.north_m, pose.east_m, pose.vel_n, pose.vel_e, pose.heading_rad,
              pose.sigma_north_m, pose.sigma_east_m, pose.sigma_vel_n, pose.sigma_vel_e,
              pose.sigma_heading_rad, pose.lat_rad, pose.lon_rad)  # fmt: skip
    return all(math.isfinite(v) for v in values)


def _longest_divergence(poses: list[Pose], truth: Track) -> tuple[float, float, float]:
    """(longest run beyond the divergence threshold in s, RMS and max horizontal error)."""
    errors = position_errors(pose_track(poses), truth)
    if len(errors.time_s) == 0:
        return 0.0, math.nan, math.nan
    t0 = int(truth.time_ns[0])
    pose_t = np.array([(p.time_ns - t0) / 1e9 for p in poses])
    sigma = np.array([math.hypot(p.sigma_north_m, p.sigma_east_m) for p in poses])
    stated = np.interp(errors.time_s, pose_t, sigma)
    h = np.hypot(errors.north_m, errors.east_m)
    beyond = h > np.maximum(DIVERGED_M, DIVERGED_SIGMAS * stated)
    longest, since = 0.0, None
    for t, bad in zip(errors.time_s.tolist(), beyond.tolist(), strict=True):
        since = (t if since is None else since) if bad else None
        if since is not None:
            longest = max(longest, t - since)
    return longest, float(np.sqrt(np.mean(h * h))), float(h.max())


def run_cut(data: Drive, cut: Cut) -> Outcome:
    config = data.config(cut.model_set)
    filter_stage = FilterStage(navigators(config, data.sensor_model), gps_interval_s=cut.interval_s)
    out = Outcome(cut)
    poses = filter_stage.run(data.records(cut))
    faults = sum(filter_stage.counters.faults.values())
    if faults:  # the thing measured: a fault (the stage's guard caught it) is a failure
        out.error = f"{faults} fault(s), {filter_stage.last_fault}"
        return out
    out.poses = len(poses)
    out.non_finite = sum(not _finite(p) for p in poses)
    out.resets = Counter(filter_stage.resets())
    if poses and out.non_finite == 0:
        out.diverged_s, out.rms_h_m, out.max_h_m = _longest_divergence(poses, data.truth)
    return out


def cuts(quick: bool, starts: tuple[float, ...] = STARTS) -> list[Cut]:
    if not quick:
        return [Cut(*c) for c in itertools.product(MODEL_SETS, starts, PHASES, INTERVALS)]
    # a sample: every model set, interval and phase, starts spread over both parts
    out = []
    for i, (model_set, interval) in enumerate(itertools.product(MODEL_SETS, INTERVALS)):
        out.append(Cut(model_set, STARTS[i % len(STARTS)], PHASES[i % len(PHASES)], interval))
    return out


def sweep(selected: list[Cut], data: Drive | None = None) -> list[Outcome]:
    data = data or Drive()
    return [run_cut(data, cut) for cut in selected]


def _table(outcomes: list[Outcome]) -> list[str]:
    lines = [
        "| model set | cuts | exceptions | non-finite poses | divergences | worst max error (m) "
        "| resets (by kind) |",
        "|---|---|---|---|---|---|---|",
    ]
    for model_set in MODEL_SETS:
        mine = [o for o in outcomes if o.cut.model_set == model_set]
        if not mine:
            continue
        resets: Counter[str] = Counter()
        for o in mine:
            resets.update(o.resets)
        worst = max((o.max_h_m for o in mine if math.isfinite(o.max_h_m)), default=math.nan)
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(resets.items())) or "none"
        lines.append(
            f"| {model_set} | {len(mine)} | {sum(o.error is not None for o in mine)} "
            f"| {sum(o.non_finite for o in mine)} "
            f"| {sum(o.diverged_s > DIVERGED_S for o in mine)} | {worst:.1f} | {kinds} |"
        )
    return lines


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench drive0708_cuts")
    parser.add_argument("--quick", action="store_true", help="a sample of the cuts")
    parser.add_argument(
        "--starts", help="start seconds of the full grid, comma-separated (default: all)"
    )
    args = parser.parse_args(argv)
    starts = tuple(float(v) for v in args.starts.split(",")) if args.starts else STARTS
    selected = cuts(args.quick, starts)
    began = time.monotonic()
    outcomes = sweep(selected)
    took = time.monotonic() - began
    lines = [
        f"{len(selected)} cuts of drive0708-part1 ({'a sample' if args.quick else 'the grid'}: "
        f"model sets {', '.join(MODEL_SETS)}; starts at "
        f"{', '.join(f'{v:g}' for v in (STARTS if args.quick else starts))} s; "
        "GPS at 4 Hz or thinned to 1 Hz at each of its four phases; intervals "
        f"{', '.join(map(str, INTERVALS))} s) in {took:.0f} s.  Divergence: horizontal "
        f"error above max({DIVERGED_M:g} m, {DIVERGED_SIGMAS:g} sigma) for more than "
        f"{DIVERGED_S:g} s.  Starts at 150 s and later see only the report part.",
        "",
        *_table(outcomes),
    ]
    failed = [o for o in outcomes if o.failed]
    for o in failed[:20]:
        lines.append(f"- failed: {o.cut} {o.error or ''} diverged {o.diverged_s:.1f} s")
    write_section("drive0708-cuts", "\n".join(lines))
    print("\n".join(lines))
    return 1 if failed else 0
