"""The paper's Table 4 experiment, on any set of recordings with a truth channel.

For every recording, every model set and every GPS update interval, the
filter runs over the whole drive with GPS updates withheld to one every
``interval`` seconds (it coasts on the IMU in between) and its track is
compared with the truth channel (the simulator's truth, or RTK for real
drives).  Errors are pooled over all recordings into north, east and
horizontal RMS per (model, interval): the layout of Park & Gao (2008)
Table 4.  Figures 14-19 analogs are drawn for the first recording.

The work fans out on dask.distributed (replay.batch: the cores of this machine by
default, or a cluster): first each recording is decoded once (raw device bytes
through the daemon's pipeline, or its decoded channels) and kept in a worker's
memory, then the (recording, model, interval) jobs run where their drive is.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TextIO, cast, get_args

import numpy as np

from daemon.pipeline import load_sensor_model
from fusion.config import FilterConfig, ModelSet
from fusion.pose import Pose
from fusion.sensor_model import SensorModel
from fusion.stage import FilterStage, navigators
from replay.batch import Batch, Progress, Where, local_input, local_output
from replay.drive import DriveData, load_drive
from replay.metrics import (
    ErrorSeries,
    RmsRow,
    Track,
    coverage_notes,
    format_table4,
    markdown_table4,
    pose_track,
    position_errors,
    rms_row,
)

DEFAULT_MODELS = ("paper-gm", "paper-ar", "full")
DEFAULT_INTERVALS = (1, 5, 10, 20, 30, 60)
PLOT_RATE_HZ = 10.0  # estimate tracks kept for plots are thinned to this rate


@dataclass(frozen=True, slots=True)
class Job:
    drive_index: int
    model: str
    interval_s: int
    keep_track: bool  # return the estimate track (for the plots)


@dataclass(frozen=True, slots=True)
class JobResult:
    drive_index: int
    model: str
    interval_s: int
    errors: ErrorSeries
    track: Track | None
    imu_samples: int
    seconds: float
    declination_error: str | None = None  # the navigator's: why it had no declination
    faults: int = 0  # the filter stage's: each re-initialised the navigator


@dataclass(slots=True)
class Evaluation:
    rows: list[RmsRow]
    drives: list[str]
    figures: list[Path] = field(default_factory=list)
    per_run: dict[tuple[str, int], list[float]] = field(default_factory=dict)  # horiz RMS
    seconds: float = 0.0
    filter_seconds: float = 0.0
    imu_samples: int = 0
    declination_errors: dict[str, str] = field(default_factory=dict)  # by drive name
    faults: dict[tuple[str, int], int] = field(default_factory=dict)  # (model, interval)

    def as_json(self) -> dict[str, object]:
        return {"results": [row.as_json() for row in self.rows], "notes": self.notes()}

    def notes(self) -> list[str]:
        """``note:`` lines for what the table alone would hide."""
        notes = coverage_notes(self.rows)
        for name, error in self.declination_errors.items():
            notes.append(f"note: {name}: no magnetic declination ({error}); the compass went "
                         "unused: set [filter] declination_deg")  # fmt: skip
        for (model, interval), faults in self.faults.items():
            notes.append(f"note: {model} at {interval} s: {faults} filter fault(s), each "
                         "re-initialised the navigator (docs/filter.md)")  # fmt: skip
        return notes


# --- the two phases, as batch jobs ---------------------------------------------


@dataclass(frozen=True, slots=True)
class LoadJob:
    path: str  # a path or an fsspec URL the workers can read
    config_path: str | None  # the same
    sensor_model: SensorModel | None  # None: the recording's own
    from_raw: bool


def _load_job(job: LoadJob) -> DriveData:
    with (
        local_input(job.path) as path,
        contextlib.ExitStack() as stack,
    ):
        config_path = None
        if job.config_path is not None:
            config_path = stack.enter_context(local_input(job.config_path))
        return load_drive(path, config_path, job.sensor_model, from_raw=job.from_raw)


def _run_job(job: Job, drive: DriveData) -> JobResult:
    config = replace(drive.filter_config, model_set=cast(ModelSet, job.model))
    start = time.perf_counter()
    stage = filter_stage(config, drive.sensor_model, job.interval_s)
    poses = stage.run(drive.records)
    seconds = time.perf_counter() - start
    estimate = pose_track(poses)
    errors = position_errors(estimate, drive.truth)
    track = thin(estimate, PLOT_RATE_HZ) if job.keep_track else None
    return JobResult(
        job.drive_index, job.model, job.interval_s, errors, track, drive.imu_samples, seconds,
        stage.navigator.declination_error, sum(stage.counters.faults.values()),
    )  # fmt: skip


def filter_stage(config: FilterConfig, sensor_model: SensorModel, interval_s: float) -> FilterStage:
    """The filter stage of one job: GPS fixes withheld to one every ``interval_s`` once the
    filter runs, a pose after every IMU sample."""
    return FilterStage(navigators(config, sensor_model), gps_interval_s=interval_s)


def run_filter(
    drive: DriveData, config: FilterConfig, sensor_model: SensorModel, interval_s: float
) -> list[Pose]:
    """The filter over one drive, as a job runs it (its poses)."""
    return filter_stage(config, sensor_model, interval_s).run(drive.records)


# --- helpers -------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class DriveSummary:
    """What the parent keeps of a drive: its name and the tracks for the plots."""

    name: str
    truth: Track
    gps: Track
    imu_samples: int
    mode: str

    @staticmethod
    def of(drive: DriveData) -> DriveSummary:
        return DriveSummary(drive.name, drive.truth, drive.gps, drive.imu_samples, drive.mode)


def thin(track: Track, rate_hz: float) -> Track:
    """Keep about ``rate_hz`` points per second (first point of each slot)."""
    if len(track) == 0:
        return track
    slot = ((track.time_ns - track.time_ns[0]) * rate_hz // 1_000_000_000).astype(np.int64)
    keep = np.concatenate(([True], slot[1:] != slot[:-1]))
    return Track(track.time_ns[keep], track.lat_rad[keep], track.lon_rad[keep])


# --- the experiment ------------------------------------------------------------


def evaluate(
    paths: Sequence[str | Path],
    *,
    config_path: Path | None = None,
    sensor_model: str | None = None,
    models: Sequence[str] = DEFAULT_MODELS,
    intervals: Sequence[int] = DEFAULT_INTERVALS,
    report_dir: str | Path | None = None,
    workers: int | None = None,
    progress: TextIO | None = sys.stderr,
    from_raw: bool = False,
    where: Where | None = None,
) -> Evaluation:
    """Run the experiment; write table, JSON and figures into ``report_dir`` if given.

    ``config_path``: a memsnav config whose devices/timebase decode the raw
    channels and whose ``[filter]`` table is used (default: each recording's
    own recorded config).  ``sensor_model``: a shipped model name or a
    sensor-model TOML (default: the config's ``[daemon] sensor_model``).  ``from_raw``: decode
    the raw device bytes again instead of using the recorded decoded channels.
    ``where``: the cluster the jobs run on (default: ``workers`` local processes, see
    replay.batch); ``paths`` and ``config_path`` may be fsspec URLs the workers read.
    """
    if not paths:
        raise ValueError("no recordings to evaluate")
    unknown = [m for m in models if m not in get_args(ModelSet)]
    if unknown or not models:
        raise ValueError(f"models {unknown}: known are {', '.join(get_args(ModelSet))}")
    if not intervals:
        raise ValueError("no update intervals")
    started = time.perf_counter()
    jobs_total = len(paths) * len(models) * len(intervals)
    model = load_sensor_model(sensor_model) if sensor_model else None
    config = None if config_path is None else str(config_path)
    with Batch(where or Where(workers=workers), jobs_total) as batch:
        # the drives stay in the workers' memory, each moved to where its jobs run
        drives = [batch.submit(_load_job, LoadJob(str(p), config, model, from_raw)) for p in paths]
        summaries: dict[int, DriveSummary] = {}
        with Progress("evaluate", "decoded", len(paths), progress) as loading:
            for index, summary in batch.completed(
                [batch.submit(DriveSummary.of, d) for d in drives]
            ):
                summaries[index] = summary
                loading.step(f"{summary.name}: {summary.imu_samples} IMU samples ({summary.mode})")
        for index, summary in summaries.items():
            if len(summary.truth) == 0:
                raise ValueError(f"{paths[index]}: no truth channel to evaluate against")
        jobs = [
            Job(i, model_set, interval, keep_track=(i == 0))
            for i in range(len(paths))
            for model_set in models
            for interval in intervals
        ]
        results: list[JobResult] = []
        with Progress("evaluate", "ran", len(jobs), progress) as running:
            handles = [batch.submit(_run_job, job, drives[job.drive_index]) for job in jobs]
            for _, result in batch.completed(handles):
                results.append(result)
                name = summaries[result.drive_index].name
                running.step(
                    f"{result.model} {result.interval_s} s {name} ({result.seconds:.1f} s)"
                )
    results.sort(
        key=lambda r: (r.drive_index, models.index(r.model), intervals.index(r.interval_s))
    )
    names = [summaries[i].name for i in range(len(paths))]
    evaluation = summarise(results, names, models, intervals)
    evaluation.seconds = time.perf_counter() - started
    if report_dir is not None:
        with local_output(report_dir) as local_dir:  # a URL: written here, then uploaded
            write_report(local_dir, evaluation, results, summaries[0])
    return evaluation


def summarise(
    results: Iterable[JobResult],
    drives: list[str],
    models: Sequence[str],
    intervals: Sequence[int],
) -> Evaluation:
    by_key: dict[tuple[str, int], list[JobResult]] = {}
    filter_seconds, samples = 0.0, 0
    declination_errors: dict[str, str] = {}
    faults: dict[tuple[str, int], int] = {}
    for r in results:
        if r.faults:
            faults[(r.model, r.interval_s)] = faults.get((r.model, r.interval_s), 0) + r.faults
        by_key.setdefault((r.model, r.interval_s), []).append(r)
        filter_seconds += r.seconds
        samples += r.imu_samples
        if r.declination_error:  # the same for every model and interval of a drive
            declination_errors[drives[r.drive_index]] = r.declination_error
    rows, per_run = [], {}
    for model in models:
        for interval in intervals:
            group = sorted(by_key.get((model, interval), []), key=lambda r: r.drive_index)
            rows.append(rms_row(model, interval, [r.errors for r in group]))
            per_run[(model, interval)] = [
                rms_row(model, interval, [r.errors]).rms_h_m for r in group
            ]
    return Evaluation(
        rows,
        drives,
        per_run=per_run,
        filter_seconds=filter_seconds,
        imu_samples=samples,
        declination_errors=declination_errors,
        faults=faults,
    )


def figure_names(interval_s: int) -> tuple[str, str]:
    """File names of the trajectory and error figures for one interval.

    The paper's own figures keep their numbers (14-15 trajectories for 1 and
    5 s, 16-19 errors for 1, 5, 10 and 20 s); the other intervals get the
    same figures without a number.
    """
    trajectory = {1: "fig14", 5: "fig15"}.get(interval_s, "fig")
    error = {1: "fig16", 5: "fig17", 10: "fig18", 20: "fig19"}.get(interval_s, "fig")
    return (f"{trajectory}_trajectory_{interval_s}s.png", f"{error}_errors_{interval_s}s.png")


def write_report(
    report_dir: Path, evaluation: Evaluation, results: Sequence[JobResult], first: DriveSummary
) -> None:
    from replay import plots  # noqa: PLC0415 (matplotlib: seconds the workers need not spend)

    report_dir.mkdir(parents=True, exist_ok=True)
    notes = "".join(f"{note}\n" for note in evaluation.notes())
    (report_dir / "table4.txt").write_text(format_table4(evaluation.rows) + "\n" + notes)
    (report_dir / "table4.md").write_text(markdown_table4(evaluation.rows) + "\n")
    (report_dir / "results.json").write_text(json.dumps(evaluation.as_json(), indent=2) + "\n")
    figures: list[Path] = []
    intervals = sorted({r.interval_s for r in results})
    n = len(evaluation.drives)
    title = first.name if n == 1 else f"{first.name} (1 of {n})"
    for interval in intervals:
        mine = [r for r in results if r.drive_index == 0 and r.interval_s == interval]
        traj_name, err_name = figure_names(interval)
        tracks = {r.model: r.track for r in mine if r.track is not None}
        plots.plot_trajectory(
            report_dir / traj_name, first.truth, first.gps, tracks, interval_s=interval, title=title
        )
        plots.plot_errors(report_dir / err_name, {r.model: r.errors for r in mine}, interval, title)
        figures += [report_dir / traj_name, report_dir / err_name]
    plots.plot_rms(report_dir / "rms_vs_interval.png", evaluation.rows)
    figures.append(report_dir / "rms_vs_interval.png")
    evaluation.figures = figures
