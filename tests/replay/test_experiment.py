"""``memsnav experiment paper`` on a short version: the JSON contract, the report, the fits."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from calibration.ar import poles
from fusion.sensor_model import load
from replay.experiment import ExperimentConfig, fit_static

SHORT = [
    "--runs", "2", "--static-records", "2", "--static-hours", "1", "--warmup-cut", "0.25",
    "--duration", "90", "--intervals", "1,10", "--quiet",
]  # fmt: skip


def memsnav(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "memsnav", *args],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip


@pytest.mark.slow
def test_short_experiment_json_report_and_fitted_models(tmp_path: Path) -> None:
    report = tmp_path / "report"
    result = memsnav("experiment", "paper", *SHORT, "--json", "--report", str(report))
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["truth"] == "composite"
    assert {(r["model"], r["interval_s"]) for r in doc["results"]} == {
        (m, i) for m in ("paper-gm", "paper-ar", "full") for i in (1, 10)
    }
    for row in doc["results"]:
        assert set(row) >= {"model", "interval_s", "rms_h_m", "ci95_m"}
        assert row["rms_h_m"] > 0 and row["ci95_m"] >= 0
    assert [d["interval_s"] for d in doc["ar_minus_gm"]] == [1, 10]
    for d in doc["ar_minus_gm"]:
        assert set(d) >= {"interval_s", "mean_m", "ci95_m"} and math.isfinite(d["mean_m"])
    assert set(doc["fitted"]) == {"accel_x", "accel_y", "gyro_z"}
    for name in ("table4.md", "results.json", "table4.png", "residual_variance.png"):
        assert (report / name).stat().st_size > 0, name
    assert (report / "table4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    gm, ar = load(report / "sensor-model-gm.toml"), load(report / "sensor-model-ar.toml")
    assert gm.axes["accel_x"].kind == "gauss-markov" and ar.axes["accel_x"].kind == "ar"
    fitted = doc["fitted"]["accel_x"]
    assert list(ar.axes["accel_x"].ar_coefficients or ()) == fitted["ar_coefficients"]
    assert ar.axes["accel_x"].gm_sigma == fitted["gm_sigma"]


def test_the_summary_is_short_and_human(tmp_path: Path) -> None:
    result = memsnav("experiment", "paper", *SHORT, "--runs", "1", "--intervals", "5")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("Table 4, truth composite") and len(lines) < 10
    assert "AR - GM" in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--runs", "0"], "runs must be >= 1"),
        (["--static-hours", "nan"], "static_hours"),
        (["--warmup-cut", "9"], "warmup_cut_h"),
        (["--intervals", "1,x"], "--intervals"),
        (["--workers", "-3"], "--workers"),
    ],
)
def test_bad_settings_are_one_line_and_exit_2(args: list[str], message: str) -> None:
    result = memsnav("experiment", "paper", *args)
    assert result.returncode == 2
    assert message in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_composite_truth_gives_an_ar_model_that_is_not_one_gauss_markov() -> None:
    """With several correlation times in the truth, the fitted AR has several poles of
    weight and its slowest pole differs from the GM fit's correlation time; with the
    pure-GM truth the GM fit finds the truth's own correlation time."""
    config = ExperimentConfig(static_records=2, static_hours=3.0, warmup_cut_h=1.0)
    composite = fit_static(dataclasses.replace(config, truth="composite"))["accel_x"]
    assert composite.order >= 2
    radius = float(np.max(poles(composite.ar_coefficients)))
    ar_tau = -1.0 / (20.0 * math.log(radius))
    gm_tau = 1.0 / (composite.gm_beta_per_s or math.inf)
    assert abs(ar_tau - gm_tau) / gm_tau > 0.3
    pure = fit_static(dataclasses.replace(config, truth="pure-gm"))["accel_x"]
    assert 1.0 / (pure.gm_beta_per_s or math.inf) == pytest.approx(60.0, rel=0.4)
