"""The shipped paper-default sensor model loads and carries the paper's Table 2/3 numbers."""

from __future__ import annotations

import math

import pytest

from fusion import models
from fusion.sensor_model import SensorModelError, dumps, loads


def test_rga300ca_paper_defaults_match_tables() -> None:
    model = models.load_default("rga300ca-paper")
    g = 9.80665
    assert model.axis("accel_x").bias == pytest.approx(2.3961e-3 * g)
    assert model.axis("accel_y").bias_sigma == pytest.approx(1.1304e-3 * g)
    assert model.axis("gyro_z").bias == pytest.approx(math.radians(0.2813))
    assert model.axis("gyro_z").kind == "white"
    assert len(model.axis("accel_x").ar_coefficients) == 4
    assert loads(dumps(model)) == model


def test_unknown_default_is_named() -> None:
    with pytest.raises(SensorModelError, match="nope"):
        models.load_default("nope")
