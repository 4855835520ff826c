"""The report folder of ``memsnav model --report DIR``: PNG plots and a readable summary.

Per series ``NAME``:

* ``NAME_autocorrelation.png`` - normalised autocorrelation against lag in
  seconds (the paper's Figures 10-11), with the fitted Gauss-Markov
  exp(-beta tau) scaled to the lag-1 value;
* ``NAME_residual_variance.png`` - AR residual variance against order
  (Figures 12-13), with the orders each rule picks marked;
* ``NAME_allan.png`` - overlapping Allan deviation with the fitted IEEE 952
  terms (slopes -1/2, 0, +1/2 ...) and their sum;
* ``NAME_psd.png`` - Welch PSD.

``summary.md`` lists every parameter with its unit and convention.
Plots use matplotlib's Agg backend (no display needed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from calibration.stochastic import SeriesModel

matplotlib.use("Agg")
from matplotlib import pyplot as plt


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_autocorrelation(model: SeriesModel, path: Path) -> Path:
    p = model.prepared
    lags = np.arange(model.acf.size) / p.rate_hz
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(lags, model.acf, lw=0.8, label="sample autocorrelation")
    gm = model.gauss_markov
    if gm is not None and model.acf.size > 1:
        scale = gm.sigma**2 / (gm.sigma**2 + gm.white_variance)
        ax.plot(
            lags[1:],
            scale * np.exp(-gm.beta_per_s * lags[1:]),
            "--",
            label=f"GM fit, 1/beta = {gm.correlation_time_s:.3g} s",
        )
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("lag [s]")
    ax.set_ylabel("normalised autocorrelation")
    ax.set_title(f"{model.name}: autocorrelation at {p.rate_hz:g} Hz")
    ax.legend()
    return _save(fig, path)


def plot_residual_variance(model: SeriesModel, path: Path) -> Path:
    v = model.ar.residual_variance_by_order
    orders = np.arange(v.size)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(orders, v, "o-", ms=3)
    markers = {"residual": "s", "fpe": "^", "aic": "v", "mdl": "D"}
    for rule, order in model.ar.order_by.items():
        ax.plot([order], [v[order]], markers[rule], ms=9, mfc="none", label=f"{rule}: {order}")
    ax.set_xlabel("AR order")
    ax.set_ylabel(f"residual variance [({model.unit})^2]")
    ax.set_title(f"{model.name}: {model.ar.method} residual variance (chosen {model.ar.order})")
    ax.set_xticks(orders[:: max(1, v.size // 10)])
    ax.legend()
    return _save(fig, path)


def plot_allan(model: SeriesModel, path: Path) -> Path:
    ad = model.allan
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.loglog(ad.taus, ad.adev, "o", ms=3, label="overlapping ADEV")
    terms = model.allan_terms
    if terms is not None:
        lines = terms.model(ad.taus)
        labels = {
            "white": f"N = {terms.white:.3g} (slope -1/2)",
            "bias_instability": f"0.664 B, B = {terms.bias_instability:.3g} (slope 0)",
            "rate_random_walk": f"K = {terms.rate_random_walk:.3g} (slope +1/2)",
            "quantization": f"Q = {terms.quantization:.3g} (slope -1)",
            "rate_ramp": f"R = {terms.rate_ramp:.3g} (slope +1)",
        }
        for key, label in labels.items():
            if np.any(lines[key] > 0):
                ax.loglog(ad.taus, lines[key], "--", lw=0.8, label=label)
        ax.loglog(ad.taus, lines["total"], "k-", lw=1, label="fitted sum")
    ax.set_xlabel("tau [s]")
    ax.set_ylabel(f"Allan deviation [{model.unit}]")
    ax.set_title(f"{model.name}: Allan deviation at {model.prepared.input_rate_hz:g} Hz")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_psd(model: SeriesModel, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4))
    keep = model.psd_freq > 0
    ax.loglog(model.psd_freq[keep], model.psd[keep], lw=0.8)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"PSD [({model.unit})^2/Hz]")
    ax.set_title(f"{model.name}: one-sided PSD (Welch) at {model.prepared.rate_hz:g} Hz")
    ax.grid(True, which="both", lw=0.3)
    return _save(fig, path)


def _g(value: float | None, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.6g} {unit}".strip()


def summary_text(models: Sequence[SeriesModel], sources: Sequence[str]) -> str:
    out = ["# Stochastic model summary", ""]
    out += [f"Input: {', '.join(sources)}", ""]
    out += [
        "Conventions: SI units; AR in the paper's sign, X_t + a_1 X_(t-1) + ... + a_p X_(t-p)"
        " = e_t; noise_variance = Var(e_t) per step at the model rate; Gauss-Markov"
        " R(tau) = sigma^2 exp(-beta tau); Allan deviation overlapping, of rate data, IEEE 952"
        " terms with bias instability B = ADEV floor / 0.664.",
        "",
    ]
    for m in models:
        p = m.prepared
        u = m.unit
        out += [f"## {m.name} [{u or 'unit unknown'}]", ""]
        out.append(
            f"- record: {p.values.size} samples modelled at {p.rate_hz:g} Hz "
            f"(input {p.input_rate_hz:g} Hz, block mean of {p.averaging}, band to "
            f"{p.band_hz:.3g} Hz), warm-up cut {p.warmup_s:g} s, mean {_g(p.mean, u)}, "
            f"trend removed {_g(p.trend_per_hour, u + '/h')}"
        )
        a = m.ar
        coefs = ", ".join(f"{c:.6g}" for c in a.coefficients) or "(white noise)"
        errs = ", ".join(f"{s:.2g}" for s in a.std_errors)
        out.append(
            f"- AR ({a.method}): order {a.order}; chosen by residual plateau "
            f"{a.order_by['residual']}, FPE {a.order_by['fpe']}, AIC {a.order_by['aic']}, "
            f"MDL {a.order_by['mdl']}"
        )
        out.append(f"  - a_1..a_p = [{coefs}]" + (f" (std errors {errs})" if errs else ""))
        out.append(
            f"  - noise variance {_g(a.noise_variance, f'({u})^2')}, largest pole radius "
            f"{a.pole_radius:.4f} ({'stable' if a.stable else 'UNSTABLE'})"
        )
        if m.gauss_markov is not None:
            g = m.gauss_markov
            out.append(
                f"- Gauss-Markov: sigma {_g(g.sigma, u)}, beta {_g(g.beta_per_s, '1/s')} "
                f"(correlation time {_g(g.correlation_time_s, 's')}), white part variance "
                f"{_g(g.white_variance, f'({u})^2')}; method: {g.method}"
            )
        else:
            out.append(f"- Gauss-Markov: not fitted ({m.gauss_markov_error})")
        if m.allan_terms is not None:
            t = m.allan_terms
            out.append(
                f"- Allan: N (ARW/VRW) {_g(t.white, u + '*sqrt(s)')}, B {_g(t.bias_instability, u)}"
                f" (floor {_g(t.adev_min, u)} at {t.tau_min:.3g} s), K (RRW) "
                f"{_g(t.rate_random_walk, u + '/sqrt(s)')}, Q {_g(t.quantization, u + '*s')}, "
                f"R {_g(t.rate_ramp, u + '/s')}"
            )
        if m.allan_gm is not None:
            out.append(
                f"  - as white + Gauss-Markov: sigma {_g(m.allan_gm.sigma, u)}, beta "
                f"{_g(m.allan_gm.beta_per_s, '1/s')}"
            )
        else:
            out.append(f"  - as white + Gauss-Markov: none ({m.allan_gm_error})")
        for w in m.warnings:
            out.append(f"- WARNING: {w}")
        out += [
            "",
            f"![autocorrelation]({m.name}_autocorrelation.png)",
            f"![residual variance]({m.name}_residual_variance.png)",
            f"![Allan deviation]({m.name}_allan.png)",
            "",
        ]
    return "\n".join(out) + "\n"


def write_report(models: Sequence[SeriesModel], folder: Path, sources: Sequence[str]) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for m in models:
        written.append(plot_autocorrelation(m, folder / f"{m.name}_autocorrelation.png"))
        written.append(plot_residual_variance(m, folder / f"{m.name}_residual_variance.png"))
        written.append(plot_allan(m, folder / f"{m.name}_allan.png"))
        written.append(plot_psd(m, folder / f"{m.name}_psd.png"))
    summary = folder / "summary.md"
    summary.write_text(summary_text(models, sources), encoding="utf-8")
    written.append(summary)
    return written
