"""The hostile-file corpus (tests/recorder/hostile.py) through every reader.

In process: the good chunks around a bad one are all read, what is skipped is counted,
and nothing raises.  As commands (``memsnav info``, ``recover``, ``export``, ``replay``,
``replay --decoded``, ``evaluate``, each a subprocess): every one ends within 10 s of
CPU time and 300 MB of RSS (its own rusage, from wait4: tests/support/rusage.py), with
at most a line or three on stderr, each naming the file, and never a traceback.  CPU
time, not wall time: on a shared 2-core machine at load 12 the wall clock runs 4 to 6
times the CPU time of a child; a hang shows in both (the wall limit is a hang guard).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import pytest

from recorder.info import summarize
from recorder.mcapscan import McapScan, is_finished
from recorder.reader import ReadReport, read_messages
from recorder.recovery import recover
from tests.recorder import hostile

REPO = Path(__file__).resolve().parents[2]
CPU_LIMIT_S = 10.0
RSS_LIMIT_MB = 300.0
WALL_GUARD_S = 120.0
# files made of the good one with bad records between its chunks: all of it still there
AROUND = [
    "zstd-bomb",
    "zstd-bomb-unfinished",
    "bombs-that-lie",
    "amplified-index",
    "sparse-2gb-record",
    "sparse-2gb-index",
    "sparse-attachments",
]
HOSTILE = [*AROUND, "message-bombs", "garbage-payloads", "garbage-schemas", "deep-schemas"]
CUTS = ["cut-magic", "cut-header", "cut-third", "cut-summary", "cut-footer"]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return hostile.corpus(tmp_path_factory.mktemp("hostile"))


def _counts(path: Path) -> Counter[str]:
    return Counter({c.topic: c.messages for c in summarize(path).channels})


def test_the_good_chunks_around_bad_ones_are_all_read(corpus: dict[str, Path]) -> None:
    good = _counts(corpus["good"])
    assert sum(good.values()) > 200
    for name in AROUND:
        summary = summarize(corpus[name])
        assert _counts(corpus[name]) == good, name
        skipped = summary.skipped_chunks + summary.skipped_records
        assert skipped or summary.summary_error, name  # and it says what it passed over
    # the amplified index is no index of this file: read record by record, counted once
    assert "twice" in str(summarize(corpus["amplified-index"]).summary_error)
    # the tiny-message chunks: one read in full (its messages counted: they are there),
    # the other 299 over the file's decompression budget, skipped and counted
    bombs = summarize(corpus["message-bombs"])
    assert bombs.skipped_chunks == 299
    assert bombs.messages == sum(good.values()) + hostile.LIMITS.chunk_bytes // 31


def test_recovered_copies_keep_every_good_message(corpus: dict[str, Path], tmp_path: Path) -> None:
    good = _counts(corpus["good"])
    for name in AROUND:
        out = tmp_path / f"{name}.mcap"
        report = recover(corpus[name], out)
        assert is_finished(out) and _counts(out) == good, name
        assert report.messages == sum(good.values())


def test_garbage_is_counted_as_undecodable_not_raised(corpus: dict[str, Path]) -> None:
    for name, topic in [
        ("garbage-payloads", "/imu/raw"),
        ("garbage-schemas", "/imu/raw"),
        ("deep-schemas", "/deep/0"),
    ]:
        report = ReadReport(str(corpus[name]))
        read = list(read_messages(corpus[name], report=report))
        assert report.undecodable[topic] > 0, name
        assert name in report.line() and "undecodable" in report.line()
        total = sum(report.undecodable.values()) + len(read)
        assert total == summarize(corpus[name]).messages, name  # each one either way
    report = ReadReport("deep")
    list(read_messages(corpus["deep-schemas"], report=report))
    reasons = report.reasons
    assert "over the limit of 32" in reasons["/deep/0"]  # nested 50 deep
    assert "DecodeError" in reasons["/deep/1"]  # 5000 deep: protobuf refuses it
    assert "/deep/2" in reasons  # a recursive type with a payload 10,000 deep
    assert "over the limit" in reasons["/deep/3"]  # a schema over 1 MiB
    assert "RecursionError" in reasons["/status"]  # JSON 100,000 deep


def test_every_cut_of_a_file_reads_and_recovers(corpus: dict[str, Path], tmp_path: Path) -> None:
    good = _counts(corpus["good"])
    src, out = tmp_path / "cut.mcap", tmp_path / "out.mcap"
    size = corpus["good"].stat().st_size
    for data in hostile.every_cut(corpus["good"], step=max(1, size // 97)):
        src.write_bytes(data)
        counts = _counts(src)
        assert all(counts[t] <= n for t, n in good.items()) and set(counts) <= set(good)
        report = recover(src, out)
        assert report.messages == sum(counts.values()), len(data)
        with open(src, "rb") as f:
            scan = McapScan(f)
            assert sum(1 for _ in scan.messages()) == report.messages


# -- the commands ------------------------------------------------------------------------


@dataclass
class Ran:
    returncode: int
    cpu_s: float
    rss_mb: float
    wall_s: float
    stdout: str
    stderr: str


def run_measured(args: list[str], cwd: Path) -> Ran:
    """``memsnav ARGS`` in a subprocess; its own CPU time and peak RSS from wait4 (which
    include the children it waited for: evaluate's pool workers), measured by
    tests/support/rusage.py."""
    out, err, usage = cwd / "stdout.txt", cwd / "stderr.txt", cwd / "rusage.json"
    started = time.monotonic()
    command = [sys.executable, "-m", "tests.support.rusage", str(usage)]
    command += [sys.executable, "-m", "memsnav", *args]
    with open(out, "wb") as o, open(err, "wb") as e:
        child = subprocess.Popen(command, stdout=o, stderr=e, cwd=REPO)
        try:
            child.wait(timeout=WALL_GUARD_S)
        finally:
            child.kill()
    measured = json.loads(usage.read_text())
    return Ran(
        measured["returncode"],
        measured["cpu_s"],
        measured["max_rss_mb"],
        time.monotonic() - started,
        out.read_text(errors="replace"),
        err.read_text(errors="replace"),
    )


COMMANDS = {
    "info": lambda f, o: ["info", str(f)],
    "recover": lambda f, o: ["recover", str(f), "-o", str(o / "recovered.mcap")],
    "export": lambda f, o: ["export", str(f), "--format", "geojson"],
    "replay": lambda f, o: ["replay", str(f), "-o", str(o / "replayed.mcap")],
    "replay-decoded": lambda f, o: ["replay", str(f), "--decoded", "-o", str(o / "r.mcap")],
    "evaluate": lambda f, o: ["evaluate", str(f), "--quiet", "--workers", "1", "--intervals", "5"],
}
CASES = [(c, n) for n in HOSTILE for c in COMMANDS] + [
    (c, n) for n in CUTS for c in ("info", "recover", "export")
]


@pytest.mark.slow
@pytest.mark.parametrize(("command", "name"), CASES)
def test_every_command_ends_bounded_with_a_line(
    command: str, name: str, corpus: dict[str, Path], tmp_path: Path
) -> None:
    path = corpus[name]
    ran = run_measured(COMMANDS[command](path, tmp_path), tmp_path)
    said = f"{command} {name}: rc {ran.returncode}, stderr {ran.stderr[-2000:]!r}"
    assert ran.cpu_s < CPU_LIMIT_S and ran.wall_s < WALL_GUARD_S, (ran.cpu_s, ran.wall_s, said)
    assert ran.rss_mb < RSS_LIMIT_MB, (ran.rss_mb, said)
    assert "Traceback" not in ran.stderr + ran.stdout, said
    assert ran.returncode in (0, 1, 2), said
    lines = [line for line in ran.stderr.splitlines() if line.strip()]
    assert len(lines) <= 3 and all(path.name in line for line in lines), said
    if ran.returncode not in (0, 1):
        assert lines, said  # a refusal says why
    if name in AROUND and name != "amplified-index" and command in ("export", "replay-decoded"):
        assert any("skipped" in line for line in lines), said  # what was passed over is said
    if name in AROUND and command == "info":
        assert "skipped" in ran.stdout or "not used" in ran.stdout, said
