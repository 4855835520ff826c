"""NEES per state near 1 on seeded simulated drives (the 20-seed run is bench_filter)."""

from __future__ import annotations

import pytest

from bench.filter_consistency import STATES, run_seeds


@pytest.mark.parametrize("model_set", ["paper-gm", "paper-ar", "full"])
def test_nees_per_state_is_consistent(model_set: str) -> None:
    nees, nis, _ = run_seeds(model_set, range(100, 106), duration_s=120.0)
    for name, value in zip(STATES, nees, strict=True):
        assert 0.4 < value < 2.5, f"{model_set} {name}: NEES {value:.2f}"
    assert 0.5 < nis["gps-position"] < 2.0
