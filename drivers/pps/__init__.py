"""PPS sources: kernel RFC 2783 (``kernel.py``), serial DCD (``dcd.py``), simulated (``sim.py``).

All three are async iterators of :class:`~drivers.records.PpsEdge` with
``close()`` (:class:`drivers.pps.source.PpsSource`); :class:`~drivers.pps.tracker.PpsTracker`
flags missed and duplicate edges.  :func:`open_source` builds one from a
configuration string.
"""

from __future__ import annotations

from drivers.pps.dcd import DcdPpsSource
from drivers.pps.kernel import KernelPpsSource
from drivers.pps.sim import SimPpsSource
from drivers.pps.source import PpsSource


def open_source(spec: str) -> PpsSource:
    """``"kernel:/dev/pps0"``, ``"dcd:/dev/ttyUSB0"`` (``dcd-low:`` for an inverted line),
    or ``"sim:/run/memsnav/pps.sock"``."""
    kind, sep, path = spec.partition(":")
    if not sep or not path:
        raise ValueError(f"PPS source {spec!r}: expected KIND:PATH (kernel, dcd, dcd-low, sim)")
    if kind == "kernel":
        return KernelPpsSource(path)
    if kind in ("dcd", "dcd-low"):
        return DcdPpsSource(path, "low" if kind == "dcd-low" else "high")
    if kind == "sim":
        return SimPpsSource(path)
    raise ValueError(f"PPS source {spec!r}: unknown kind {kind!r} (kernel, dcd, dcd-low, sim)")


__all__ = ["DcdPpsSource", "KernelPpsSource", "PpsSource", "SimPpsSource", "open_source"]
