"""CPU timing shared by the benchmarks."""

from __future__ import annotations

import math
import resource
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


def best_of_interleaved(repeat: int, fns: dict[str, Callable[[], object]]) -> dict[str, float]:
    """``best_of`` for several functions, run in turn ``repeat`` times: a slow spell of
    the shared machine then hits every one of them, not one stage's whole series."""
    best = dict.fromkeys(fns, math.inf)
    for _ in range(repeat):
        for name, fn in fns.items():
            best[name] = min(best[name], best_of(1, fn))
    return best


def cpu_s() -> float:
    """CPU seconds of this process and of its finished children (user + system)."""
    own, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
