"""A simulated drive as an MCAP recording: the daemon's layout, plus truth; the CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from daemon.config import parse_config
from drivers.records import CompassReading, GpsFix, ImuSample, PpsEdge, RawChunk, TruthState
from recorder.reader import read_messages
from replay.drive import load_drive
from replay.sim.devices import device_streams
from replay.sim.sensors import simulate_drive
from replay.sim.to_mcap import write_drive_mcap
from replay.sim.trajectory import paper_drive
from replay.source import metadata
from tests.support.mcapjs import channel_counts, read_mcap


def test_drive_to_mcap_holds_every_byte_record_edge_and_the_truth(tmp_path: Path) -> None:
    drive = simulate_drive(paper_drive(8, duration_s=30.0, static_start_s=5.0), seed=8)
    streams = device_streams(drive)
    path = tmp_path / "sim.mcap"
    summary = write_drive_mcap(path, streams)
    raw: dict[str, bytes] = dict.fromkeys(streams.streams, b"")
    kinds: Counter[str] = Counter()
    truth: list[TruthState] = []
    stamped: list[int] = []
    for m in read_messages(path):
        item = m.record
        if isinstance(item, RawChunk):
            raw[item.port] += item.data
            assert m.log_time_ns == drive.clock.utc_ns(item.arrival_ns)
        elif isinstance(item, TruthState):
            truth.append(item)
        elif isinstance(item, ImuSample | GpsFix | CompassReading | PpsEdge):
            kinds[type(item).__name__] += 1
            if isinstance(item, ImuSample) and item.stamp.time_ns is not None:
                stamped.append(item.stamp.time_ns)  # by the daemon's timebase, once locked
    for name, stream in streams.streams.items():
        assert raw[name] == stream.data
    counts = streams.counts()
    assert kinds["ImuSample"] == counts["imu"] == len(drive.imu)
    assert kinds["CompassReading"] == counts["compass"]
    assert kinds["GpsFix"] == counts["gps"]
    assert kinds["PpsEdge"] == len(drive.pps)
    assert truth == drive.truth
    assert summary["samples"] == counts
    # the recording carries the daemon configuration of the simulated devices
    meta = metadata(path)
    config = parse_config(meta["config"]["text"])
    assert set(config.devices) == {"imu", "gps", "compass"}
    assert config.filter.declination_deg == pytest.approx(math.degrees(drive.declination_rad))
    assert meta["simulation"]["seed"] == "8"
    # replay's loader takes it: every IMU sample with a GPS-locked time
    loaded = load_drive(path)
    assert loaded.imu_samples >= counts["imu"] - 40  # all but the first ~2 s, before PPS lock
    # the daemon's timebase on the simulated bytes finds the simulator's measurement times
    sim_times = np.array([s.stamp.time_ns for s in drive.imu], dtype=np.int64)
    assert len(stamped) >= len(drive.imu) - 40
    got = np.array(stamped[40:], dtype=np.int64)
    after = np.clip(np.searchsorted(sim_times, got), 1, len(sim_times) - 1)
    err_us = np.minimum(np.abs(got - sim_times[after]), np.abs(got - sim_times[after - 1])) / 1e3
    assert np.median(err_us) < 100.0 and np.max(err_us) < 1000.0
    # an independent reader (TypeScript @mcap/core) reads the same channels
    report = read_mcap(path)
    js = channel_counts(report)
    assert js["/imu/raw"] == len(streams.streams["imu"].chunks)
    assert js["/truth"] == len(drive.truth)


def test_memsnav_simulate_runs_name_their_files(tmp_path: Path) -> None:
    out = tmp_path / "paper.mcap"
    proc = subprocess.run(
        [sys.executable, "-m", "memsnav", "simulate", "-o", str(out), "--runs", "2",
         "--seed", "3", "--scenario", "static", "--duration", "20", "--jobs", "2", "--json"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["seed"] for r in lines] == [3, 4]
    assert [Path(r["path"]).name for r in lines] == ["paper-run01.mcap", "paper-run02.mcap"]
    for r in lines:
        assert Path(r["path"]).stat().st_size > 10_000
        assert r["samples"]["imu"] == pytest.approx(20 * 20, abs=2)
    bad = subprocess.run(
        [sys.executable, "-m", "memsnav", "simulate", "-o", str(out), "--scenario", "nope"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert bad.returncode == 2 and "unknown scenario" in bad.stderr
