"""CPU timing shared by the benchmarks."""

from __future__ import annotations

import math
import time
from collections.abc import Callable


def best_of(repeat: int, fn: Callable[[], object]) -> float:
    """Least CPU time of ``repeat`` runs: the machine is shared, wall time is not ours alone."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best
