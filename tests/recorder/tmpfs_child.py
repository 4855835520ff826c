"""Child of the full-disk tests: a recorder on a real 2 MB tmpfs that fills up.

Run in a private mount namespace (``unshare --mount``, as root): it mounts a tmpfs on
``DIR/primary``, records numbered raw chunks there, fills the rest of the tmpfs at 1 s
(another writer on the same disk), and prints one JSON line: the status events, the
summary, and every file of both directories as the official mcap reader sees it.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from drivers.records import RawChunk
from recorder.config import RecorderConfig
from recorder.recovery import recover
from recorder.writer import Recorder

SCENARIOS: dict[str, dict[str, Any]] = {
    # the free-space check finds the disk full: its own finish fails on the full disk
    "low-space": {"min_free_mb": 0.1, "free_space_check_s": 0.1, "rotate_size_mb": 0},
    # a rotation whose finish is the first write to fail (the file fits a write buffer)
    "rotation": {"min_free_mb": 0, "rotate_size_mb": 0.000001, "flush_interval_s": 0.1},
    # a flush fails: what came since the last good one is lost, and counted
    "write-error": {"min_free_mb": 0, "rotate_size_mb": 0, "flush_interval_s": 0.2},
}


def _fill(path: Path) -> None:
    with open(path, "wb", buffering=0) as f:
        try:
            while True:
                f.write(b"\1" * 4096)
        except OSError:
            pass


def _files(directory: Path) -> list[dict[str, Any]]:
    """Each file as the official mcap reader sees it; ``by_topic``: its messages per topic,
    an unfinished file read through a recovered copy (``memsnav recover``'s own code)."""
    out = []
    for path in sorted(directory.glob("*.mcap")):
        info: dict[str, Any] = {"path": str(path), "finished": False, "messages": 0}
        try:
            with open(path, "rb") as f:
                info["messages"] = sum(1 for _ in make_reader(f).iter_messages())
            info["finished"] = True
        except Exception as exc:  # an unfinished file: the official reader refuses it
            info["error"] = f"{type(exc).__name__}: {exc}"
        readable = path
        if not info["finished"]:
            readable = path.with_suffix(".recovered")
            recover(path, readable)
        with open(readable, "rb") as f:
            by_topic = Counter(c.topic for _, c, _ in make_reader(f).iter_messages())
        info["by_topic"] = dict(by_topic)
        out.append(info)
    return out


def main(directory: str, scenario: str) -> None:
    base = Path(directory)
    primary, fallback = base / "primary", base / "fallback"
    primary.mkdir(parents=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(primary)], check=True)
    statuses: list[dict[str, Any]] = []
    config = RecorderConfig(
        directory=str(primary),
        fallback_directory=str(fallback),
        fsync=False,
        rotate_duration_s=0,
        **SCENARIOS[scenario],
    )
    rec = Recorder(config, on_status=statuses.append)
    start, sent, filled = time.monotonic(), 0, False
    while time.monotonic() - start < 2.0:
        if not filled and time.monotonic() - start >= 1.0:
            _fill(primary / "filler")
            filled = True
        rec.write_raw(RawChunk("imu", time.monotonic_ns(), b"%08d" % sent + bytes(40)))
        sent += 1
        time.sleep(0.002)
    summary = rec.close()
    (primary / "filler").unlink()
    files = _files(primary) + _files(fallback)
    print(json.dumps({"statuses": statuses, "summary": summary, "sent": sent, "files": files}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
