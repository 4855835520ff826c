"""The short soak (CI): 16 minutes of driving at x10 = 96 s wall, every fault kind once.

SLOW (about 2 minutes: ``pytest -m slow tests/reliability``).  One run of
:func:`bench.soak.harness.run_soak` (the real ``memsnav run`` subprocess,
ptys, simulated PPS, real mosquitto, SIGKILL + ``memsnav recover`` at the
end), judged by :func:`bench.soak.analysis.judge`; each test below is one
"Must show" item of issue 8.  The full hour is ``python -m bench soak``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.soak.analysis import Verdict, judge
from bench.soak.harness import SoakRun, run_soak
from bench.soak.schedule import KINDS

DURATION_S = 960.0  # simulated: 96 s wall at x10, room for one fault of each kind
SPEED = 10.0
SEED = 2

pytestmark = [pytest.mark.slow, pytest.mark.timeout(290)]


@pytest.fixture(scope="module")
def soak(tmp_path_factory: pytest.TempPathFactory) -> tuple[SoakRun, Verdict]:
    out: Path = tmp_path_factory.mktemp("soak")
    run = run_soak(DURATION_S, SPEED, SEED, out, progress=False)
    return run, judge(run)


def test_every_fault_kind_was_injected(soak: tuple[SoakRun, Verdict]) -> None:
    run, _ = soak
    assert {done.fault.kind for done in run.injected} == set(KINDS)
    assert run.returncode is None, "the daemon exited before the SIGKILL"
    assert run.sim_error is None


def test_zero_samples_lost_outside_disconnect_windows(soak: tuple[SoakRun, Verdict]) -> None:
    run, v = soak
    assert v.lost_outside == dict.fromkeys(v.sent, 0), [p for p in v.pieces if not p.inside]
    assert v.recorded["imu"] > 15_000 and v.recorded["compass"] > 6_000 and v.recorded["gps"] > 800
    # the unplugged device lost something while it was away, and only then
    unplugged = {done.fault.device for done in run.injected if done.fault.kind == "unplug"}
    assert all(v.lost_inside[d] > 0 for d in unplugged)


def test_every_recording_valid_for_both_readers(soak: tuple[SoakRun, Verdict]) -> None:
    run, v = soak
    assert len(v.files) >= 2  # SIGHUP rotated
    assert len(run.recovered) >= 1  # the SIGKILL left the current file unfinished
    for f in v.files:
        assert f.ours_ok, f
        assert f.ts_mode == "indexed" and f.ts_decode_errors == 0, f
        assert f.ts_counts_match and f.finished, f


def test_at_most_1_s_lost_at_the_sigkill(soak: tuple[SoakRun, Verdict]) -> None:
    _, v = soak
    assert all(s <= 1.0 for s in v.kill_lost_s.values()), v.kill_lost_s
    assert all(s <= 1.0 for s in v.kill_gap_s.values()), v.kill_gap_s


def test_rss_growth_under_10_percent_from_minute_5(soak: tuple[SoakRun, Verdict]) -> None:
    _, v = soak
    assert v.rss_growth_pct < 10.0, v.rss_mb


def test_no_uncaught_exception_in_the_daemon_log(soak: tuple[SoakRun, Verdict]) -> None:
    run, v = soak
    assert "started memsnav" in run.log_text  # the log really is the daemon's
    assert v.tracebacks == 0, run.log_text[-3000:]
    assert not v.error_lines, v.error_lines


def test_every_fault_visible_in_the_status_while_it_lasted(soak: tuple[SoakRun, Verdict]) -> None:
    _, v = soak
    hidden = [f for f in v.faults if not f.visible]
    assert not hidden, hidden
    assert v.ok, v.failures
