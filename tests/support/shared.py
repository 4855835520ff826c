"""Where the project's shared data lives: $MEMSNAV_SHARED, else <repo>/../shared.

The data (gpsd's captures, the drive0708 dataset) comes from elsewhere and stays out of
the repository.  A clone without it still passes: every test that needs it is skipped,
all with one reason (pytest's ``-ra`` folds them into one line).  CI (``CI=true``) must
have it, so there a missing folder fails those tests instead of skipping them.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def shared_dir() -> Path:
    """The shared folder; skips the calling test (or module) when it is missing."""
    env = os.environ.get("MEMSNAV_SHARED")
    path = Path(env) if env else REPO.parent / "shared"
    if not (path / "corpus").is_dir() and not (path / "datasets").is_dir():
        why = (
            "shared test data not found (corpus/, datasets/): set MEMSNAV_SHARED to the "
            "folder that holds them"
        )
        if _in_ci():
            pytest.fail(f"{why} (CI=true requires it)", pytrace=False)
        pytest.skip(why, allow_module_level=True)
    return path


def gpsd_corpus() -> Path:
    return _part("corpus", "gpsd")


def drive0708() -> Path:
    return _part("datasets", "drive0708-part1")


def _part(*names: str) -> Path:
    path = shared_dir().joinpath(*names)
    if not path.is_dir():  # a shared folder without this part: the same rule
        why = f"shared test data has no {'/'.join(names)}: set MEMSNAV_SHARED to a full copy"
        if _in_ci():
            pytest.fail(why, pytrace=False)
        pytest.skip(why, allow_module_level=True)
    return path
