"""A simulated drive as an MCAP file laid out like one the daemon records in the vehicle.

The device bytes (:mod:`replay.sim.devices`) and PPS edges go, in host-time
order, through the daemon's own pipeline (``daemon.pipeline.Pipeline``, filter
off), whose outputs are written with the recorder's ``FileWriter``, exactly as
the daemon's recorder does: the raw channel of every port, the decoded and
time-stamped records, PPS edges, clock-model states and a status message every
second.  Added on top, what only a simulation has: the truth channel
(``TruthState`` at 20 Hz) and a ``simulation`` metadata record (scenario, seed,
sensor model, clock drift, declination, sample counts per device).  The
daemon configuration matching the simulated devices is stored as the
``config`` metadata record, as the daemon stores its own, so replay and
evaluation read the file with the right ports, latencies and declination.

Log times are the arrival times mapped to UTC through the simulated host
clock (the daemon uses the host's realtime-monotonic offset: the same thing,
without the simulated drift).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterator, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from daemon.config import parse_config
from daemon.pipeline import Pipeline
from drivers.records import PpsEdge, RawChunk, TruthState
from fusion.sensor_model import dumps
from recorder.writer import FileWriter
from replay.runner import CONFIG_METADATA, RecordingOutput
from replay.sim.config import daemon_config_text
from replay.sim.devices import DeviceStreams

STATUS_INTERVAL_NS = 1_000_000_000


def _events(streams: DeviceStreams) -> Iterator[tuple[int, int, object]]:
    """(host_ns, kind order, item): chunks, PPS edges, truth and status ticks, merged."""
    clock = streams.clock
    chunks = ((c.arrival_ns, 1, c) for c in streams.chunks())
    pps = ((e.host_ns, 0, e) for e in streams.drive.pps)
    truth = ((clock.host_ns(t.time_ns), 2, t) for t in streams.drive.truth)
    first = min((c.arrival_ns for s in streams.streams.values() for c in s.chunks[:1]), default=0)
    last = max((c.arrival_ns for s in streams.streams.values() for c in s.chunks[-1:]), default=0)
    ticks = ((t, 3, None) for t in range(first + STATUS_INTERVAL_NS, last + 1, STATUS_INTERVAL_NS))
    yield from heapq.merge(chunks, pps, truth, ticks, key=lambda e: (e[0], e[1]))


def write_drive_mcap(
    path: str | Path,
    streams: DeviceStreams,
    *,
    scenario: str = "paper",
    config_text: str | None = None,
    filter_sensor_model: str = "rga300ca-paper",
    extra_metadata: Mapping[str, Mapping[str, str]] | None = None,
) -> dict[str, Any]:
    """Write ``streams`` (one simulated drive) to ``path``; returns a summary.

    ``filter_sensor_model``: the model the recorded config names for the filter."""
    drive = streams.drive
    text = config_text or daemon_config_text(streams, sensor_model=filter_sensor_model)
    config = parse_config(text, "simulated vehicle")
    config = replace(config, daemon=replace(config.daemon, run_filter=False))
    counts = streams.counts()
    metadata: dict[str, Mapping[str, str]] = {
        "memsnav": {"vehicle": config.daemon.vehicle, "source": "memsnav simulate"},
        CONFIG_METADATA: {"text": text, "source": "memsnav simulate"},
        "simulation": {
            "scenario": scenario,
            "trajectory": drive.trajectory.name,
            "seed": str(drive.seed),
            "duration_s": f"{drive.trajectory.duration_s:.3f}",
            "start_utc_ns": str(drive.trajectory.start_utc_ns),
            "origin_lat_deg": f"{math.degrees(drive.origin_lat_rad):.9f}",
            "origin_lon_deg": f"{math.degrees(drive.origin_lon_rad):.9f}",
            "origin_alt_m": f"{drive.origin_alt_m:.3f}",
            "declination_deg": f"{math.degrees(drive.declination_rad):.6f}",
            "host_clock_drift_ppm": f"{drive.clock.drift_ppm:.3f}",
            "imu_rate_hz": f"{drive.imu_rate_hz:g}",
            "gps_rate_hz": f"{drive.gps_rate_hz:g}",
            "compass_rate_hz": f"{drive.compass_rate_hz:g}",
            "sensor_model_source": drive.sensor_model.meta.get("source", ""),
            **{f"samples_{name}": str(n) for name, n in counts.items()},
            "pps_edges": str(len(drive.pps)),
            **{f"turn_on_bias_{k}": repr(v) for k, v in drive.turn_on_bias.items()},
        },
        "sensor_model": {"text": dumps(drive.sensor_model)},
        **(extra_metadata or {}),
    }
    path = Path(path)
    with path.open("wb") as f:
        writer = FileWriter(f, to_utc=drive.clock.utc_ns, metadata=metadata)
        output = RecordingOutput(writer)  # what replay writes: the recorder's layout
        pipeline = Pipeline(config, [output])
        for host_ns, _, item in _events(streams):
            if isinstance(item, RawChunk):
                pipeline.feed(item.port, item.arrival_ns, item.data)
            elif isinstance(item, PpsEdge):
                pipeline.pps(item)
            elif isinstance(item, TruthState):
                writer.write_truth(item, drive.clock.utc_ns(host_ns))
            else:
                output.status_log_time_ns = drive.clock.utc_ns(host_ns)
                pipeline.status(host_ns)
        summary = pipeline.close()
        writer.finish()
    return {
        "path": str(path),
        "samples": counts,
        "pps_edges": len(drive.pps),
        "truth": len(drive.truth),
        "topics": dict(writer.counts),
        "pipeline": summary,
    }
