"""Ctrl-C during `memsnav demo`: exit 130 and a summary.json that is strict JSON."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _no_constants(name: str) -> None:
    raise AssertionError(f"summary.json holds {name}: not JSON")


@pytest.mark.slow
def test_ctrl_c_of_a_demo_leaves_strict_json(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    # SIGINT back to its default (a background job inherits it ignored), then the demo
    command = ["-m", "memsnav", "demo", "--no-mqtt", "--duration", "30", "-o", str(out)]
    with_ctrl_c = (
        "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
        f"os.execv(sys.executable, [sys.executable, *{command!r}])"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", with_ctrl_c],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        process_group=0,
    )
    assert proc.stdout is not None
    deadline = time.monotonic() + 90
    for line in proc.stdout:  # interrupt once the daemon runs, before any pose
        if "at real pace" in line or time.monotonic() > deadline:
            break
    time.sleep(2.0)  # the daemon's own SIGINT handler is in place (it stops cleanly)
    os.killpg(proc.pid, signal.SIGINT)
    rest, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, rest + err
    assert "Traceback" not in err, err
    summary = json.loads((out / "summary.json").read_text(), parse_constant=_no_constants)
    assert summary["interrupted"] is True
