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
    return read_mcaps([path], timeout_s)[0]


def read_mcaps(
    paths: list[str | Path] | list[Path] | list[str], timeout_s: float = 60.0
) -> list[dict[str, Any]]:
    """Reports of several files from one node process (saves its start-up time)."""
    proc = subprocess.run(
        [_node(), str(SCRIPT), *map(str, paths)],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"count.js failed on {paths} ({proc.returncode}): {proc.stderr}")
    results: list[dict[str, Any]] = [json.loads(line) for line in proc.stdout.splitlines()]
    if len(results) != len(paths):
        raise RuntimeError(f"count.js printed {len(results)} reports for {len(paths)} files")
    return results


def channel_counts(report: dict[str, Any]) -> dict[str, int]:
    return {topic: c["messages"] for topic, c in report["channels"].items()}
