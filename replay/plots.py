"""PNG figures of an evaluation: analogs of Park & Gao (2008) Figures 14-19.

Figures 14-15 are trajectory plots (truth, GPS, the filter's track per bias
model) for one update interval; Figures 16-19 are north and east position
errors against time.  One more figure puts horizontal RMS against the
update interval, next to the paper's Table 4.  Matplotlib's Agg backend, no
screen needed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from replay.metrics import PAPER_TABLE4, ErrorSeries, RmsRow, Track, local_ne

_COLOURS = {"paper-ar": "tab:blue", "paper-gm": "tab:orange", "full": "tab:green"}
_LABELS = {"paper-ar": "4th-order AR", "paper-gm": "1st-order GM", "full": "full", "truth": "truth"}


def _label(model: str) -> str:
    return _LABELS.get(model, model)


def plot_trajectory(
    path: Path,
    truth: Track,
    gps: Track,
    estimates: Mapping[str, Track],
    *,
    interval_s: int,
    title: str,
) -> None:
    """Horizontal trajectories, metres east/north of the first truth position."""
    lat0, lon0 = float(truth.lat_rad[0]), float(truth.lon_rad[0])
    fig, ax = plt.subplots(figsize=(7.0, 6.0), dpi=100)
    tn, te = local_ne(truth.lat_rad, truth.lon_rad, lat0, lon0)
    ax.plot(te, tn, color="black", lw=1.6, label="truth")
    if len(gps):
        gn, ge = local_ne(gps.lat_rad, gps.lon_rad, lat0, lon0)
        ax.plot(ge, gn, ".", color="tab:gray", ms=2.5, label="GPS (all fixes)")
    for model, track in estimates.items():
        en, ee = local_ne(track.lat_rad, track.lon_rad, lat0, lon0)
        ax.plot(ee, en, lw=1.0, color=_COLOURS.get(model), label=_label(model))
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{title}: trajectory, GPS updates every {interval_s} s", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_errors(path: Path, errors: Mapping[str, ErrorSeries], interval_s: int, title: str) -> None:
    """North and east position error against time, one line per model set."""
    fig, axes = plt.subplots(2, 1, figsize=(8.0, 5.5), dpi=100, sharex=True)
    for model, err in errors.items():
        colour = _COLOURS.get(model)
        axes[0].plot(err.time_s, err.north_m, lw=0.8, color=colour, label=_label(model))
        axes[1].plot(err.time_s, err.east_m, lw=0.8, color=colour, label=_label(model))
    axes[0].set_ylabel("north error (m)")
    axes[1].set_ylabel("east error (m)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="black", lw=0.5)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(f"{title}: position error, GPS updates every {interval_s} s", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_rms(path: Path, rows: Sequence[RmsRow]) -> None:
    """Horizontal RMS against update interval, ours (solid) and the paper's (dashed)."""
    fig, ax = plt.subplots(figsize=(7.0, 4.5), dpi=100)
    models = sorted({r.model for r in rows})
    for model in models:
        mine = sorted((r.interval_s, r.rms_h_m) for r in rows if r.model == model)
        colour = _COLOURS.get(model)
        ax.plot(*zip(*mine, strict=True), "o-", color=colour, label=f"{_label(model)} (ours)")
        paper = sorted((i, v[2]) for (m, i), v in PAPER_TABLE4.items() if m == model)
        if paper:
            ax.plot(*zip(*paper, strict=True), "s--", color=colour, alpha=0.6,
                    label=f"{_label(model)} (paper)")  # fmt: skip
    ax.set_xlabel("GPS update interval (s)")
    ax.set_ylabel("horizontal RMS (m)")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Horizontal position RMS vs GPS update interval (Table 4)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
