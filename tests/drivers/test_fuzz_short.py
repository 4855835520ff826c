"""A short, seeded run of bench/bench_fuzz.py, and a replay of every saved fuzz input."""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest

from bench import bench_fuzz
from drivers import registry

CORPUS = Path(__file__).parent / "fuzz_corpus"
SAVED = sorted(p for p in CORPUS.iterdir() if p.suffix in (".bin", ".toml"))


def test_short_seeded_fuzz_run_has_no_uncaught_exception(tmp_path: Path) -> None:
    outcomes = bench_fuzz.run(per_target=1500, seed=7, config_count=200, corpus=tmp_path)
    assert {o.target for o in outcomes} >= {f"framer:{p}" for p in registry.PROTOCOLS}
    assert sum(o.inputs for o in outcomes) >= 1500 * len(registry.PROTOCOLS)
    assert [c for o in outcomes for c in o.crashes] == []
    assert not list(tmp_path.iterdir())


def test_mutations_are_seeded() -> None:
    import random

    streams = bench_fuzz.valid_streams()
    a = bench_fuzz.mutate(random.Random(1), streams["nmea"], [streams["sirf"]])
    b = bench_fuzz.mutate(random.Random(1), streams["nmea"], [streams["sirf"]])
    assert a == b != streams["nmea"]


@pytest.mark.parametrize("path", SAVED, ids=[p.name for p in SAVED])
def test_saved_input_replays_without_exception(path: Path) -> None:
    target = path.name.split("-", 1)[0]
    data = path.read_bytes()
    if target == "config":
        from daemon.config import parse_config
        from drivers.tables import ConfigError

        with contextlib.suppress(ConfigError):  # its documented answer to a bad file
            parse_config(data.decode("utf-8", "replace"))
        return
    assert target in registry.PROTOCOLS, f"{path.name}: name it <protocol>-..."
    for cuts in ([], [1], list(range(0, len(data), 3))):
        bench_fuzz.feed_framer(target, data, cuts)
