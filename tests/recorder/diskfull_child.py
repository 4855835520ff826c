"""Child of the disk-full test: records under a real file-size limit (RLIMIT_FSIZE).

Writes beyond the limit fail with EFBIG, as on a full disk.  The child goes on
"running the daemon" after the error, then prints one JSON line: the status
events (with their monotonic times), the recorder's summary, and what it logged.
"""

from __future__ import annotations

import json
import resource
import signal
import sys
import time
from typing import Any

from recorder.config import RecorderConfig
from recorder.writer import Recorder, write_item
from tests.recorder.samples import kill_item

RATE_HZ = 1000
DURATION_S = 2.5


def main(directory: str, limit: int, fallback: str | None) -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write then fails with EFBIG
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    statuses: list[dict[str, Any]] = []

    def on_status(status: dict[str, Any]) -> None:
        statuses.append({**status, "mono_ns": time.monotonic_ns()})

    config = RecorderConfig(
        directory=directory,
        fallback_directory=fallback,
        min_free_mb=0,
        flush_interval_s=0.05,
        rotate_duration_s=0,
        rotate_size_mb=0,
    )
    rec = Recorder(config, on_status=on_status)
    logged = []
    start = time.monotonic()
    i = 0
    while time.monotonic() - start < DURATION_S:
        arrival = time.monotonic_ns()
        item = kill_item(i, arrival)
        write_item(rec, item)
        logged.append((i, arrival))
        i += 1
        delay = start + i / RATE_HZ - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    busy = sum(k * k for k in range(100_000))  # the rest of the daemon still works
    summary = rec.close()
    print(json.dumps({"statuses": statuses, "summary": summary, "logged": logged, "busy": busy}))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3] if len(sys.argv) > 3 else None)
