"""drive0708-part1 cut several ways (bench/bench_drive0708_cuts.py has the full sweep):
`full` raises nothing, gives no non-finite pose and never meets the divergence rule."""

from __future__ import annotations

import pytest

from bench import bench_drive0708_cuts as cuts


@pytest.mark.slow
def test_full_survives_a_sample_of_the_cuts() -> None:
    sample = [
        cuts.Cut("full", start, phase, interval)
        for start, phase, interval in (
            (0, 0, 1), (45, 1, 3), (95, None, 5), (150, 2, 10), (175, 3, 60), (230, 0, 2),
        )
    ]  # fmt: skip
    outcomes = cuts.sweep(sample)
    for o in outcomes:
        assert o.error is None and o.non_finite == 0, o
        assert o.poses > 0 and o.diverged_s <= cuts.DIVERGED_S, o
