"""Repeated calibration runs -> mean and standard deviation, laid out as Tables 2 and 3.

Table 2 (accelerometer): per axis Bias [mg] and S.F. [%], rows Mean and
St.D.  Table 3 (gyro): one row per run, then Mean and St.D., columns
Bias [d/s] and S.F. [%].  mg are thousandths of the *local* gravity used
for the calibration (the paper: 9.8080 m/s^2).

The standard deviation is the sample one (ddof = 1) unless told otherwise.
(The paper's Table 3 is not consistent: its S.F. St.D. 0.0449 is the
sample std of the ten runs, its Bias St.D. 0.0407 the population std.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from calibration.accel import AxisCalibration
from calibration.prepare import ModelInputError


@dataclass(frozen=True, slots=True)
class Summary:
    mean: float
    std: float
    runs: int


def summarize(values: Sequence[float], ddof: int = 1) -> Summary:
    data = np.asarray(values, dtype=np.float64)
    if data.size == 0:
        raise ModelInputError("no runs to summarize")
    std = float(data.std(ddof=ddof)) if data.size > ddof else math.nan
    return Summary(float(data.mean()), std, int(data.size))


@dataclass(frozen=True, slots=True)
class AxisSummary:
    axis: str
    unit: str
    bias: Summary  # in the axis unit (m/s^2 or rad/s)
    scale_factor: Summary | None  # dimensionless


def summarize_runs(
    runs: Sequence[Mapping[str, AxisCalibration]], ddof: int = 1
) -> dict[str, AxisSummary]:
    """Mean/std per axis over runs (every run must have the same axes)."""
    if not runs:
        raise ModelInputError("no runs to summarize")
    out: dict[str, AxisSummary] = {}
    for axis in runs[0]:
        cals = [run[axis] for run in runs]
        sfs = [c.scale_factor for c in cals if c.scale_factor is not None]
        out[axis] = AxisSummary(
            axis,
            cals[0].unit,
            summarize([c.bias for c in cals], ddof),
            summarize(sfs, ddof) if len(sfs) == len(cals) else None,
        )
    return out


def _cell(value: float | None, digits: int) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.{digits}f}"


def accel_table(
    runs: Sequence[Mapping[str, AxisCalibration]], gravity: float, ddof: int = 1
) -> str:
    """Markdown in the layout of the paper's Table 2 (per-run rows first)."""
    summary = summarize_runs(runs, ddof)
    axes = list(summary)
    mg = 1000.0 / gravity
    head = "| |" + "".join(f" {a} Bias[mg] | {a} S.F.[%] |" for a in axes)
    rule = "|---|" + "---|---|" * len(axes)
    lines = [head, rule]
    for i, run in enumerate(runs, 1):
        cells = []
        for a in axes:
            sf = run[a].scale_factor
            cells += [_cell(run[a].bias * mg, 4), _cell(None if sf is None else sf * 100, 4)]
        lines.append(f"| {i} | " + " | ".join(cells) + " |")
    for label in ("Mean", "St.D."):
        cells = []
        for a in axes:
            s = summary[a]
            b = s.bias.mean if label == "Mean" else s.bias.std
            f = (
                None
                if s.scale_factor is None
                else (s.scale_factor.mean if label == "Mean" else s.scale_factor.std)
            )
            cells += [_cell(b * mg, 4), _cell(None if f is None else f * 100, 4)]
        lines.append(f"| **{label}** | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def gyro_table(runs: Sequence[AxisCalibration], ddof: int = 1) -> str:
    """Markdown in the layout of the paper's Table 3."""
    if not runs:
        raise ModelInputError("no runs to tabulate")
    lines = ["| | Bias[d/s] | S.F.[%] |", "|---|---|---|"]
    for i, c in enumerate(runs, 1):
        sf = None if c.scale_factor is None else c.scale_factor * 100
        lines.append(f"| {i} | {_cell(math.degrees(c.bias), 4)} | {_cell(sf, 4)} |")
    bias = summarize([math.degrees(c.bias) for c in runs], ddof)
    sfs = [c.scale_factor * 100 for c in runs if c.scale_factor is not None]
    sf_s = summarize(sfs, ddof) if sfs else None
    lines.append(
        f"| **Mean** | {_cell(bias.mean, 4)} | {_cell(None if sf_s is None else sf_s.mean, 4)} |"
    )
    lines.append(
        f"| **St.D.** | {_cell(bias.std, 4)} | {_cell(None if sf_s is None else sf_s.std, 4)} |"
    )
    return "\n".join(lines) + "\n"
