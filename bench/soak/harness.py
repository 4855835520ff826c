"""Run one soak: the real daemon (``memsnav run``) on simulated ptys, faults on a schedule.

Pieces, all real: :class:`replay.sim.live.LiveSimulator` plays a simulated
drive on pseudo-terminals at ``speed`` times real pace with simulated PPS;
``memsnav run`` is a subprocess reading them with a TOML config written
here; :class:`memsnav.mosquitto.Broker` is the broker; a subscriber thread
keeps every status message with its arrival time; a sampler thread reads the
daemon's RSS and CPU time with psutil once a second.  The main thread plays
the fault schedule (:mod:`bench.soak.schedule`) and takes a snapshot of the
simulator's ``sent`` counters at every boundary of a disconnect window, so
the samples sent inside and outside those windows can be told apart.  At the
end: SIGKILL while the devices stream, then ``memsnav recover`` on every
file the kill left unfinished.  :mod:`bench.soak.analysis` judges the result.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import aiomqtt
import psutil

from bench.soak.schedule import Fault, kill_at_s, make_schedule
from memsnav.mosquitto import Broker, subscribe
from recorder.mcapscan import is_finished
from replay.sim.clock import NS, ClockStep, HostClock
from replay.sim.config import daemon_config_text
from replay.sim.devices import DEFAULT_PORTS, DeviceStreams, device_streams
from replay.sim.live import LiveSimulator
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import paper_drive

VEHICLE = "soak"
STATIC_START_S = 60.0
STATIC_END_S = 10.0
STATUS_INTERVAL_S = 0.5
PPS_TIMEOUT_S = 1.0  # at x10 an edge comes every 0.1 s wall: 1 s without one is a loss
HOST_DRIFT_PPM = 50.0  # the simulated host oscillator (HostClock's default)
NMEA_SIGMA_MS_X1 = 100.0  # the timebase's default NMEA-only sigma, scaled by the pace below
WRONG_BAUD_EVERY_S = 0.25  # wrong-baud bursts this often while the fault lasts


@dataclass
class Snapshot:
    """The simulator's counters at a boundary (monotonic ns)."""

    at_ns: int
    sent: dict[str, int]
    lost: dict[str, int]


@dataclass
class Injected:
    fault: Fault
    start_ns: int = 0  # monotonic, when injected
    end_ns: int = 0  # when undone (= start_ns for instantaneous faults)
    before: Snapshot | None = None  # unplug: right before the close
    after: Snapshot | None = None  # unplug: once the daemon has had time to reopen
    detail: str = ""


@dataclass
class SoakRun:
    duration_s: float
    speed: float
    seed: int
    out: Path
    streams: DeviceStreams
    injected: list[Injected]
    start_ns: int  # playing began (monotonic)
    kill_ns: int
    at_kill: Snapshot
    before_kill: Snapshot  # 1 s before the SIGKILL
    statuses: list[tuple[int, dict[str, Any]]]  # (monotonic ns received, payload)
    resources: list[tuple[int, int, float]]  # (monotonic ns, rss bytes, cpu seconds)
    mcaps: list[Path]
    recovered: list[str]  # the recover command's one-line report per unfinished file
    log_text: str
    returncode: int | None
    sim_error: str | None
    late_ns_max: int
    pps_sent: int
    config_text: str
    reconnect_allowance_s: float
    ready_s: float
    wall_s: float = 0.0
    notes: list[str] = field(default_factory=list)


def build_streams(
    duration_s: float, seed: int, clock_steps: list[tuple[float, float]]
) -> DeviceStreams:
    """A parking-lot drive of ``duration_s`` simulated seconds.

    ``clock_steps``: (host seconds after the start, step seconds): where the host clock
    jumps, on the host's own scale (so on the simulator's wall-clock schedule too: the
    player maps host time to real time), whatever the steps before it did.
    """
    driving = max(30.0, duration_s - STATIC_START_S - STATIC_END_S)
    static_start = min(STATIC_START_S, duration_s / 4)
    trajectory = paper_drive(
        seed, duration_s=driving, static_start_s=static_start, static_end_s=STATIC_END_S
    )
    t0 = trajectory.start_utc_ns
    rate = 1.0 + HOST_DRIFT_PPM * 1e-6
    steps, jumped = [], 0.0
    for at, step in clock_steps:  # host = utc * rate + the steps so far
        steps.append(ClockStep(t0 + round((at - jumped) / rate * NS), round(step * NS)))
        jumped += step
    clock = HostClock(utc0_ns=t0, drift_ppm=HOST_DRIFT_PPM, steps=tuple(steps))
    return device_streams(simulate_drive(trajectory, seed=seed, clock=clock))


def soak_config(streams: DeviceStreams, sim: LiveSimulator, out: Path, broker: Broker) -> str:
    """The daemon's config: the simulated ports, PPS, the broker, and the recorder's defaults."""
    text = daemon_config_text(
        streams,
        port_paths=sim.ports,
        pps_path=str(out / "pps.sock"),
        vehicle=VEHICLE,
        reconnect_s=(0.1, 0.5),  # back within 0.5 s of a replug, as udev + a quick retry
        extra=(
            f'[mqtt]\nhost = "{broker.host}"\nport = {broker.port}\nreconnect_s = 0.5\n'
            f'[recorder]\ndirectory = "{out / "recordings"}"\n'
        ),
    )
    daemon = (
        f'[daemon]\nstatus_interval_s = {STATUS_INTERVAL_S}\nlog_file = "{out / "memsnav.log"}"\n'
    )
    text = text.replace("[daemon]\n", daemon)
    text = text.replace('source = "sim"\n', f'source = "sim"\ntimeout_s = {PPS_TIMEOUT_S}\n')
    # PPS cannot lock at a pace other than x1 (edges 1/speed s apart on the host clock:
    # far beyond any crystal's rate error), so time is NMEA-only; every host-time error
    # (serial read jitter, the baud-rate correction for bytes that came 10x faster)
    # is `speed` times larger in GPS time, and so is the sigma the timebase states.
    text += f"\n[timebase]\nnmea_sigma_ms = {NMEA_SIGMA_MS_X1 * sim.speed}\n"
    return text


class StatusListener:
    """Every status message of the vehicle with its arrival time (a reconnecting client)."""

    def __init__(self, broker: Broker) -> None:
        self.messages: list[tuple[int, dict[str, Any]]] = []
        self.stop = threading.Event()
        topic = f"memsnav/{VEHICLE}/status"
        self.thread = threading.Thread(
            target=lambda: asyncio.run(
                subscribe(broker.host, broker.port, topic, self._on, qos=1, stop=self.stop)
            ),
            daemon=True,
        )

    def _on(self, message: aiomqtt.Message) -> None:
        if isinstance(message.payload, bytes):
            self.messages.append((time.monotonic_ns(), json.loads(message.payload)))


class ResourceSampler:
    """The daemon's RSS and CPU seconds (user + system), once a second."""

    def __init__(self, pid: int) -> None:
        self.process = psutil.Process(pid)
        self.samples: list[tuple[int, int, float]] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        while not self.stop.is_set():
            try:
                rss = self.process.memory_info().rss
                cpu = self.process.cpu_times()
            except psutil.Error:
                return
            self.samples.append((time.monotonic_ns(), rss, cpu.user + cpu.system))
            self.stop.wait(1.0)


def _snapshot(sim: LiveSimulator) -> Snapshot:
    return Snapshot(time.monotonic_ns(), dict(sim.sent), dict(sim.lost))


class Injector:
    """Plays the schedule against the simulator, the broker and the daemon process."""

    def __init__(
        self, sim: LiveSimulator, broker: Broker, daemon: subprocess.Popen[bytes], t0_ns: int
    ) -> None:
        self.sim, self.broker, self.daemon, self.t0_ns = sim, broker, daemon, t0_ns
        self.reconnect_allowance_s = 1.5  # replug -> the daemon reads again (backoff <= 0.5 s)
        self.steps = list(sim.streams.clock.steps)

    def sleep_until(self, wall_s: float) -> None:
        while True:
            left = (self.t0_ns + round(wall_s * NS) - time.monotonic_ns()) / NS
            if left <= 0:
                return
            if self.daemon.poll() is not None:
                raise RuntimeError(f"the daemon exited ({self.daemon.returncode}) during the soak")
            time.sleep(min(left, 0.05))

    def play(self, fault: Fault) -> Injected:
        self.sleep_until(fault.start_s)
        done = Injected(fault, start_ns=time.monotonic_ns())
        sim = self.sim
        if fault.kind == "unplug":
            done.before = _snapshot(sim)
            sim.close_port(fault.device, reopen_after_s=fault.duration_s)
            self.sleep_until(fault.end_s)
            done.end_ns = time.monotonic_ns()
            self.sleep_until(fault.end_s + self.reconnect_allowance_s)
            done.after = _snapshot(sim)
        elif fault.kind == "garbage":
            sim.garbage(fault.device, fault.nbytes)
            done.end_ns = done.start_ns
        elif fault.kind == "wrong-baud":
            bursts = 0
            while time.monotonic_ns() < self.t0_ns + round(fault.end_s * NS):
                sim.wrong_baud(fault.device, fault.nbytes, fault.rx_baud)
                bursts += 1
                time.sleep(WRONG_BAUD_EVERY_S)
            done.end_ns = time.monotonic_ns()
            done.detail = f"{bursts} bursts"
        elif fault.kind == "pps-loss":
            sim.pause_pps()
            self.sleep_until(fault.end_s)
            sim.resume_pps()
            done.end_ns = time.monotonic_ns()
        elif fault.kind == "gps-outage":
            sim.gps_outage(fault.duration_s * sim.speed)
            self.sleep_until(fault.end_s)
            done.end_ns = time.monotonic_ns()
        elif fault.kind == "broker":
            self.broker.stop()
            self.sleep_until(fault.end_s)
            self.broker.start()
            done.end_ns = time.monotonic_ns()
        elif fault.kind == "clock-step":  # in the simulator's clock model: when it happens
            step = self.steps.pop(0)
            done.start_ns = sim.real_ns(sim.streams.clock.host_ns(step.at_utc_ns - 1))
            done.end_ns = done.start_ns + round(fault.duration_s * NS)
            done.detail = f"host clock +{step.step_ns / NS:.1f} s"
            self.sleep_until((done.end_ns - self.t0_ns) / NS)
        elif fault.kind == "sighup":
            self.daemon.send_signal(signal.SIGHUP)
            done.end_ns = done.start_ns
        else:
            raise ValueError(f"unknown fault {fault.kind!r}")
        return done


def run_soak(
    duration_s: float, speed: float, seed: int, out: Path, progress: bool = True
) -> SoakRun:
    """One soak of ``duration_s`` simulated seconds at ``speed`` x real pace into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    wall_s = duration_s / speed
    bauds = {name: spec.baud for name, spec in DEFAULT_PORTS.items()}
    schedule = make_schedule(wall_s, seed, bauds)
    steps = [(f.start_s * speed, f.step_s * speed) for f in schedule if f.kind == "clock-step"]
    say = print if progress else (lambda *_a, **_k: None)
    say(
        f"soak: {duration_s:.0f} s of driving at x{speed:g} ({wall_s:.0f} s wall),"
        f" {len(schedule)} faults"
    )
    streams = build_streams(duration_s, seed, steps)
    with (
        Broker(out / "broker") as broker,
        LiveSimulator(
            streams,
            pps_path=out / "pps.sock",
            speed=speed,
            port_dir=out,
            seed=seed,
            start_delay_s=0.2,
        ) as sim,
    ):
        config_text = soak_config(streams, sim, out, broker)
        config_path = out / "memsnav.toml"
        config_path.write_text(config_text)
        listener = StatusListener(broker)
        listener.thread.start()
        log_path = out / "daemon.stderr"
        cmd = [sys.executable, "-m", "memsnav", "run", "--config", str(config_path)]
        t_launch = time.monotonic()
        with log_path.open("wb") as stderr:
            daemon = subprocess.Popen(cmd, stderr=stderr, stdout=subprocess.DEVNULL)
        sampler = ResourceSampler(daemon.pid)
        try:
            _wait_running(listener, daemon, timeout_s=60.0)
            ready_s = time.monotonic() - t_launch
            sampler.thread.start()
            sim.start()
            t0_ns = sim.started_real_ns
            injector = Injector(sim, broker, daemon, t0_ns)
            injected = []
            for fault in schedule:
                injected.append(injector.play(fault))
                say(f"  {(time.monotonic_ns() - t0_ns) / NS:6.1f} s  {fault.kind} {fault.device}")
            kill_s = min(kill_at_s(wall_s), sim.duration_s - 1.0)
            injector.sleep_until(kill_s - 1.0)
            before_kill = _snapshot(sim)
            injector.sleep_until(kill_s)
            returncode = daemon.poll()
            kill_ns = time.monotonic_ns()
            daemon.send_signal(signal.SIGKILL)
            at_kill = _snapshot(sim)
            daemon.wait(10)
            say(f"  {(kill_ns - t0_ns) / NS:6.1f} s  SIGKILL")
        finally:
            if daemon.poll() is None:
                daemon.kill()
                daemon.wait()
            sampler.stop.set()
            time.sleep(0.5)  # the broker hands out the daemon's last will
            listener.stop.set()
            listener.thread.join(5)
        sim_error = None if sim.error is None else repr(sim.error)
        late, pps_sent = sim.late_ns_max, sim.pps_sent
    recovered = []
    for path in sorted((out / "recordings").glob("*.mcap")):
        if not is_finished(path):
            proc = subprocess.run(
                [sys.executable, "-m", "memsnav", "recover", "--in-place", str(path)],
                capture_output=True, text=True, check=False,
            )  # fmt: skip
            recovered.append((proc.stdout + proc.stderr).strip())
    log_text = log_path.read_text(errors="replace")  # stderr: the log and anything uncaught
    return SoakRun(
        duration_s=duration_s, speed=speed, seed=seed, out=out, streams=streams,
        injected=injected, start_ns=t0_ns, kill_ns=kill_ns, at_kill=at_kill,
        before_kill=before_kill, statuses=listener.messages, resources=sampler.samples,
        mcaps=sorted((out / "recordings").glob("*.mcap")), recovered=recovered,
        log_text=log_text, returncode=returncode, sim_error=sim_error, late_ns_max=late,
        pps_sent=pps_sent, config_text=config_text,
        reconnect_allowance_s=injector.reconnect_allowance_s, ready_s=ready_s, wall_s=wall_s,
    )  # fmt: skip


def _wait_running(
    listener: StatusListener, daemon: subprocess.Popen[bytes], timeout_s: float
) -> None:
    """Until the daemon's first "running" status reaches the broker."""
    deadline = time.monotonic() + timeout_s
    while not any(m[1].get("state") in ("running", "degraded") for m in listener.messages):
        if daemon.poll() is not None:
            raise RuntimeError(f"memsnav run exited at start ({daemon.returncode})")
        if time.monotonic() > deadline:
            raise RuntimeError(f"no status from the daemon within {timeout_s} s")
        time.sleep(0.05)


def environment_note() -> str:
    load = os.getloadavg()
    return f"load average {load[0]:.1f}/{load[1]:.1f}/{load[2]:.1f} on {os.cpu_count()} cores"
