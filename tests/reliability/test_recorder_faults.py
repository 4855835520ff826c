"""The recorder heals: disk full, directory read-only, directory deleted, fallback in use.

Each scenario is one run of :mod:`bench.soak.recorder_faults`: the real
``memsnav run`` reads the simulated vehicle on pseudo-terminals at real pace and
records onto a tmpfs mounted for the run (root, in a mount namespace of its own);
a fault is made for 5 s, then undone.  No SIGHUP is sent and the daemon is not
restarted: recording must come back by itself within 2 s of the fault's end
(seen from outside: a file in the main directory is new or grows), the status
line systemd shows must say whether it records, and every sample the simulator
sent must be in a file or counted as dropped with its reason.  Two run side by
side (about a minute in all).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from bench.soak.recorder_faults import SAMPLE_TOPICS, SCENARIOS

REPO = Path(__file__).resolve().parents[2]
RESUME_LIMIT_S = 2.0

pytestmark = [pytest.mark.slow, pytest.mark.timeout(700)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    base = tmp_path_factory.mktemp("faults")
    out = {}
    for pair in (SCENARIOS[:2], SCENARIOS[2:]):  # two daemons at a time: a shared machine
        procs = {}
        for scenario in pair:
            args = [sys.executable, "-m", "bench.soak.recorder_faults", scenario]
            procs[scenario] = subprocess.Popen(
                [*args, str(base / scenario)],
                cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )  # fmt: skip
        for scenario, proc in procs.items():
            stdout, stderr = proc.communicate(timeout=300)
            assert proc.returncode == 0, stderr[-3000:]
            out[scenario] = json.loads(stdout.splitlines()[-1])
    return out


def _ran_cleanly(run: dict[str, Any]) -> None:
    assert run["returncode"] == 0 and run["sim_error"] is None, run["log"]
    assert not any(run["never_written"].values())
    assert "Traceback" not in run["log"], run["log"]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_recording_resumes_by_itself_within_2_s(
    runs: dict[str, dict[str, Any]], scenario: str
) -> None:
    run = runs[scenario]
    _ran_cleanly(run)
    assert run["resumed_s"] is not None and run["resumed_s"] <= RESUME_LIMIT_S, run["resumed_s"]
    recording = run["recording"]
    assert recording["state"] == "closed" and recording["internal_errors"] == 0
    if scenario == "fallback":
        assert recording["resumed"] == 0 and recording["not_recording_s"] < 0.5
    else:
        assert recording["resumed"] == 1
        assert 3.0 < recording["not_recording_s"] < run["fault_s"] + RESUME_LIMIT_S


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_the_status_line_tells_recording_from_not_recording(
    runs: dict[str, dict[str, Any]], scenario: str
) -> None:
    run = runs[scenario]
    lines = [(t, line) for t, line in run["statuses"] if line.startswith(("running,", "degraded,"))]
    # the immutable directory bites at the next rotation (every 2 s, at a flush: 0.5 s)
    bites_s = 2.6 if scenario == "read-only" else 1.0
    during = [line for t, line in lines if bites_s <= t <= run["fault_s"]]
    after = [line for t, line in lines if t >= run["fault_s"] + RESUME_LIMIT_S]
    before = [line for t, line in lines if t < 0]
    assert before and during and after
    assert all(", recording," in line for line in before)
    if scenario == "fallback":
        assert all(", recording (fallback)," in line for line in during), during
    else:
        assert all(", NOT RECORDING (retrying: " in line for line in during), during
    assert all(", recording," in line for line in after), after


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_sample_recorded_or_counted_as_dropped(
    runs: dict[str, dict[str, Any]], scenario: str
) -> None:
    run = runs[scenario]
    counts = run["read_back"]["counts"]
    dropped = run["recording"]["dropped_by_topic"]
    for device, topic in SAMPLE_TOPICS.items():
        accounted = counts.get(topic, 0) + dropped.get(topic, 0)
        if device == "gps":
            # the simulator counts an epoch once all its sentences are out: the one the
            # devices' stop cut may have given the daemon its fix already
            assert run["sent"][device] <= accounted <= run["sent"][device] + 1, (topic, run)
        else:
            assert accounted == run["sent"][device], (topic, counts, dropped, run["sent"])
    recording = run["recording"]
    by_reason = (
        recording["dropped_queue_full"]
        + recording["dropped_not_recording"]
        + recording["lost_at_write_error"]
    )
    assert by_reason == sum(dropped.values()) == recording["dropped"]


def test_what_each_fault_cost_is_counted_by_its_reason(runs: dict[str, dict[str, Any]]) -> None:
    full = runs["disk-full"]["recording"]
    # a 300-item queue overflowed while the disk was full: counted as not recording (a
    # few more while the backlog drained into the new file: queue full)
    assert full["dropped_not_recording"] > 100
    assert full["dropped_queue_full"] < full["dropped_not_recording"] // 10
    assert any("No space left on device" in e for e in full["errors"])
    read_only = runs["read-only"]["recording"]
    # the immutable directory only refused new files: the queue held the outage
    assert read_only["dropped"] == 0
    assert any("Operation not permitted" in e for e in read_only["errors"])
    deleted = runs["deleted"]["recording"]
    assert deleted["lost_at_write_error"] > 0
    assert any("was deleted while recording" in e for e in deleted["errors"])
    fallback = runs["fallback"]
    assert fallback["recording"]["dropped_not_recording"] == 0
    on_fallback = [f for f in fallback["read_back"]["files"] if "/disk2/fallback/" in f["path"]]
    assert on_fallback and all(f["finished"] and f["messages"] > 100 for f in on_fallback)
    last = fallback["read_back"]["files"]
    assert "/disk/rec/" in max(last, key=lambda f: f["path"].rsplit("-", 1)[1])["path"]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_log_time_never_goes_back_on_any_channel(
    runs: dict[str, dict[str, Any]], scenario: str
) -> None:
    """Read by the official mcap reader in file order; the runs go through PPS lock, and
    "deleted" through a step of the host clock against GPS time too (issue 17)."""
    read_back = runs[scenario]["read_back"]
    assert read_back["counts"].get("/imu/imu", 0) > 100
    assert read_back["log_time_backwards"] == {}
    assert any("PPS_LOCKED" in line for _, line in runs[scenario]["statuses"])
