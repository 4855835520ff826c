"""The experiment's report: Table 4 with confidence intervals, the fits, the figures.

``write_report(folder, result)`` writes ``table4.md`` (what :func:`markdown` gives),
``results.json`` (the ``--json`` document), the two fitted sensor-model files, and
two figures: ``table4.png`` (horizontal RMS against the GPS update interval with
95 % error bars, the paper's Table 4 beside it) and ``residual_variance.png`` (the
residual variance of the static fits against the AR order, as the paper's Figures
12-13, the order chosen marked).
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from replay.experiment import ExperimentResult
from replay.metrics import PAPER_TABLE4


def _num(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def markdown(result: ExperimentResult) -> str:
    """Table 4 (RMS +- 95 % CI per cell, the paper beside it), AR - GM, and the fits."""
    config = result.config
    lines = [
        "| update | model | horiz. RMS (m) | 95 % CI (m) | north (m) | east (m) | runs "
        "| paper horiz. (m) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for cell in sorted(result.cells, key=lambda c: (c.interval_s, c.model)):
        paper = PAPER_TABLE4.get((cell.model, cell.interval_s))
        lines.append(
            f"| {cell.interval_s} s | {cell.model} | {_num(cell.row.rms_h_m)} | "
            f"+-{_num(cell.ci95_m)} | {_num(cell.row.rms_north_m)} | "
            f"{_num(cell.row.rms_east_m)} | {cell.row.runs} | "
            f"{_num(paper[2]) if paper else '-'} |"
        )
    lines += [
        "",
        "AR minus GM (paper-ar - paper-gm, paired per drive; negative: AR better):",
        "",
        "| update | mean (m) | 95 % CI (m) | AR better in | paper (m) |",
        "|---|---|---|---|---|",
    ]
    for d in result.ar_minus_gm:
        doc = d.to_json()
        better = sum(1 for v in d.per_run_m if v < 0)
        lines.append(
            f"| {d.interval_s} s | {d.mean_m:+.3f} | +-{_num(d.ci95_m, 3)} | "
            f"{better}/{len(d.per_run_m)} drives | {_num(doc['paper_m'])} |"
        )
    lines += ["", "Fitted models (mean of the static records):", ""]
    lines += [
        "| axis | AR orders chosen | AR order used | AR coefficients (paper sign) "
        "| GM sigma | GM corr. time (s) | white N |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, fit in result.fitted.items():
        coefs = ", ".join(f"{a:.4f}" for a in fit.ar_coefficients)
        tau = 1.0 / fit.gm_beta_per_s if fit.gm_beta_per_s else None
        lines.append(
            f"| {name} | {', '.join(map(str, fit.orders))} | {fit.order} | {coefs} | "
            f"{_num(fit.gm_sigma, 6)} {fit.unit} | {_num(tau, 1)} | "
            f"{fit.noise_density:.3g} {fit.unit}*sqrt(s) |"
        )
    notes = [n for fit in result.fitted.values() for n in fit.notes]
    lines += [""] + [f"- {n}" for n in notes] if notes else []
    lines += [
        "",
        f"Truth `{result.truth.name}`: {result.truth.description}. {config.static_records} "
        f"static records of {config.static_hours:g} h at {config.static_rate_hz:g} Hz "
        f"(first {config.warmup_cut_h:g} h cut), {config.runs} drives of the paper's lot "
        f"(seeds {config.seed}..{config.seed + config.runs - 1}, body motion "
        f"{'on' if config.body_motion else 'off'}).",
    ]
    return "\n".join(lines)


def summary(result: ExperimentResult) -> str:
    """A few lines for the terminal."""
    by = {(c.model, c.interval_s): c for c in result.cells}
    head = "interval " + "".join(f"{m:>22}" for m in result.config.models)
    lines = [f"Table 4, truth {result.truth.name}, {result.config.runs} drives (RMS +- 95 % CI, m)"]
    lines.append(head)
    for interval in result.config.intervals:
        cells = [by.get((m, interval)) for m in result.config.models]
        lines.append(
            f"{interval:>6} s "
            + "".join(
                f"{_num(c.row.rms_h_m):>13} +-{_num(c.ci95_m):>6}" if c else f"{'-':>22}"
                for c in cells
            )
        )
    diffs = ", ".join(
        f"{d.interval_s} s {d.mean_m:+.2f} +-{_num(d.ci95_m)}" for d in result.ar_minus_gm
    )
    lines.append(f"AR - GM (m): {diffs}")
    orders = ", ".join(f"{name} AR({fit.order})" for name, fit in result.fitted.items())
    lines.append(f"fitted: {orders}; took {result.seconds.get('total', 0):.0f} s")
    return "\n".join(lines)


def write_report(folder: Path, result: ExperimentResult) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in (
        ("table4.md", markdown(result) + "\n"),
        ("results.json", json.dumps(result.to_json(), indent=2) + "\n"),
        *result.sensor_models.items(),
    ):
        path = folder / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    written.append(_table4_figure(folder / "table4.png", result))
    written.append(_residual_figure(folder / "residual_variance.png", result))
    return written


def _table4_figure(path: Path, result: ExperimentResult) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4.5))
    intervals = list(result.config.intervals)
    for k, model in enumerate(result.config.models):
        cells = {c.interval_s: c for c in result.cells if c.model == model}
        xs = [i * (1 + 0.03 * (k - 1)) for i in intervals if i in cells]  # side by side
        ys = [cells[i].row.rms_h_m for i in intervals if i in cells]
        errs = [cells[i].ci95_m or 0.0 for i in intervals if i in cells]
        ax.errorbar(xs, ys, yerr=errs, marker="o", capsize=3, label=f"{model} (ours)")
    for model, marker in (("paper-ar", "s"), ("paper-gm", "^")):
        pts = [(i, PAPER_TABLE4[(model, i)][2]) for i in intervals if (model, i) in PAPER_TABLE4]
        if pts:
            ax.plot(*zip(*pts, strict=True), marker, ls=":", color="gray", label=f"{model} (paper)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("GPS update interval (s)")
    ax.set_ylabel("horizontal RMS (m)")
    ax.set_title(f"Table 4, truth '{result.truth.name}', {result.config.runs} drives, 95 % CI")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _residual_figure(path: Path, result: ExperimentResult) -> Path:
    axes_fitted = list(result.fitted.values())
    fig, axes = plt.subplots(1, len(axes_fitted), figsize=(4 * len(axes_fitted), 3.5))
    for ax, fit in zip(axes, axes_fitted, strict=True):
        for curve in fit.residual_variance:
            ax.plot(range(len(curve)), curve, color="tab:blue", alpha=0.4, lw=1)
        ax.axvline(fit.order, color="tab:red", ls="--", label=f"order used: {fit.order}")
        ax.set_xlabel("AR order")
        ax.set_ylabel(f"residual variance ({fit.unit})^2")
        ax.set_title(f"{fit.name} (Figures 12-13)")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
