"""Batch evaluate and replay on a real Dask cluster: ``dask scheduler`` and two
``dask worker`` processes on loopback give the numbers and the bytes of a run in one
process.  Inputs and outputs as local paths and as ``file://`` URLs."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from memsnav.cli import main
from memsnav.mosquitto import free_port
from replay.batch import Where, join, local_input, local_output, name_of

DASK = Path(sys.executable).with_name("dask")
pytestmark = pytest.mark.slow


def _stop(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=10)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A scheduler and two single-thread workers on free loopback ports."""
    from distributed import Client

    logs = tmp_path_factory.mktemp("dask")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    common = ["--no-dashboard"]
    processes: list[subprocess.Popen[bytes]] = []
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}  # as fleet.md
    worker = ["worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--nworkers", "1"]
    try:
        for name, args in [
            ("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(port)]),
            ("worker0", [*worker, "--death-timeout", "60"]),
            ("worker1", [*worker, "--death-timeout", "60"]),
        ]:
            with open(logs / f"{name}.log", "wb") as log:
                command = [str(DASK), *args, *common]
                processes.append(
                    subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env)
                )
        deadline = time.monotonic() + 120
        while True:  # the scheduler takes a few seconds to listen on a loaded machine
            try:
                with Client(address, timeout="5s") as client:
                    client.wait_for_workers(2, timeout=120)
                    assert len(client.scheduler_info()["workers"]) == 2
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(1)
        yield address
    finally:
        for process in reversed(processes):
            _stop(process)


@pytest.fixture(scope="module")
def drives(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Three short simulated drives (the simulator on the default local cluster)."""
    work = tmp_path_factory.mktemp("drives")
    out = work / "drive.mcap"
    args = ["simulate", "-o", str(out), "--runs", "3", "--duration", "40", "--jobs", "2"]
    assert main(args) == 0
    found = sorted(work.glob("drive-run*.mcap"))
    assert len(found) == 3
    return found


def _evaluate(
    capsys: pytest.CaptureFixture[str], files: list[str], *extra: str
) -> dict[str, object]:
    capsys.readouterr()
    args = ["evaluate", *files, "--models", "paper-gm,full", "--intervals", "1,10", "--json"]
    assert main([*args, *extra]) == 0
    result: dict[str, object] = json.loads(capsys.readouterr().out)
    return result


def test_evaluate_on_a_cluster_gives_the_numbers_of_one_process(
    scheduler: str, drives: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    files = [str(d) for d in drives]
    here = _evaluate(capsys, files, "--workers", "1", "--report", str(tmp_path / "here"))
    urls = [d.as_uri() for d in drives]  # file:// inputs and report
    there = _evaluate(
        capsys, urls, "--scheduler", scheduler, "--report", (tmp_path / "there").as_uri()
    )
    assert here == there  # every number, as JSON floats (repr: all the digits)
    assert len(here["results"]) == 4  # type: ignore[arg-type]
    written = sorted(p.name for p in (tmp_path / "here").iterdir())
    assert "results.json" in written and "table4.txt" in written
    assert written == sorted(p.name for p in (tmp_path / "there").iterdir())
    for name in written:
        here_bytes = (tmp_path / "here" / name).read_bytes()
        assert here_bytes == (tmp_path / "there" / name).read_bytes(), name


def test_batch_replay_on_a_cluster_writes_the_bytes_of_single_replays(
    scheduler: str, drives: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    singles = tmp_path / "single"
    singles.mkdir()
    for drive in drives:
        assert main(["replay", str(drive), "-o", str(singles / drive.name)]) == 0
    capsys.readouterr()
    out = tmp_path / "cluster"
    files = [str(d) for d in drives]
    assert main(["replay", *files, "--output-dir", str(out), "--scheduler", scheduler]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [line["input"] for line in lines] == files  # in the order given
    assert all(line["poses"] > 0 for line in lines)
    for drive in drives:
        assert (out / drive.name).read_bytes() == (singles / drive.name).read_bytes()
    # file:// URLs: the same bytes from the cluster as from this process
    here, there = tmp_path / "here", tmp_path / "there"
    urls = [d.as_uri() for d in drives]
    assert main(["replay", *urls, "--output-dir", here.as_uri(), "--workers", "1"]) == 0
    assert main(["replay", *urls, "--output-dir", there.as_uri(), "--scheduler", scheduler]) == 0
    for drive in drives:
        assert (here / drive.name).read_bytes() == (there / drive.name).read_bytes()


def test_batch_replay_reports_a_bad_file_and_goes_on(
    drives: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    out = tmp_path / "out"
    files = [str(bad), str(drives[0])]
    assert main(["replay", *files, "--output-dir", str(out), "--workers", "2"]) == 2
    captured = capsys.readouterr()
    first, second = (json.loads(line) for line in captured.out.splitlines())
    assert "error" in first and second["poses"] > 0
    assert f"memsnav replay: {bad}:" in captured.err
    assert sorted(p.name for p in out.iterdir()) == [drives[0].name]  # no partial file left


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["a.mcap", "b.mcap", "-o", "x.mcap"], "several recordings need --output-dir"),
        (["a.mcap", "--output-dir", "d", "--speed", "realtime"], "--speed other than max"),
        (["a.mcap", "--output-dir", "d", "-o", "x.mcap"], "-o and --output-dir"),
        (["a.mcap", "a.mcap", "--output-dir", "d"], "have the same name"),
        (["none.mcap", "--output-dir", "d"], "no such file: none.mcap"),
    ],
)
def test_batch_replay_refuses_what_it_cannot_do(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    args: list[str],
    message: str,
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.mcap").write_bytes(b"")
    (tmp_path / "b.mcap").write_bytes(b"")
    assert main(["replay", *args]) == 2
    assert message in capsys.readouterr().err


def test_urls_other_than_files_go_through_local_copies() -> None:
    """memory:// (one process only) stands for an object store: an input is read
    through a local copy with its name, an output uploaded when written."""
    import fsspec

    fs = fsspec.filesystem("memory")
    fs.pipe("/in/drive.mcap", b"recorded bytes")
    with local_input("memory://in/drive.mcap") as copy:
        assert copy.name == "drive.mcap" and copy.read_bytes() == b"recorded bytes"
    assert not copy.exists()
    target = join("memory://out", name_of("memory://in/drive.mcap"))
    with local_output(target) as path:
        path.write_bytes(b"new bytes")
    assert fs.cat("/out/drive.mcap") == b"new bytes"
    with contextlib.suppress(ValueError), local_output("memory://out/failed.mcap") as path:
        path.write_bytes(b"half")
        raise ValueError("the writer failed")
    assert not fs.exists("/out/failed.mcap")  # nothing uploaded of a failed write
    assert Where(workers=8).local_workers(3) == 3
    assert Where("tcp://127.0.0.1:1").local_workers(3) == 0
