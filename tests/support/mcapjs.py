"""Run the independent TypeScript MCAP reader (tests/mcapjs/count.js, @mcap/core from npm).

``./dev setup`` (or ``cd tests/mcapjs && npm ci``) installs its packages; if node or
the packages are missing, the test fails with a message saying so (never a skip).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path
from typing import Any

MCAPJS = Path(__file__).resolve().parents[1] / "mcapjs"
SCRIPT = MCAPJS / "count.js"


def _node() -> str:
    node = shutil.which("node")
    if node is None:
        raise RuntimeError("node is not installed: run ./dev setup (installs nodejs and npm)")
    if not (MCAPJS / "node_modules" / "@mcap" / "core").is_dir():
        raise RuntimeError(
            f"npm packages missing in {MCAPJS}: run ./dev setup (or: cd tests/mcapjs && npm ci)"
        )
    return node


def read_mcap(path: str | Path, timeout_s: float = 60.0) -> dict[str, Any]:
    """The reader's JSON report of ``path`` (mode, per-channel counts, decode errors, ...)."""
    proc = subprocess.run(
        [_node(), str(SCRIPT), str(path)],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"count.js failed on {path} ({proc.returncode}): {proc.stderr}")
    result: dict[str, Any] = json.loads(proc.stdout)
    return result


def channel_counts(report: dict[str, Any]) -> dict[str, int]:
    return {topic: c["messages"] for topic, c in report["channels"].items()}
