"""The soak's fault schedule: seeded, one fault at a time, every kind when there is room."""

from __future__ import annotations

import itertools

from bench.soak.schedule import KINDS, SLOT_S, kill_at_s, make_schedule

BAUDS = {"imu": 38_400, "gps": 4_800, "compass": 19_200}


def test_same_seed_same_schedule_other_seed_other() -> None:
    assert make_schedule(360, 1, BAUDS) == make_schedule(360, 1, BAUDS)
    assert make_schedule(360, 1, BAUDS) != make_schedule(360, 2, BAUDS)


def test_faults_never_overlap_and_end_before_the_kill() -> None:
    for seed in range(20):
        faults = make_schedule(360, seed, BAUDS)
        assert len(faults) >= 30
        assert {f.kind for f in faults} == set(KINDS)
        for a, b in itertools.pairwise(faults):
            assert a.end_s + 2.0 <= b.start_s
            if a.kind == "unplug":  # its window lasts until 1.5 s after the replug
                assert a.end_s + 1.5 + 1.0 < b.start_s
        assert faults[-1].end_s < kill_at_s(360) - 2.0
        for f in faults:
            if f.kind == "wrong-baud":
                assert f.rx_baud != BAUDS[f.device]
            assert f.duration_s <= SLOT_S - 3.0


def test_the_short_soak_has_room_for_every_kind() -> None:
    assert {f.kind for f in make_schedule(96, 2, BAUDS)} == set(KINDS)
