"""Missed and duplicate PPS edges, detected by sequence number and by timing.

Each source numbers its assert edges (the kernel's ``assert_sequence``, the
DCD interrupt counter, the simulator's counter).  The tracker compares each
edge with the last accepted one:

* the same sequence again (a re-fetch with nothing new), or an edge closer
  than ``min_interval`` to the last -> ``DUPLICATE`` (dropped);
* a sequence that went backwards -> ``RESTART`` (the source was reopened or
  the counter wrapped; the edge starts a new run);
* a sequence step of ``n > 1``, or an interval of about ``n`` periods ->
  ``MISSED`` with ``missed = n - 1`` (the larger of the two estimates, so a
  source that does not count lost edges is still caught by the clock);
* an interval that is no whole number of periods -> ``BAD_INTERVAL`` (a
  glitch or a wrong edge; accepted by sequence, flagged for the timebase).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from drivers.records import PpsEdge

SEQUENCE_MODULUS = 1 << 32  # the kernel's assert_sequence is a __u32


class EdgeStatus(enum.StrEnum):
    FIRST = "first"
    OK = "ok"
    MISSED = "missed"
    DUPLICATE = "duplicate"
    RESTART = "restart"
    BAD_INTERVAL = "bad-interval"


@dataclass(frozen=True, slots=True)
class EdgeCheck:
    edge: PpsEdge
    status: EdgeStatus
    missed: int = 0  # edges lost between the previous accepted edge and this one
    interval_ns: int | None = None  # host time since the previous accepted edge


@dataclass(slots=True)
class PpsTracker:
    period_ns: int = 1_000_000_000
    tolerance_ns: int = 100_000_000  # host jitter allowed around whole periods
    min_interval_ns: int = 100_000_000  # closer than this to the last edge: a duplicate
    counts: dict[str, int] = field(default_factory=lambda: {s.value: 0 for s in EdgeStatus})
    missed_total: int = 0
    _last_ns: int | None = None  # host time of the last accepted edge
    _last_sequence: int = 0  # last sequence seen (a bounce consumes its number too)

    def observe(self, edge: PpsEdge) -> EdgeCheck:
        check = self._classify(edge)
        self.counts[check.status.value] += 1
        self.missed_total += check.missed
        self._last_sequence = edge.sequence
        if check.status is not EdgeStatus.DUPLICATE:
            self._last_ns = edge.host_ns
        return check

    def _classify(self, edge: PpsEdge) -> EdgeCheck:
        if self._last_ns is None:
            return EdgeCheck(edge, EdgeStatus.FIRST)
        interval = edge.host_ns - self._last_ns
        step = (edge.sequence - self._last_sequence) % SEQUENCE_MODULUS
        if step == 0 or interval < self.min_interval_ns:
            return EdgeCheck(edge, EdgeStatus.DUPLICATE, interval_ns=interval)
        if step > SEQUENCE_MODULUS // 2:  # went backwards
            return EdgeCheck(edge, EdgeStatus.RESTART, interval_ns=interval)
        periods = round(interval / self.period_ns)
        off_grid = abs(interval - periods * self.period_ns) > self.tolerance_ns
        # off the grid, the clock says nothing about lost edges: trust the sequence only
        lost = step - 1 if off_grid else max(step, periods) - 1
        if lost > 0:
            return EdgeCheck(edge, EdgeStatus.MISSED, missed=lost, interval_ns=interval)
        if off_grid or periods == 0:
            return EdgeCheck(edge, EdgeStatus.BAD_INTERVAL, interval_ns=interval)
        return EdgeCheck(edge, EdgeStatus.OK, interval_ns=interval)
