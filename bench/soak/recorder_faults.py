"""Recorder faults on the real daemon: a full disk, a read-only or vanished directory.

``python -m bench.soak.recorder_faults SCENARIO OUT`` (root: it mounts tmpfs) runs
in a private mount namespace of its own (it re-executes itself under ``unshare
--mount``) and prints one JSON line.  The real ``memsnav run`` reads the
simulated vehicle on pseudo-terminals at real pace (PPS locks meanwhile) and
records onto a small tmpfs mounted here; at FAULT_AT_S a fault is made for
FAULT_S, then undone, and the devices stop at END_S:

- ``disk-full``: the tmpfs filled by another file (writes fail with ENOSPC), then
  the file deleted; a small queue, so part of the outage overflows it.
- ``read-only``: the directory made immutable (``chattr +i``: opening a file fails
  with EPERM; files rotate every 2 s so one is due), then mutable again.
- ``deleted``: the directory deleted with its file, its parent made immutable so it
  cannot be made again, then the directory made again by the "operator".  The
  simulated host clock also steps forward by STEP_S during the drive.
- ``fallback``: as ``disk-full`` with ``fallback_directory`` on a second tmpfs (another
  filesystem): recording goes on there and comes back to the main one.

Observed from outside, never from the daemon's own word: every 20 ms the harness
lists the recording directories; "resumed" is the first moment after the fault
ended that a file there is new or has grown.  The notify socket keeps every
STATUS line with its arrival time (what ``systemctl status`` shows).  After the
SIGTERM, every file is read back (an unfinished one through a recovered copy)
and counted per channel, beside the daemon's final summary (``--summary``).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from recorder.mcapscan import is_finished
from recorder.recovery import recover
from replay.sim.clock import NS, ClockStep, HostClock
from replay.sim.config import daemon_config_text
from replay.sim.devices import DeviceStreams, device_streams
from replay.sim.live import LiveSimulator
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import paper_drive

SCENARIOS = ("disk-full", "read-only", "deleted", "fallback")
FAULT_AT_S = 6.0  # wall seconds after the drive began playing
FAULT_S = 5.0
END_S = FAULT_AT_S + FAULT_S + 6.0  # the devices stop
STEP_AT_S, STEP_S = 14.0, 1.0  # "deleted": the simulated host clock jumps forward
DISK_MB = 8  # each tmpfs
POLL_S = 0.02
SAMPLE_TOPICS = {"imu": "/imu/imu", "gps": "/gps/fix", "compass": "/compass/heading"}


def fault_streams(seed: int, clock_step: bool) -> DeviceStreams:
    """A parking-lot drive at the devices' real rates (played until END_S)."""
    trajectory = paper_drive(seed, duration_s=12.0, static_start_s=5.0, static_end_s=2.0)
    steps: tuple[ClockStep, ...] = ()
    if clock_step:
        at = trajectory.start_utc_ns + round(STEP_AT_S * NS)
        steps = (ClockStep(at, round(STEP_S * NS)),)
    clock = HostClock(utc0_ns=trajectory.start_utc_ns, steps=steps)
    return device_streams(simulate_drive(trajectory, seed=seed, clock=clock))


def fault_config(
    streams: DeviceStreams, sim: LiveSimulator, out: Path, scenario: str, disk: Path
) -> str:
    recorder = [
        f'directory = "{disk / "rec"}"',
        "min_free_mb = 0.5",
        "free_space_check_s = 0.5",
        "fsync = false",
    ]
    if scenario == "disk-full":
        recorder.append("queue_size = 300")  # most of a 5 s outage overflows it
    if scenario == "read-only":
        recorder.append("rotate_duration_s = 2.0")  # a file is due while it lasts
    if scenario == "fallback":
        recorder.append(f'fallback_directory = "{out / "disk2" / "fallback"}"')
    text = daemon_config_text(
        streams,
        port_paths=sim.ports,
        pps_path=str(out / "pps.sock"),
        vehicle="faults",
        extra="[mqtt]\nenabled = false\n[recorder]\n" + "\n".join(recorder) + "\n",
    )
    text = text.replace(
        "[daemon]\n", f'[daemon]\nstatus_interval_s = 0.25\nlog_file = "{out / "memsnav.log"}"\n'
    )
    return text + "\n[timebase]\npps_tolerance_us = 5000.0\n"  # a busy machine's PPS thread


def _mount_tmpfs(path: Path) -> None:
    path.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={DISK_MB}m", "tmpfs", str(path)], check=True
    )


def _fill(path: Path) -> None:
    """Fill the filesystem of ``path`` to the last byte (another writer on the disk)."""
    with open(path, "wb", buffering=0) as f:
        for size in (1 << 16, 4096, 512, 1):
            try:
                while True:
                    f.write(b"\1" * size)
            except OSError:
                continue


def _chattr(flag: str, path: Path) -> None:
    subprocess.run(["chattr", flag, str(path)], check=True)


class Watcher:
    """Lists the recording directories every POLL_S: when did a file last appear or grow."""

    def __init__(self, directories: list[Path]) -> None:
        self.directories = directories
        self.changes: list[tuple[int, str]] = []  # (monotonic ns, path) of growth
        self._sizes: dict[str, int] = {}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        while not self.stop.is_set():
            now = time.monotonic_ns()
            for directory in self.directories:
                try:
                    entries = list(os.scandir(directory))
                except OSError:
                    continue
                for entry in entries:
                    if not entry.name.endswith(".mcap"):
                        continue
                    try:
                        size = entry.stat().st_size
                    except OSError:
                        continue
                    if size > self._sizes.get(entry.path, 0):
                        self._sizes[entry.path] = size
                        self.changes.append((now, entry.path))
            self.stop.wait(POLL_S)

    def first_growth_after(self, t_ns: int, under: Path | None = None) -> float | None:
        for when, path in self.changes:
            if when >= t_ns and (under is None or path.startswith(str(under))):
                return (when - t_ns) / NS
        return None


def _notify_listener(path: Path) -> tuple[list[tuple[int, str]], threading.Event]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(0.1)
    lines: list[tuple[int, str]] = []
    stop = threading.Event()

    def loop() -> None:
        with sock:
            while not stop.is_set():
                try:
                    lines.append((time.monotonic_ns(), sock.recv(4096).decode()))
                except TimeoutError:
                    continue

    threading.Thread(target=loop, daemon=True).start()
    return lines, stop


def read_back(directories: list[Path], scratch: Path) -> dict[str, Any]:
    """Every file as the official ``mcap`` reader sees it, in file order (an unfinished
    one through a copy made by ``memsnav recover``'s code): messages per channel, and
    per channel how often ``log_time`` went back."""
    counts: Counter[str] = Counter()
    files = []
    backwards: Counter[str] = Counter()
    for directory in directories:
        for path in sorted(directory.glob("*.mcap")):
            finished = is_finished(path)
            readable = path
            if not finished:
                readable = scratch / (path.name + ".recovered")
                recover(path, readable)
            last: dict[str, int] = {}
            n = 0
            with readable.open("rb") as f:
                for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
                    topic = channel.topic
                    counts[topic] += 1
                    n += 1
                    if message.log_time < last.get(topic, 0):
                        backwards[topic] += 1
                    last[topic] = message.log_time
            files.append({"path": str(path), "finished": finished, "messages": n})
    return {"counts": dict(counts), "files": files, "log_time_backwards": dict(backwards)}


def run_scenario(scenario: str, out: Path, seed: int = 3) -> dict[str, Any]:
    """One scenario, in this process's own mount namespace (see main)."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}")
    out.mkdir(parents=True, exist_ok=True)
    disk = out / "disk"
    _mount_tmpfs(disk)
    directories = [disk / "rec"]
    if scenario == "fallback":
        _mount_tmpfs(out / "disk2")
        directories.append(out / "disk2" / "fallback")
    streams = fault_streams(seed, clock_step=scenario == "deleted")
    watcher = Watcher(directories)
    lines, stop_notify = _notify_listener(out / "notify.sock")
    result: dict[str, Any] = {"scenario": scenario}
    with LiveSimulator(streams, port_dir=out, pps_path=out / "pps.sock", start_delay_s=0.3) as sim:
        config = out / "memsnav.toml"
        config.write_text(fault_config(streams, sim, out, scenario, disk))
        env = {**os.environ, "NOTIFY_SOCKET": str(out / "notify.sock"), "WATCHDOG_USEC": "4000000"}
        cmd = [sys.executable, "-m", "memsnav", "run", "--config", str(config)]
        cmd += ["--summary", str(out / "summary.json")]
        with (out / "daemon.stderr").open("wb") as stderr:
            daemon = subprocess.Popen(cmd, env=env, stderr=stderr, stdout=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 120  # a loaded machine takes long to import
            while not any("READY=1" in line for _, line in lines):
                if daemon.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("the daemon did not become ready")
                time.sleep(0.05)
            watcher.thread.start()
            sim.start()
            t0 = time.monotonic_ns()

            def at(seconds: float) -> int:
                time.sleep(max(0.0, (t0 + round(seconds * NS) - time.monotonic_ns()) / NS))
                if daemon.poll() is not None:
                    raise RuntimeError(f"the daemon exited ({daemon.returncode})")
                return time.monotonic_ns()

            start_ns = at(FAULT_AT_S)
            rec = disk / "rec"
            if scenario in ("disk-full", "fallback"):
                _fill(disk / "filler")
            elif scenario == "read-only":
                _chattr("+i", rec)
            else:
                subprocess.run(["rm", "-rf", str(rec)], check=True)
                _chattr("+i", disk)
            at(FAULT_AT_S + FAULT_S)
            if scenario in ("disk-full", "fallback"):
                (disk / "filler").unlink()
            elif scenario == "read-only":
                _chattr("-i", rec)
            else:
                _chattr("-i", disk)
                rec.mkdir(exist_ok=True)
            end_ns = time.monotonic_ns()
            at(END_S)
            sim.stop()
            if sim.error is not None:
                raise RuntimeError(f"the simulator failed: {sim.error!r}")
            time.sleep(1.0)  # the last bytes through the pipeline
            daemon.send_signal(signal.SIGTERM)
            result["returncode"] = daemon.wait(timeout=20)
        finally:
            if daemon.poll() is None:
                daemon.kill()
                daemon.wait()
            watcher.stop.set()
            stop_notify.set()
        result["sent"] = dict(sim.sent)
        result["never_written"] = dict(sim.lost)
        result["sim_error"] = None if sim.error is None else repr(sim.error)
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    result["recording"] = summary.get("recording", {})
    result["fault_s"] = (end_ns - start_ns) / NS
    result["resumed_s"] = watcher.first_growth_after(end_ns, under=directories[0])
    result["statuses"] = [
        ((t - start_ns) / NS, line.split("STATUS=", 1)[1].split("\n", 1)[0])
        for t, line in lines
        if "STATUS=" in line
    ]
    result["read_back"] = read_back(directories, out)
    result["log"] = (out / "daemon.stderr").read_text(errors="replace")[-4000:]
    return result


def main() -> None:
    scenario, out = sys.argv[1], Path(sys.argv[2])
    if os.environ.get("MEMSNAV_FAULTS_NS") != "1":  # into a mount namespace of our own
        env = {**os.environ, "MEMSNAV_FAULTS_NS": "1"}
        args = ["unshare", "--mount", "--propagation", "private", sys.executable, "-m"]
        args += ["bench.soak.recorder_faults", scenario, str(out)]
        sys.exit(subprocess.run(args, env=env, check=False).returncode)
    print(json.dumps(run_scenario(scenario, out)))


if __name__ == "__main__":
    main()
