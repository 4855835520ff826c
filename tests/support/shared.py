"""Where the project's shared data lives: $MEMSNAV_SHARED, else <repo>/../shared."""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def shared_dir() -> Path:
    env = os.environ.get("MEMSNAV_SHARED")
    path = Path(env) if env else REPO.parent / "shared"
    if not path.is_dir():
        raise FileNotFoundError(
            f"shared data not found at {path}: set MEMSNAV_SHARED to the folder that holds "
            "corpus/ and datasets/"
        )
    return path


def gpsd_corpus() -> Path:
    return shared_dir() / "corpus" / "gpsd"


def drive0708() -> Path:
    return shared_dir() / "datasets" / "drive0708-part1"
