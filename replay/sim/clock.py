"""The simulated host clock and PPS line.

The host's ``CLOCK_MONOTONIC`` runs at its own rate: ``drift_ppm`` fast
(positive) or slow against GPS time, optionally with steps (a VM pause, a
suspend: anything that makes host time jump against GPS time)::

    host_ns = host0_ns + (utc_ns - utc0_ns) * (1 + drift_ppm * 1e-6) + sum(steps before utc_ns)

The receiver's PPS edge sits on the whole UTC second with a Gaussian error
(``jitter_ns``, 1-sigma; SiRF Star II class receivers: about 1 us); the host
sees it after an interrupt latency (uniform 0..``latency_ns``).  Edges can be
paused (the line disconnected): the kernel's assert counter does not advance
while no edges arrive, so ``sequence`` counts edges actually delivered.

In live mode (``replay.sim.live``) the real monotonic clock is the host
clock and the simulated GPS time is derived from it through the same model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from drivers.records import PpsEdge

NS = 1_000_000_000


@dataclass(frozen=True, slots=True)
class ClockStep:
    at_utc_ns: int  # from this UTC time on ...
    step_ns: int  # ... host time is this much later (positive) or earlier


@dataclass(frozen=True, slots=True)
class HostClock:
    """Mapping between simulated GPS-locked UTC and the host's monotonic clock."""

    utc0_ns: int
    host0_ns: int = 1_000 * NS  # monotonic time at utc0 (1000 s after boot)
    drift_ppm: float = 50.0  # host clock fast by this much against GPS time
    steps: tuple[ClockStep, ...] = ()

    def host_ns(self, utc_ns: int) -> int:
        """Host monotonic time at UTC time ``utc_ns``."""
        dt = utc_ns - self.utc0_ns
        host = self.host0_ns + dt + round(dt * self.drift_ppm * 1e-6)
        for step in self.steps:
            if utc_ns >= step.at_utc_ns:
                host += step.step_ns
        return host

    def host_ns_array(self, utc_ns: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        dt = utc_ns - self.utc0_ns
        host = self.host0_ns + dt + np.round(dt * (self.drift_ppm * 1e-6)).astype(np.int64)
        for step in self.steps:
            host = host + np.where(utc_ns >= step.at_utc_ns, step.step_ns, 0)
        out: npt.NDArray[np.int64] = host.astype(np.int64)
        return out

    def utc_ns(self, host_ns: int) -> int:
        """UTC time at host time ``host_ns`` (inverse of :meth:`host_ns`)."""
        rate = 1.0 + self.drift_ppm * 1e-6
        utc = self.utc0_ns + round((host_ns - self.host0_ns) / rate)
        for _ in range(3):  # steps make the inverse piecewise: settle by fixed point
            shift = sum(s.step_ns for s in self.steps if utc >= s.at_utc_ns)
            utc = self.utc0_ns + round((host_ns - self.host0_ns - shift) / rate)
        return utc


@dataclass(frozen=True, slots=True)
class PpsModel:
    jitter_ns: float = 1_000.0  # 1-sigma of the receiver's edge against the true second
    latency_ns: int = 5_000  # host interrupt latency, uniform 0..latency_ns
    pauses: tuple[tuple[float, float], ...] = ()  # (start_s, end_s) from the drive's start


def pps_edges(
    clock: HostClock,
    start_utc_ns: int,
    end_utc_ns: int,
    model: PpsModel,
    rng: np.random.Generator,
    *,
    source: str = "sim",
    first_sequence: int = 1,
) -> list[PpsEdge]:
    """The PPS edges the host would see for every whole UTC second in [start, end]."""
    first = -(-start_utc_ns // NS) * NS
    seconds = np.arange(first, end_utc_ns + 1, NS, dtype=np.int64)
    jitter = rng.normal(0.0, model.jitter_ns, len(seconds))
    latency = rng.uniform(0.0, model.latency_ns, len(seconds))
    edges: list[PpsEdge] = []
    sequence = first_sequence
    for utc, j, lat in zip(seconds.tolist(), jitter.tolist(), latency.tolist(), strict=True):
        t_s = (utc - start_utc_ns) / NS
        if _in_any(t_s, model.pauses):
            continue
        edges.append(
            PpsEdge(
                host_ns=clock.host_ns(utc + round(j)) + round(lat), sequence=sequence, source=source
            )
        )
        sequence += 1
    return edges


def _in_any(t_s: float, intervals: Sequence[tuple[float, float]]) -> bool:
    return any(a <= t_s < b for a, b in intervals)
