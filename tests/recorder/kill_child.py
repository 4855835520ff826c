"""Child of the kill test: records a steady stream until it is SIGKILLed.

Arguments: DIRECTORY ROTATE_S (0: one file).  Prints ``ready`` once recording,
then ``<i> <arrival_ns>`` after each write call (the arrival is host monotonic,
the same clock the parent uses for the kill).
"""

from __future__ import annotations

import sys
import time

from recorder.config import RecorderConfig
from recorder.writer import Recorder, write_item
from tests.recorder.samples import kill_item

RATE_HZ = 400  # above the design rate of all devices and poses together


def main(directory: str, rotate_s: float) -> None:
    config = RecorderConfig(directory=directory, min_free_mb=0, rotate_duration_s=rotate_s)
    rec = Recorder(config)
    out = sys.stdout
    out.write("ready\n")
    out.flush()
    last = 0
    start = time.monotonic()
    i = 0
    while True:
        arrival = max(time.monotonic_ns(), last + 1)
        last = arrival
        item = kill_item(i, arrival)
        write_item(rec, item)
        out.write(f"{i} {arrival}\n")
        out.flush()
        i += 1
        delay = start + i / RATE_HZ - time.monotonic()
        if delay > 0:
            time.sleep(delay)


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]))
