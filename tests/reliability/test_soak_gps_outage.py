"""Regression (issue 17): the short soak's "gps: 1 holes in the device's numbering".

Not a lost sample, and not a flaky count either: the simulator switched a GPS
outage on or off in the middle of a receiver cycle (whenever the injector's call
came, a wall-clock moment: hence only now and then, more often on a loaded
machine).  The half of the normal cycle already sent and the whole no-fix cycle
with the same time then reached the daemon, which read them, as it should, as
two cycles (one fix too many: a hole in the numbering, no loss) or, at the
outage's end, as none (one too few).  Now the simulator decides at a cycle's
first chunk, so a cycle is all fix or all no-fix, as a receiver sends it.

Here the outage is made to end inside a cycle's bytes (before the fix: a fix too few).
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import serial

from bench.soak.recorder_faults import fault_streams
from drivers.records import GpsFix
from drivers.registry import make_decoder, make_framer
from replay.sim.live import LiveSimulator

SPEED = 20.0
CYCLE = 10  # the outage ends inside this cycle's bytes


def test_a_gps_outage_switches_whole_cycles_only(tmp_path: Path) -> None:
    streams = fault_streams(seed=3, clock_step=False)
    gps = streams.streams["gps"]
    ends = [i for i, n in enumerate(gps.chunk_samples) if n]
    first, last = ends[CYCLE - 1] + 1, ends[CYCLE]  # the chunks of cycle CYCLE
    assert last - first >= 2, "the cycle must span chunks"
    with LiveSimulator(streams, port_dir=tmp_path, speed=SPEED, start_delay_s=0.2) as sim:
        port = serial.Serial(sim.ports["gps"], gps.spec.baud, timeout=0)
        sim.start()
        data = bytearray()
        deadline = time.monotonic() + 3.0
        started = False
        while time.monotonic() < deadline:
            data += port.read(65536)
            if not started and sim.sent["gps"] >= 4:  # the receiver's date is known by now
                started = True  # from now (wherever that falls) to the middle of the
                # cycle's bytes: what gps_outage sets
                sim._outage_until_sim_ns = gps.chunks[(first + last) // 2].arrival_ns
            time.sleep(0.01)
        sim.stop()
        data += port.read(65536)
        port.close()
        sent = sim.sent["gps"]
    framer, decoder = make_framer("nmea"), make_decoder("nmea")
    times = []
    for frame in framer.feed(bytes(data), 0):
        times += [r.time_utc_ns for r in decoder.decode(frame) if isinstance(r, GpsFix)]
    assert sent > CYCLE + 5 and len(times) >= sent - 1  # the stop may cut the last one
    assert all(t is not None for t in times)
    steps = {b - a for a, b in itertools.pairwise(times)}  # type: ignore[operator]
    assert steps == {1_000_000_000}, sorted(steps)
