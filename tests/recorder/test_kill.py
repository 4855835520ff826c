"""Kill test: SIGKILL a recording process at random moments; after recovery, every message
logged more than 1 s before the kill is present and identical."""

from __future__ import annotations

import os
import queue
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from memsnav.cli import main as memsnav
from recorder.mcapscan import is_finished
from tests.recorder.helpers import assert_independent_reader_agrees_all, key_of, primary_items
from tests.recorder.samples import kill_item

REPO = Path(__file__).resolve().parents[2]
LOSS_WINDOW_NS = 1_000_000_000


def _run_child_and_kill(
    directory: Path, after_s: float, rotate_s: float
) -> tuple[list[tuple[int, int]], int]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.recorder.kill_child", str(directory), str(rotate_s)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    assert proc.stdout is not None
    lines: queue.Queue[str] = queue.Queue()

    def pump() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.put(line)

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    assert lines.get(timeout=20) == "ready\n"
    time.sleep(after_s)
    kill_ns = time.monotonic_ns()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    reader.join(timeout=10)
    logged = []
    while not lines.empty():
        i, arrival = lines.get().split()
        logged.append((int(i), int(arrival)))
    return logged, kill_ns


@pytest.mark.slow
@pytest.mark.parametrize(("seed", "rotate_s"), [(1, 1.0), (2, 1.0), (3, 0.0)])
def test_sigkill_loses_at_most_one_second(tmp_path: Path, seed: int, rotate_s: float) -> None:
    after_s = random.Random(seed).uniform(1.3, 3.7)
    logged, kill_ns = _run_child_and_kill(tmp_path, after_s, rotate_s)
    assert len(logged) > 300  # the child really was recording
    files = sorted(tmp_path.glob("*.mcap"))
    # rotated each second (the last file cut by the kill), or one file of many chunks
    assert len(files) >= 2 if rotate_s else len(files) == 1
    unfinished = [f for f in files if not is_finished(f)]
    assert len(unfinished) == 1 and unfinished[0] == files[-1]
    assert memsnav(["recover", str(unfinished[0]), "--in-place"]) == 0
    assert all(is_finished(f) for f in files)

    recorded = {key_of(item): item for f in files for item in primary_items(f)}
    expected = {}
    for i, arrival in logged:
        item = kill_item(i, arrival)
        expected[key_of(item)] = (arrival, item)
    # nothing recorded that was not written, and every recorded item identical
    assert set(recorded) <= set(expected)
    for key, item in recorded.items():
        assert item == expected[key][1]
    old_enough = {k for k, (arrival, _) in expected.items() if arrival < kill_ns - LOSS_WINDOW_NS}
    missing = old_enough - set(recorded)
    assert not missing, f"{len(missing)} messages logged > 1 s before the kill were lost"
    # the independent reader agrees on every file: rotated, and recovered
    assert_independent_reader_agrees_all(files)
