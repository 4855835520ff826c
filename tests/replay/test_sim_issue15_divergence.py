"""Issue 15's runaway, reproduced on a simulated drive: ``memsnav simulate`` + evaluate's filter.

``memsnav simulate --scenario misaligned --seed 9``: a consumer 6-axis IMU at 100 Hz with
engine vibration, mounted (-3.0, 4.1, 1.1) deg off and stamped 0.19 s late (neither
told to the filter), on hilly streets with near-stops, cm-level RTK fixes at 4 Hz.  With
GPS updates every 2 or 3 s (``memsnav evaluate --models full --intervals 2,3``) the
``full`` model set runs away after a near-stop: errors of hundreds of metres to kilometres
against fixes of 1 cm sigma (measured on main at e2a7286: 800 m and 1,030 m horizontal
RMS at 2 and 3 s; in memory, without the wire, the same scenario reaches 250 km).

Two more drives of the robustness bench (in memory, no bytes on the wire: the filter's
path is chaotic, so the same seed through ``memsnav simulate`` takes another turn) end in
the issue's ``ValueError: math domain error`` from ``Navigator.pose``.

The checks are the issue's: no exception, no non-finite pose, the divergence rule
(horizontal error above max(50 m, 10 sigma) for more than 10 s) never met, and, since a
fix of 1 cm sigma arrives every 2-3 s, never more than 50 m off.
"""

from __future__ import annotations

import contextlib
import io
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bench.bench_robustness import (
    DIVERGED_M,
    DIVERGED_S,
    DIVERGED_SIGMAS,
    DriveCase,
    check_drive,
    longest_run_s,
)
from memsnav.cli import main as memsnav
from replay.drive import load_drive
from replay.evaluate import run_filter
from replay.metrics import pose_track, position_errors

SCENARIO, SEED = "misaligned", 9


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("issue15") / "misaligned.mcap"
    with contextlib.redirect_stdout(io.StringIO()):
        rc = memsnav(["simulate", "-o", str(path), "--scenario", SCENARIO, "--seed", str(SEED)])
    assert rc == 0
    return path


@pytest.mark.parametrize("interval_s", [2, 3])
def test_full_does_not_run_away_after_a_near_stop(recording: Path, interval_s: int) -> None:
    drive = load_drive(recording)
    config = replace(drive.filter_config, model_set="full")
    poses = run_filter(drive, config, drive.sensor_model, interval_s)
    assert poses
    values = np.array([(p.lat_rad, p.lon_rad, p.sigma_north_m, p.sigma_east_m) for p in poses])
    assert np.all(np.isfinite(values)), "non-finite pose"
    errors = position_errors(pose_track(poses), drive.truth)
    horizontal = np.hypot(errors.north_m, errors.east_m)
    t0 = int(drive.truth.time_ns[0])
    pose_s = np.array([(p.time_ns - t0) / 1e9 for p in poses])
    sigma = np.interp(errors.time_s, pose_s, np.hypot(values[:, 2], values[:, 3]))
    bad = horizontal > np.maximum(DIVERGED_M, DIVERGED_SIGMAS * sigma)
    diverged_s = longest_run_s(np.round(errors.time_s * 1e9).astype(np.int64), bad)
    assert diverged_s <= DIVERGED_S, f"diverged for {diverged_s:.1f} s"
    worst = float(np.max(horizontal))
    assert math.isfinite(worst) and worst <= DIVERGED_M, f"{worst:.0f} m off a 1 cm RTK track"


@pytest.mark.parametrize(("scenario", "seed"), [("multipath", 35), ("gps-rate", 47)])
def test_full_finishes_the_drives_that_raised(scenario: str, seed: int) -> None:
    """Two drives of ``python -m bench robustness`` (in memory, planned 100 s, GPS every
    1 s) on which ``full`` ends in the issue's ``ValueError: math domain error`` from
    ``math.sqrt`` of a variance in ``Navigator.pose`` (measured on main at e2a7286)."""
    verdict = check_drive(DriveCase(scenario, seed, ("full",), 1.0, 100.0))[0]
    assert verdict.exception is None, verdict.exception
    assert verdict.nonfinite == 0
    assert not verdict.diverged, f"diverged for {verdict.diverged_s:.1f} s"
