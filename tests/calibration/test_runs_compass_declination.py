"""Tables 2-3 layout, compass ellipse fit, declination."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pytest

from calibration.accel import AxisCalibration
from calibration.compass import fit_ellipse
from calibration.declination import (
    PAPER_CALGARY_2008_DEG,
    DeclinationError,
    declination,
    from_model,
    true_heading,
)
from calibration.prepare import ModelInputError
from calibration.runs import accel_table, gyro_table, summarize, summarize_runs
from fusion.magnetic import MagneticModelError, declination_deg_at

# Table 3 of the paper, ten runs: bias deg/s, S.F. %
TABLE3 = [
    (0.2359, -0.3837),
    (0.2284, -0.3977),
    (0.2469, -0.3693),
    (0.2206, -0.4164),
    (0.2990, -0.4538),
    (0.3164, -0.3154),
    (0.3071, -0.4203),
    (0.3180, -0.4367),
    (0.3310, -0.3462),
    (0.3095, -0.4445),
]


def _gyro_runs() -> list[AxisCalibration]:
    return [
        AxisCalibration("gyro_z", "rad/s", math.radians(b), 0.0, sf / 100, 0.0, 0.0, 33)
        for b, sf in TABLE3
    ]


def test_table3_mean_and_std_reproduced() -> None:
    runs = _gyro_runs()
    text = gyro_table(runs)
    lines = text.splitlines()
    assert lines[0] == "| | Bias[d/s] | S.F.[%] |"
    assert lines[2] == "| 1 | 0.2359 | -0.3837 |"
    assert "| **Mean** | 0.2813 | -0.3984 |" in text
    # the paper's S.F. St.D. is the sample std; its bias St.D. the population std
    assert "| **St.D.** | 0.0429 | 0.0449 |" in text
    assert "| **St.D.** | 0.0407 | 0.0426 |" in gyro_table(runs, ddof=0)


def test_table2_layout_in_mg_and_percent() -> None:
    g = 9.8080
    run = {
        a: AxisCalibration(a, "m/s^2", b * 1e-3 * g, 0.0, sf / 100, 0.0, 0.0, 6)
        for a, b, sf in (("accel_x", 2.0, -0.1), ("accel_y", 3.0, -0.12), ("accel_z", 2.5, -0.09))
    }
    run2 = {
        a: AxisCalibration(a, "m/s^2", c.bias * 1.2, 0.0, c.scale_factor, 0.0, 0.0, 6)
        for a, c in run.items()
    }
    text = accel_table([run, run2], g)
    assert text.splitlines()[0].startswith("| | accel_x Bias[mg] | accel_x S.F.[%] |")
    assert "| **Mean** | 2.2000 | -0.1000 | 3.3000 | -0.1200 | 2.7500 | -0.0900 |" in text
    summary = summarize_runs([run, run2])
    assert summary["accel_x"].bias.runs == 2
    assert summarize([1.0]).std != summarize([1.0]).std  # NaN: one run has no spread


def _turn(hard: tuple[float, float], soft: np.ndarray, noise: float, coverage_deg: float = 360):
    rng = np.random.default_rng(1)
    heading = np.radians(np.linspace(0, coverage_deg, 400, endpoint=False))
    h = 500.0  # horizontal field, counts
    true = np.vstack([h * np.cos(heading), -h * np.sin(heading)])  # FRD: y = -H sin(psi)
    raw = soft @ true + np.array(hard)[:, None] + rng.normal(0, noise, true.shape)
    return heading, raw[0], raw[1]


def test_compass_ellipse_fit_recovers_hard_and_soft_iron() -> None:
    soft = np.array([[1.15, 0.05], [0.05, 0.9]])
    heading, x, y = _turn((120.0, -80.0), soft, noise=1.0)
    cal = fit_ellipse(x, y)
    np.testing.assert_allclose(cal.centre, [120.0, -80.0], atol=0.5)
    err = np.angle(np.exp(1j * (cal.heading(x, y) - heading)))
    # a symmetric correction leaves a constant heading offset from the soft-iron rotation
    err -= np.angle(np.mean(np.exp(1j * err)))
    assert np.degrees(np.abs(err).max()) < 0.5
    assert cal.residual_rms == pytest.approx(1.0, rel=0.3)
    assert math.degrees(cal.heading_residual_rms_rad) < 0.3
    assert cal.to_json()["coverage_deg"] > 350


def test_compass_refuses_a_partial_turn() -> None:
    _, x, y = _turn((0.0, 0.0), np.eye(2), noise=1.0, coverage_deg=180)
    with pytest.raises(ModelInputError, match=r"full circle|not lie on an ellipse"):
        fit_ellipse(x, y)
    with pytest.raises(ModelInputError, match="points"):
        fit_ellipse(x[:3], y[:3])


def test_configured_declination_paper_value() -> None:
    d = declination(PAPER_CALGARY_2008_DEG)
    assert d.source == "config"
    assert d.degrees == 17.183
    assert math.degrees(true_heading(math.radians(350.0), d)) == pytest.approx(7.183)


def test_wmm_covers_this_project_dates() -> None:
    d = from_model(51.08, -114.13, 1100.0, dt.datetime(2026, 12, 13, tzinfo=dt.UTC))
    assert d.source == "WMM-2025"
    assert 11.0 < d.degrees < 16.0  # Calgary, east, a few degrees less than in 2008
    assert d.uncertainty_deg is not None and d.uncertainty_deg < 1.0


def test_wmm_refuses_dates_outside_its_life_span() -> None:
    with pytest.raises(DeclinationError, match="life span"):
        from_model(51.08, -114.13, 1100.0, dt.datetime(2008, 3, 1))
    with pytest.raises(MagneticModelError, match="life span"):  # what the navigator sees
        declination_deg_at(51.08, -114.13, 1100.0, 1_204_329_600_000_000_000)  # 2008-03-01
    with pytest.raises(DeclinationError, match="no declination configured"):
        declination(None)


def test_compass_that_never_turned_is_refused() -> None:
    """400 points of noise around one spot: the fit found a 3.7-count "circle", rc 0."""
    rng = np.random.default_rng(3)
    x, y = 500 + rng.normal(0, 2, 400), -300 + rng.normal(0, 2, 400)
    with pytest.raises(ModelInputError, match="not well above the noise"):
        fit_ellipse(x, y)
    # a real turn with 20 times more noise than the test above still fits (~2.3 deg rms)
    _, x, y = _turn((120.0, -80.0), np.eye(2), noise=20.0)
    assert math.degrees(fit_ellipse(x, y).heading_residual_rms_rad) < 5.0
