"""drive0708-part1 cut several ways (bench/bench_drive0708_cuts.py has the full sweep):
no exception, no non-finite pose, the divergence rule never met, for every model set."""

from __future__ import annotations

import pytest

from bench import bench_drive0708_cuts as cuts

SAMPLE = [
    cuts.Cut("full", 0, 0, 1),
    cuts.Cut("full", 45, 1, 3),
    cuts.Cut("full", 95, None, 5),
    cuts.Cut("full", 150, 2, 10),
    cuts.Cut("full", 175, 3, 60),
    cuts.Cut("full", 230, 0, 2),
    # the paper's sets (no tilt tracking on hilly streets) diverged by the rule here before
    # their stated sigma grew with the unmodelled grade (docs/filter.md)
    cuts.Cut("paper-gm", 175, 1, 60),
    cuts.Cut("paper-ar", 120, None, 30),
    cuts.Cut("paper-ar", 150, 0, 60),
    cuts.Cut("paper-rc", 70, 2, 20),
]


@pytest.mark.slow
def test_a_sample_of_the_cuts_stays_sound() -> None:
    for o in cuts.sweep(SAMPLE):
        assert o.error is None and o.non_finite == 0, o
        assert o.poses > 0 and o.diverged_s <= cuts.DIVERGED_S, o
