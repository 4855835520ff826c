"""The paper's experiment end to end, on sensor errors the filter does not know.

Park & Gao (2008) modelled the RGA300CA's accelerometer bias from ten static
records of about 8 h at 20 Hz (the first hours of warm-up cut, the trend removed),
fitted a 1st-order Gauss-Markov model and an AR model by Burg at the order where
the residual variance levels off (4), averaged the ten fits, and compared the two
in kinematic tests with GPS updates withheld (Table 4).  :func:`run_experiment`
does the same:

1. draws ``static_records`` static records from a truth preset
   (:mod:`replay.sim.truth`), quantised to the wire LSB;
2. fits each with ``memsnav model``'s chain (:func:`calibration.stochastic.model_series`:
   warm-up cut, detrend, Burg with the residual-variance order rule, GM from the
   autocorrelation, Allan), takes the order most records chose, and averages the
   ten fits at that order (:func:`calibration.stochastic.average_models`);
3. writes the two sensor-model files (``sensor-model-gm.toml``: kind
   gauss-markov; ``sensor-model-ar.toml``: kind ar; both carry both fits over the
   lab calibration of ``rga300ca-paper``, Tables 2-3);
4. simulates ``runs`` kinematic drives of the paper's lot with the same truth;
5. evaluates paper-gm, paper-ar and full with the fitted models
   (:func:`replay.evaluate.evaluate`, ``sensor-model-ar.toml``: paper-gm reads its
   GM parameters, paper-ar its AR ones, full its kind);
6. Table 4 with a 95 % confidence interval per cell over the runs (Student t on
   the per-run horizontal RMS) and the paired AR-minus-GM difference per interval.

The filter never sees the truth's parameters: only what the fits found.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from scipy import stats

from calibration.stochastic import SeriesModel, average_models, model_series
from fusion.models import load_default
from fusion.sensor_model import AxisModel, SensorModel, dumps
from replay.evaluate import evaluate
from replay.metrics import PAPER_TABLE4, RmsRow
from replay.sim.clock import HostClock
from replay.sim.devices import DEFAULT_PORTS, device_streams
from replay.sim.sensors import BodyMotion, ImuQuantisation, simulate_drive
from replay.sim.to_mcap import write_drive_mcap
from replay.sim.trajectory import scenario
from replay.sim.truth import AxisTruth, TruthPreset, preset

MODELLED_AXES = ("accel_x", "accel_y", "gyro_z")  # the paper's 2-D filter's sensors
PAPER_INTERVALS = (1, 5, 10, 20, 30, 60)
PAPER_MODELS = ("paper-gm", "paper-ar", "full")
Progress = Callable[[str], None]
Job = TypeVar("Job")
Out = TypeVar("Out")


@dataclass(frozen=True, slots=True)
class ExperimentConfig:
    runs: int = 10
    seed: int = 0
    truth: str = "composite"
    static_records: int = 10  # the paper's ten datasets
    static_hours: float = 8.0  # "about 8 hours"
    warmup_cut_h: float = 3.0  # "measurements after three hours were being used"
    static_rate_hz: float = 20.0
    max_order: int = 20
    # "levels off" as the experiment reads the paper's Figure 12: every further order
    # lowers the residual variance by less than 5 % (calibration.ar.order_by_plateau);
    # memsnav model's default, 0.2 %, picks orders near 20 on 5 h of 20 Hz data, where
    # white noise plus a Gauss-Markov term (an ARMA(1,1)) has no finite AR order
    plateau: float = 0.05
    ar_order: int | None = None  # None: the residual rule; else this order for every record
    drive_duration_s: float | None = None  # None: the paper drive's own length
    body_motion: bool = True  # the car's pitch, roll and the lot's slope
    intervals: tuple[int, ...] = PAPER_INTERVALS
    models: tuple[str, ...] = PAPER_MODELS
    workers: int | None = None

    def check(self) -> None:
        problems = [
            ("runs must be >= 1", self.runs >= 1),
            ("static_records must be >= 1", self.static_records >= 1),
            ("static_hours must be finite and > 0", 0 < self.static_hours < math.inf),
            (
                "warmup_cut_h must be >= 0 and shorter than static_hours",
                0 <= self.warmup_cut_h < self.static_hours,
            ),
            ("static_rate_hz must be finite and > 0", 0 < self.static_rate_hz < math.inf),
            ("max_order must be 1..50", 1 <= self.max_order <= 50),
            ("plateau must be between 0 and 1", 0 < self.plateau < 1),
            (
                "ar_order must be 1..max_order",
                self.ar_order is None or 1 <= self.ar_order <= self.max_order,
            ),
            (
                "drive_duration_s must be finite and > 0",
                self.drive_duration_s is None or 0 < self.drive_duration_s < math.inf,
            ),
            ("intervals must be >= 1 s", bool(self.intervals) and min(self.intervals) >= 1),
        ]
        for message, ok in problems:
            if not ok:
                raise ValueError(message)
        preset(self.truth)  # an unknown preset fails before any work


@dataclass(frozen=True, slots=True)
class FittedAxis:
    """The ten fits of one axis and their average, as the paper used it."""

    name: str
    unit: str
    orders: tuple[int, ...]  # the residual rule's order per record
    order: int  # the order most records chose (ties: the lower)
    ar_coefficients: tuple[float, ...]  # paper sign, averaged at ``order``
    ar_coefficients_std: tuple[float, ...]
    ar_noise_variance: float
    ar_rate_hz: float
    gm_sigma: float | None
    gm_beta_per_s: float | None
    noise_density: float  # Allan N, mean over records
    residual_variance: tuple[tuple[float, ...], ...]  # per record, index = order
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {
            "unit": self.unit,
            "orders_by_record": list(self.orders),
            "order": self.order,
            "ar_coefficients": list(self.ar_coefficients),
            "ar_coefficients_std": list(self.ar_coefficients_std),
            "ar_noise_variance": self.ar_noise_variance,
            "ar_rate_hz": self.ar_rate_hz,
            "gm_sigma": self.gm_sigma,
            "gm_beta_per_s": self.gm_beta_per_s,
            "gm_correlation_time_s": (1.0 / self.gm_beta_per_s if self.gm_beta_per_s else None),
            "noise_density": self.noise_density,
            "notes": list(self.notes),
        }


@dataclass(frozen=True, slots=True)
class Cell:
    model: str
    interval_s: int
    row: RmsRow
    per_run_m: tuple[float, ...]
    ci95_m: float | None  # half-width; None with one run

    def to_json(self) -> dict[str, Any]:
        paper = PAPER_TABLE4.get((self.model, self.interval_s))
        return {
            "model": self.model,
            "interval_s": self.interval_s,
            "rms_h_m": _finite(self.row.rms_h_m),
            "ci95_m": self.ci95_m,
            "rms_north_m": _finite(self.row.rms_north_m),
            "rms_east_m": _finite(self.row.rms_east_m),
            "runs": self.row.runs,
            "paper_rms_h_m": paper[2] if paper else None,
        }


@dataclass(frozen=True, slots=True)
class Difference:
    interval_s: int
    mean_m: float
    ci95_m: float | None
    per_run_m: tuple[float, ...]

    def to_json(self) -> dict[str, Any]:
        paper_ar = PAPER_TABLE4.get(("paper-ar", self.interval_s))
        paper_gm = PAPER_TABLE4.get(("paper-gm", self.interval_s))
        paper = paper_ar[2] - paper_gm[2] if paper_ar and paper_gm else None
        return {
            "interval_s": self.interval_s,
            "mean_m": self.mean_m,
            "ci95_m": self.ci95_m,
            "paper_m": paper,
        }


@dataclass
class ExperimentResult:
    config: ExperimentConfig
    truth: TruthPreset
    fitted: dict[str, FittedAxis]
    cells: list[Cell]
    ar_minus_gm: list[Difference]
    sensor_models: dict[str, str]  # file name -> TOML text
    seconds: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "results": [c.to_json() for c in self.cells],
            "ar_minus_gm": [d.to_json() for d in self.ar_minus_gm],
            "fitted": {name: f.to_json() for name, f in self.fitted.items()},
            "truth": self.truth.name,
            "truth_description": self.truth.description,
            "runs": self.config.runs,
            "seed": self.config.seed,
            "static_records": self.config.static_records,
            "static_hours": self.config.static_hours,
            "body_motion": self.config.body_motion,
            "seconds": {k: round(v, 1) for k, v in self.seconds.items()},
        }


# --- 1-3: static records and their fits ---------------------------------------------------


def static_record(
    axis: AxisTruth, hours: float, rate_hz: float, rng: np.random.Generator
) -> np.ndarray[Any, np.dtype[np.float64]]:
    """A level, still sensor from power-on: bias + turn-on + the random terms, as the
    wire quantises it (the true input, gravity or the Earth's rate, is constant and
    is removed with the mean)."""
    n = round(hours * 3600.0 * rate_hz)
    q = ImuQuantisation()
    lsb = q.gyro_lsb_rps if axis.unit == "rad/s" else q.accel_lsb_mps2
    value = axis.bias + rng.normal(0.0, axis.bias_sigma) + axis.errors(n, rate_hz, rng)
    out: np.ndarray[Any, np.dtype[np.float64]] = np.round(value / lsb) * lsb
    return out


def model_record(job: tuple[ExperimentConfig, str, int, int]) -> SeriesModel:
    """Draw one static record of one axis and run ``memsnav model``'s chain on it."""
    config, name, axis_index, record = job
    axis = preset(config.truth).axes[name]
    # one generator per (axis, record): the fits do not depend on the run count
    rng = np.random.default_rng([config.seed, 1000 + axis_index, record])
    values = static_record(axis, config.static_hours, config.static_rate_hz, rng)
    return model_series(
        values,
        config.static_rate_hz,
        name,
        axis.unit,
        max_order=config.max_order,
        warmup_s=config.warmup_cut_h * 3600.0,
        allan_taus="octave",
        plateau=config.plateau,
        order="residual" if config.ar_order is None else config.ar_order,
    )


def fit_axis(
    name: str, unit: str, models: Sequence[SeriesModel], config: ExperimentConfig
) -> FittedAxis:
    """The records' fits averaged at the order most of them chose, as the paper did."""
    rate = config.static_rate_hz
    orders = tuple(m.ar.order for m in models)
    counts = Counter(orders)
    order = min(o for o, c in counts.items() if c == max(counts.values()))
    notes: list[str] = []
    ar_order = order
    if order == 0:
        notes.append(
            f"{name}: the residual rule chose order 0 (white noise) for most records; "
            "the AR fields hold an AR(1) so that paper-ar can still run"
        )
        ar_order = 1
    averaged = average_models([m.prepared.values for m in models], rate, ar_order, name=name)
    if not averaged.stable:
        notes.append(f"{name}: the averaged AR({ar_order}) is not stable")
    densities = [m.allan_terms.white for m in models if m.allan_terms and m.allan_terms.white > 0]
    density = (
        float(np.mean(densities))
        if densities
        else float(np.mean([m.prepared.values.std() / math.sqrt(rate) for m in models]))
    )
    return FittedAxis(
        name=name,
        unit=unit,
        orders=orders,
        order=order,
        ar_coefficients=tuple(float(a) for a in averaged.coefficients),
        ar_coefficients_std=tuple(float(a) for a in averaged.coefficients_std),
        ar_noise_variance=averaged.noise_variance,
        ar_rate_hz=rate,
        gm_sigma=averaged.gm_sigma,
        gm_beta_per_s=averaged.gm_beta_per_s,
        noise_density=density,
        residual_variance=tuple(
            tuple(float(v) for v in m.ar.residual_variance_by_order) for m in models
        ),
        notes=tuple(notes),
    )


def fit_static(config: ExperimentConfig, progress: Progress | None = None) -> dict[str, FittedAxis]:
    truth = preset(config.truth)
    jobs = [
        (config, name, k, record)
        for k, name in enumerate(MODELLED_AXES)
        for record in range(config.static_records)
    ]
    models = parallel_map(model_record, jobs, config.workers)
    fitted: dict[str, FittedAxis] = {}
    for name in MODELLED_AXES:
        mine = [m for (_, axis, _, _), m in zip(jobs, models, strict=True) if axis == name]
        fitted[name] = fit_axis(name, truth.axes[name].unit, mine, config)
        if progress:
            progress(f"fitted {name}: orders {list(fitted[name].orders)}")
    return fitted


def parallel_map(fn: Callable[[Job], Out], jobs: Sequence[Job], workers: int | None) -> list[Out]:
    """``fn`` over ``jobs`` in processes (in order); Ctrl-C cancels what has not started."""
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    if workers == 1:
        return [fn(job) for job in jobs]
    executor = ProcessPoolExecutor(workers)
    try:
        return list(executor.map(fn, jobs))
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


def sensor_models(fitted: dict[str, FittedAxis], truth_name: str) -> dict[str, SensorModel]:
    """The two files: the lab calibration of rga300ca-paper (Tables 2-3) with the fits."""
    base = load_default("rga300ca-paper")
    out: dict[str, SensorModel] = {}
    for file_kind, accel_kind in (("gm", "gauss-markov"), ("ar", "ar")):
        axes = dict(base.axes)
        for name, fit in fitted.items():
            gyro = name.startswith("gyro")
            kind = ("white" if fit.order == 0 else accel_kind) if gyro else accel_kind
            if gyro and kind == "ar":
                kind = "gauss-markov" if fit.gm_sigma is not None else "white"
            updates: dict[str, Any] = {
                "kind": kind,
                "noise_density": fit.noise_density,
                "ar_coefficients": fit.ar_coefficients,
                "ar_noise_variance": fit.ar_noise_variance,
                "ar_rate_hz": fit.ar_rate_hz,
            }
            if fit.gm_sigma is not None and fit.gm_beta_per_s is not None:
                updates.update(gm_sigma=fit.gm_sigma, gm_beta_per_s=fit.gm_beta_per_s)
            axis: AxisModel = dataclasses.replace(axes[name], **updates)
            axis.check(f"axes.{name}")
            axes[name] = axis
        meta = {
            "source": f"memsnav experiment paper: fitted to {truth_name} static records "
            f"({file_kind.upper()} file; both fits inside), lab calibration of rga300ca-paper",
            "sensor": "RGA300CA",
        }
        out[f"sensor-model-{file_kind}.toml"] = SensorModel(axes=axes, meta=meta)
    return out


# --- 4-6: kinematic drives and Table 4 ---------------------------------------------------


def simulate_run(job: tuple[ExperimentConfig, int, Path]) -> Path:
    """One kinematic drive of the paper's lot with the truth's IMU errors, to MCAP."""
    config, run, folder = job
    seed = config.seed + run
    trajectory = scenario("paper", seed, duration_s=config.drive_duration_s)
    drive = simulate_drive(
        trajectory, load_default("rga300ca-paper"), seed,
        clock=HostClock(utc0_ns=trajectory.start_utc_ns, drift_ppm=50.0),
        body_motion=BodyMotion() if config.body_motion else None,
        imu_truth=preset(config.truth),
    )  # fmt: skip
    path = folder / f"experiment-run{run + 1:02d}.mcap"
    write_drive_mcap(str(path), device_streams(drive, dict(DEFAULT_PORTS)), scenario="paper")
    return path


def simulate_drives(
    config: ExperimentConfig, folder: Path, progress: Progress | None
) -> list[Path]:
    paths = parallel_map(simulate_run, [(config, run, folder) for run in range(config.runs)],
                         config.workers)  # fmt: skip
    if progress:
        progress(f"simulated {len(paths)} drives")
    return paths


def _ci95(values: Sequence[float]) -> float | None:
    """Half-width of the Student-t 95 % interval of the mean (None below two values)."""
    finite = [v for v in values if math.isfinite(v)]
    if len(finite) < 2:
        return None
    spread = float(np.std(finite, ddof=1))
    return float(stats.t.ppf(0.975, len(finite) - 1) * spread / math.sqrt(len(finite)))


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def table(
    rows: Sequence[RmsRow], per_run: dict[tuple[str, int], list[float]], intervals: Sequence[int]
) -> tuple[list[Cell], list[Difference]]:
    cells = [
        Cell(r.model, r.interval_s, r, tuple(per_run.get((r.model, r.interval_s), [])),
             _ci95(per_run.get((r.model, r.interval_s), [])))
        for r in rows
    ]  # fmt: skip
    diffs = []
    for interval in intervals:
        ar, gm = per_run.get(("paper-ar", interval)), per_run.get(("paper-gm", interval))
        if not ar or not gm or len(ar) != len(gm):
            continue
        d = [a - g for a, g in zip(ar, gm, strict=True)]
        finite = [v for v in d if math.isfinite(v)]
        mean = float(np.mean(finite)) if finite else math.nan
        diffs.append(Difference(interval, mean, _ci95(d), tuple(d)))
    return cells, diffs


def run_experiment(
    config: ExperimentConfig, progress: Progress | None = None, keep_drives: Path | None = None
) -> ExperimentResult:
    config.check()
    truth = preset(config.truth)
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    fitted = fit_static(config, progress)
    models = sensor_models(fitted, truth.name)
    seconds["static_fits"] = time.perf_counter() - t0
    with tempfile.TemporaryDirectory(prefix="memsnav-experiment-") as tmp:
        folder = keep_drives or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        model_file = Path(tmp) / "sensor-model-ar.toml"
        model_file.write_text(dumps(models["sensor-model-ar.toml"]), encoding="utf-8")
        t1 = time.perf_counter()
        paths = simulate_drives(config, folder, progress)
        seconds["simulate"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        evaluation = evaluate(
            paths,
            sensor_model=str(model_file),
            models=config.models,
            intervals=config.intervals,
            workers=config.workers,
            progress=None,
        )
        seconds["evaluate"] = time.perf_counter() - t2
    cells, diffs = table(evaluation.rows, evaluation.per_run, config.intervals)
    seconds["total"] = time.perf_counter() - t0
    return ExperimentResult(
        config, truth, fitted, cells, diffs,
        {name: dumps(model) for name, model in models.items()}, seconds,
    )  # fmt: skip
