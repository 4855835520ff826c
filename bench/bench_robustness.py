"""Robustness: the filter on hundreds of seeded hard simulated drives (issue 15).

``python -m bench robustness [--drives 200] [--models paper-gm,paper-ar,full]
[--interval 1] [--duration 100] [--workers N] [--quick] [--no-write]``

Drive k is the hard scenario ``HARD_SCENARIOS[k % 14]`` (idle, stop-and-go, near-stop,
reversing, u-turn, gps-rate, outages, multipath, imu-gaps, time-offset, mounting,
moving-start, misaligned, city; see docs/simulator.md) with seed k, planned at
``--duration`` s (drives of 1.7-4 min).  Each is simulated in memory
(the same :func:`replay.sim.scenarios.simulate` as ``memsnav simulate``, without the
bytes on the wire) and run through the filter for every model set, GPS position updates
thinned to one per ``--interval`` seconds.  Per model set the table counts:

* exceptions out of the filter (target 0);
* drives with a non-finite pose (0);
* divergences: drives whose horizontal error stays above max(50 m, 10 sigma_h) for more
  than 10 s (0);
* resets by kind (the navigator's ``resets`` counter, once the filter has one);
* coverage: the share of poses whose horizontal error is within 3 sigma_h (>= 95 %),
  where sigma_h = sqrt(sigma_north^2 + sigma_east^2).

The filter is driven through :func:`filter_poses`, the one adapter to change when the
filter stage lands.  The table goes to BENCHMARKS.md (section ``robustness``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import traceback
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import cast

import numpy as np

from bench.report import write_section
from daemon.pipeline import load_sensor_model
from fusion import stage
from fusion.config import FilterConfig, ModelSet, from_filter_table
from fusion.pose import Pose
from fusion.sensor_model import SensorModel
from fusion.stage import FilterStage, navigators
from replay.batch import Batch, Where
from replay.sim.config import filter_table
from replay.sim.scenarios import HARD_SCENARIOS, setup, simulate
from replay.sim.sensors import SimulatedDrive, geodetic_to_local

MODELS = ("paper-gm", "paper-ar", "full")
DIVERGED_M = 50.0  # the divergence rule: error above max(50 m, 10 sigma) for more than 10 s
DIVERGED_SIGMAS = 10.0
DIVERGED_S = 10.0
COVERAGE_SIGMAS = 3.0
COVERAGE_TARGET = 0.95
LISTED_PER_MODEL = 12
BENCH_DRIVE_S = 100.0  # planned length: the drives come out 1.7-4 min (median 2.4 min)


@dataclass(frozen=True, slots=True)
class DriveCase:
    scenario: str
    seed: int
    models: tuple[str, ...]
    interval_s: float | None
    duration_s: float | None = None


@dataclass(frozen=True, slots=True)
class Verdict:
    """One model set on one drive."""

    scenario: str
    seed: int
    model: str
    poses: int = 0
    exception: str | None = None
    nonfinite: int = 0  # poses with a non-finite value
    diverged_s: float = 0.0  # longest stretch breaking the divergence rule
    covered: int = 0  # poses within 3 sigma
    max_error_m: float = 0.0
    resets: dict[str, int] = field(default_factory=dict)
    integrity: dict[str, int] = field(default_factory=dict)  # poses per integrity state
    seconds: float = 0.0

    @property
    def diverged(self) -> bool:
        return self.diverged_s > DIVERGED_S


def filter_poses(
    records: Iterable[object], config: FilterConfig, model: SensorModel, interval_s: float | None
) -> tuple[list[Pose], FilterStage]:
    """The filter over one drive through the filter stage, as replay/evaluate.py runs it."""
    filter_stage = FilterStage(navigators(config, model), gps_interval_s=interval_s)
    return filter_stage.run(records), filter_stage


def integrity_of(poses: Sequence[Pose]) -> dict[str, int]:
    """Poses per integrity state, where poses carry one (none on main yet)."""
    states = Counter(str(getattr(p, "integrity", "")) for p in poses)
    states.pop("", None)
    return dict(states)


def measurements(drive: SimulatedDrive, compass: bool) -> list[object]:
    """The records the filter takes, in measurement-time order."""
    return stage.merge(drive.imu, drive.gps, drive.compass if compass else [])


def check_drive(case: DriveCase) -> list[Verdict]:
    """Simulate one drive and judge every model set on it."""
    sim = setup(case.scenario, case.seed, duration_s=case.duration_s)
    model = load_sensor_model(sim.sensor_model)
    drive = simulate(sim, model, case.seed)
    records = measurements(drive, sim.compass)
    base = from_filter_table(filter_table(drive))
    return [
        judge(drive, records, replace(base, model_set=cast(ModelSet, m)), model, case)
        for m in case.models
    ]


def judge(
    drive: SimulatedDrive,
    records: Sequence[object],
    config: FilterConfig,
    model: SensorModel,
    case: DriveCase,
) -> Verdict:
    start = time.perf_counter()
    verdict = Verdict(case.scenario, case.seed, config.model_set)
    try:
        poses, filter_stage = filter_poses(records, config, model, case.interval_s)
    except Exception as exc:  # counted: the bench's first column
        where = traceback.extract_tb(exc.__traceback__)[-1]
        what = f"{type(exc).__name__}: {exc} ({where.filename.rsplit('/', 1)[-1]}:{where.lineno})"
        return replace(verdict, exception=what, seconds=time.perf_counter() - start)
    faults = sum(filter_stage.counters.faults.values())
    if faults:  # the stage's guard caught them: still the bench's first column
        verdict = replace(verdict, exception=f"{faults} fault(s), {filter_stage.last_fault}")
    return replace(
        score(drive, poses, verdict),
        resets=filter_stage.resets(),
        integrity=integrity_of(poses),
        seconds=time.perf_counter() - start,
    )


def score(drive: SimulatedDrive, poses: Sequence[Pose], verdict: Verdict) -> Verdict:
    """Non-finite poses, the longest divergence, coverage and the largest error."""
    if not poses:
        return verdict
    values = np.array(
        [
            (p.lat_rad, p.lon_rad, p.vel_n, p.vel_e, p.heading_rad, p.sigma_north_m, p.sigma_east_m)
            for p in poses
        ]
    )
    finite = np.all(np.isfinite(values), axis=1)
    t = np.array([p.time_ns for p in poses], dtype=np.int64)
    lat0, lon0 = drive.origin_lat_rad, drive.origin_lon_rad
    truth_t = np.array([s.time_ns for s in drive.truth], dtype=np.int64)
    truth_ne = np.array([geodetic_to_local(s.lat_rad, s.lon_rad, lat0, lon0) for s in drive.truth])
    with np.errstate(invalid="ignore", over="ignore"):
        est = np.array([geodetic_to_local(a, b, lat0, lon0) for a, b in values[:, :2]])
        dn = est[:, 0] - np.interp(t, truth_t, truth_ne[:, 0])
        de = est[:, 1] - np.interp(t, truth_t, truth_ne[:, 1])
        error = np.hypot(dn, de)
        sigma = np.hypot(values[:, 5], values[:, 6])
        bad = ~finite | (error > np.maximum(DIVERGED_M, DIVERGED_SIGMAS * sigma))
        covered = finite & (error <= COVERAGE_SIGMAS * sigma)
    return replace(
        verdict,
        poses=len(poses),
        nonfinite=int(np.count_nonzero(~finite)),
        diverged_s=longest_run_s(t, bad),
        covered=int(np.count_nonzero(covered)),
        max_error_m=float(np.max(np.where(finite, error, np.inf))),
    )


def longest_run_s(t_ns: np.ndarray, bad: np.ndarray) -> float:
    """The longest time span over which ``bad`` holds at every pose."""
    longest, began = 0.0, None
    for i in range(len(bad)):
        if bad[i]:
            if began is None:
                began = int(t_ns[i])
            longest = max(longest, (int(t_ns[i]) - began) / 1e9)
        else:
            began = None
    return longest


# --- the table ------------------------------------------------------------------


@dataclass(slots=True)
class ModelSummary:
    model: str
    drives: int = 0
    exceptions: int = 0
    nonfinite: int = 0
    divergences: int = 0
    far_off: int = 0  # drives at some pose more than DIVERGED_M off (for however short)
    poses: int = 0
    covered: int = 0
    resets: Counter[str] = field(default_factory=Counter)
    integrity: Counter[str] = field(default_factory=Counter)
    worst: list[Verdict] = field(default_factory=list)

    @property
    def coverage(self) -> float:
        return self.covered / self.poses if self.poses else 0.0

    @property
    def passed(self) -> bool:
        return (
            self.exceptions == 0
            and self.nonfinite == 0
            and self.divergences == 0
            and self.coverage >= COVERAGE_TARGET
        )


def summarise(verdicts: Iterable[Verdict], models: Sequence[str]) -> list[ModelSummary]:
    by_model = {m: ModelSummary(m) for m in models}
    for v in verdicts:
        s = by_model[v.model]
        s.drives += 1
        s.exceptions += v.exception is not None
        s.nonfinite += v.nonfinite > 0
        s.divergences += v.diverged
        s.far_off += v.max_error_m > DIVERGED_M
        s.poses += v.poses
        s.covered += v.covered
        s.resets.update(v.resets)
        s.integrity.update(v.integrity)
        if v.exception is not None or v.nonfinite or v.diverged or v.max_error_m > DIVERGED_M:
            s.worst.append(v)
    return list(by_model.values())


def markdown(
    summaries: Sequence[ModelSummary],
    interval_s: float | None,
    seconds: float,
    duration_s: float | None = None,
) -> str:
    rows = [
        "| model set | drives | exceptions | non-finite | divergences | off > 50 m at times "
        "| resets by kind | coverage (3 sigma) | verdict |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        resets = ", ".join(f"{k} {n}" for k, n in sorted(s.resets.items())) or "none counted"
        rows.append(
            f"| {s.model} | {s.drives} | {s.exceptions} | {s.nonfinite} | {s.divergences} "
            f"| {s.far_off} | {resets} | {100 * s.coverage:.1f} % "
            f"| {'PASS' if s.passed else 'FAIL'} |"
        )
    states = Counter[str]()
    for s in summaries:
        states.update({f"{s.model} {k}": n for k, n in s.integrity.items()})
    gps = "every fix" if interval_s is None else f"one fix per {interval_s:g} s"
    lines = [
        "## Robustness: hard simulated drives (`python -m bench robustness`)",
        "",
        f"Seeded drives (drive k: scenario k mod {len(HARD_SCENARIOS)}, seed k; planned "
        f"length {duration_s or 180:g} s) cycling through the hard scenarios "
        f"({', '.join(HARD_SCENARIOS)}; docs/simulator.md), simulated in memory (no bytes on "
        f"the wire), GPS position updates {gps}. Targets: 0 exceptions, 0 drives "
        f"with a non-finite pose, 0 divergences (horizontal error above max({DIVERGED_M:g} m, "
        f"{DIVERGED_SIGMAS:g} sigma) for more than {DIVERGED_S:g} s), coverage >= "
        f"{100 * COVERAGE_TARGET:g} % (poses whose horizontal error is within 3 sigma_h). "
        f'"Off > {DIVERGED_M:g} m at times" (no target) counts drives that were that far '
        "off at some pose, however briefly: a runaway the GPS pulls back within 10 s escapes "
        "the divergence rule.",
        "",
        *rows,
        "",
        f"Wall time {seconds:.0f} s; the code at {commit()}.",
    ]
    if states:
        lines += ["", "Poses per integrity state: " + ", ".join(
            f"{k} {n}" for k, n in sorted(states.items()))]  # fmt: skip
    if any(s.worst for s in summaries):
        lines += ["", "Failing or far-off drives (scenario/seed, model: what; the worst first):"]
    for s in summaries:
        if not s.worst:
            continue
        lines.append("")
        worst = sorted(s.worst, key=_badness, reverse=True)
        for v in worst[:LISTED_PER_MODEL]:
            what = v.exception or (
                f"{v.nonfinite} non-finite poses" if v.nonfinite else
                f"over the rule for {v.diverged_s:.0f} s, max error {v.max_error_m:.3g} m"
            )  # fmt: skip
            lines.append(f"- `{v.scenario}` seed {v.seed}, {v.model}: {what}")
        if len(worst) > LISTED_PER_MODEL:
            lines.append(f"- {s.model}: {len(worst) - LISTED_PER_MODEL} more")
    return "\n".join(lines)


def commit() -> str:
    """The checked-out commit (what the table measured), or "unknown"."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
            cwd=Path(__file__).resolve().parent,
        )  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def _badness(v: Verdict) -> tuple[bool, bool, bool, float]:
    return (v.exception is not None, v.nonfinite > 0, v.diverged, v.max_error_m)


def cases(
    drives: int, models: Sequence[str], interval_s: float | None, duration_s: float | None = None
) -> list[DriveCase]:
    """Drive k: scenario k mod 14, seed k."""
    return [
        DriveCase(HARD_SCENARIOS[k % len(HARD_SCENARIOS)], k, tuple(models), interval_s, duration_s)
        for k in range(drives)
    ]


def run_cases(drive_cases: Sequence[DriveCase], workers: int) -> list[Verdict]:
    verdicts: list[Verdict] = []
    if workers <= 1 or len(drive_cases) == 1:
        for case in drive_cases:
            verdicts += check_drive(case)
        return verdicts
    with Batch(Where(workers=workers), len(drive_cases)) as batch:  # a local Dask cluster
        handles = [batch.submit(check_drive, case) for case in drive_cases]
        for done, (_, result) in enumerate(batch.completed(handles), 1):
            verdicts += result
            if done % 10 == 0:
                print(f"[robustness] {done}/{len(drive_cases)} drives", file=sys.stderr)
    return verdicts


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench robustness", description=__doc__)
    parser.add_argument("--drives", type=int, default=200, help="drives per model set")
    parser.add_argument("--models", default=",".join(MODELS))
    parser.add_argument("--interval", type=float, default=1.0, help="GPS update interval, s")
    parser.add_argument(
        "--duration", type=float, default=BENCH_DRIVE_S, help="planned length, s (%(default)s)"
    )
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--quick", action="store_true", help="one short drive per scenario, no BENCHMARKS.md"
    )
    parser.add_argument("--no-write", action="store_true", help="do not write BENCHMARKS.md")
    args = parser.parse_args(argv)
    models = [m for m in args.models.split(",") if m]
    drives, duration = (len(HARD_SCENARIOS), 60.0) if args.quick else (args.drives, args.duration)
    started = time.perf_counter()
    verdicts = run_cases(cases(drives, models, args.interval, duration), args.workers)
    summaries = summarise(verdicts, models)
    text = markdown(summaries, args.interval, time.perf_counter() - started, duration)
    print(text)
    if not (args.quick or args.no_write):
        write_section("robustness", text)
    return 0 if all(s.passed for s in summaries) else 1
