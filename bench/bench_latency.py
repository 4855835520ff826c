"""Latency from the last byte of an IMU packet to the pose at an MQTT subscriber, and the
daemon's CPU share, at the paper's rates (IMU 20 Hz, compass 8 Hz, GPS 1 Hz) and with the
IMU at 200 Hz.  Peer, side by side on the same broker: a bare aiomqtt publish -> subscribe
round trip at the same message rate and size.

``python -m bench latency [--seconds S]``

The simulator (``replay.sim.live``) writes each chunk of device bytes to its pty at the
chunk's arrival time; the daemon is ``memsnav run`` as a subprocess with one pose per IMU
sample; the subscriber runs in this process.  Every clock is this host's CLOCK_MONOTONIC,
so latency = subscriber receive time - real time of the packet's last chunk write.
"""

from __future__ import annotations

import argparse
import asyncio
import bisect
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import aiomqtt
import psutil

from bench.report import write_section
from drivers.records import ImuSample
from memsnav.mosquitto import Broker, free_port, subscribe
from recorder.reader import read_messages
from replay.sim.config import daemon_config_text
from replay.sim.devices import DEFAULT_PORTS, device_streams
from replay.sim.live import LiveSimulator
from replay.sim.sensors import GpsModel, simulate_drive
from replay.sim.trajectory import paper_drive

WARM_UP_S = 12.0  # PPS lock and the filter's static initialisation, not measured


@dataclass
class Received:
    messages: list[tuple[int, str, bytes]] = field(default_factory=list)
    ready: threading.Event = field(default_factory=threading.Event)
    stop: threading.Event = field(default_factory=threading.Event)

    def add(self, message: aiomqtt.Message) -> None:
        now = time.monotonic_ns()
        assert isinstance(message.payload, bytes)
        self.messages.append((now, str(message.topic), message.payload))

    def listen(self, broker: Broker, topic: str) -> None:
        """Subscribe until ``stop`` (run it in a thread of its own)."""
        asyncio.run(
            subscribe(broker.host, broker.port, topic, self.add, stop=self.stop, ready=self.ready)
        )


@dataclass
class FoxgloveClient:
    """A Foxglove WebSocket client subscribed to every channel, reading all it gets."""

    port: int
    messages: int = 0
    stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        from daemon.foxglove import SUBPROTOCOL

        url = f"ws://127.0.0.1:{self.port}"
        deadline = time.monotonic() + 30
        while True:
            try:
                ws = connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
                break
            except OSError:
                if time.monotonic() > deadline or self.stop.is_set():
                    return
                time.sleep(0.2)
        with ws:
            subscribed = 0
            while not self.stop.is_set():
                try:
                    message = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                except ConnectionClosed:  # the daemon stopped
                    return
                if isinstance(message, str):
                    data = json.loads(message)
                    if data["op"] == "advertise":
                        subs = []
                        for channel in data["channels"]:
                            subscribed += 1
                            subs.append({"id": subscribed, "channelId": channel["id"]})
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    self.messages += 1


def _percentiles(values_ms: list[float]) -> tuple[float, float, float]:
    ordered = sorted(values_ms)
    if not ordered:
        return float("nan"), float("nan"), float("nan")
    p99 = ordered[min(len(ordered) - 1, round(0.99 * (len(ordered) - 1)))]
    return statistics.median(ordered), p99, ordered[-1]


@dataclass
class Result:
    name: str
    imu_hz: float
    poses: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    cpu_percent: float
    sim_late_ms: float
    read_p50_ms: float  # from the daemon's own read of the packet's last chunk
    read_p99_ms: float
    foxglove_messages: int = 0  # what the Foxglove client received (0: no client)


def measure_daemon(
    name: str,
    *,
    imu_hz: float,
    imu_baud: int,
    drive_s: float,
    pose_rate_hz: float,
    tmp: Path,
    foxglove: bool = False,
) -> Result:
    trajectory = paper_drive(1, duration_s=drive_s, static_start_s=WARM_UP_S, static_end_s=2.0)
    drive = simulate_drive(
        trajectory, seed=1, imu_rate_hz=imu_hz, gps_model=GpsModel(horizontal_sigma_m=0.0)
    )
    ports = {**DEFAULT_PORTS, "imu": replace(DEFAULT_PORTS["imu"], baud=imu_baud)}
    streams = device_streams(drive, ports)
    imu = streams.streams["imu"]
    last_chunk_ns = [c.arrival_ns for c, n in zip(imu.chunks, imu.chunk_samples, strict=True) if n]
    measured = [m.measured_utc_ns for m in imu.messages]
    run_dir = tmp / name
    run_dir.mkdir()
    fox_port = free_port()
    client = FoxgloveClient(fox_port)
    with (
        Broker(run_dir / "broker") as broker,
        LiveSimulator(
            streams, pps_path=run_dir / "pps.sock", port_dir=run_dir, start_delay_s=0.3
        ) as sim,
    ):
        text = daemon_config_text(
            streams,
            port_paths=sim.ports,
            pps_path=str(run_dir / "pps.sock"),
            vehicle="bench",
            extra=f'[mqtt]\nhost = "{broker.host}"\nport = {broker.port}\n'
            f'[recorder]\ndirectory = "{run_dir / "rec"}"\nfsync = false\n'
            + (
                f'[foxglove]\nenabled = true\nlisten = "127.0.0.1:{fox_port}"\n' if foxglove else ""
            ),
        )
        text = text.replace(
            "[daemon]\n", f'[daemon]\npose_rate_hz = {pose_rate_hz}\nlog_level = "warning"\n'
        )
        config = run_dir / "memsnav.toml"
        config.write_text(text)
        got = Received()
        thread = threading.Thread(
            target=got.listen, args=(broker, "memsnav/bench/pose"), daemon=True
        )
        thread.start()
        got.ready.wait(10)
        cmd = [sys.executable, "-m", "memsnav", "run", "--config", str(config)]
        daemon = subprocess.Popen(cmd, stderr=subprocess.DEVNULL)
        proc = psutil.Process(daemon.pid)
        fox_thread = threading.Thread(target=client.run, daemon=True)
        if foxglove:
            fox_thread.start()
        time.sleep(1.5)  # imports, ports opened
        sim.start()
        time.sleep(WARM_UP_S)
        cpu0, wall0 = proc.cpu_times(), time.monotonic()
        sim.wait(timeout=sim.duration_s + 30)
        cpu1, wall1 = proc.cpu_times(), time.monotonic()
        time.sleep(0.5)
        daemon.send_signal(signal.SIGTERM)
        daemon.wait(15)
        got.stop.set()
        thread.join(5)
        client.stop.set()
        if foxglove:
            fox_thread.join(5)
        # The daemon's read time of each IMU packet (its record's arrival stamp), by the
        # measurement time a pose carries.
        read_at: dict[int, int] = {}
        for path in sorted((run_dir / "rec").glob("*.mcap")):
            for message in read_messages(path, topics=["/imu/imu"]):
                record = message.record
                if isinstance(record, ImuSample) and record.stamp.time_ns is not None:
                    read_at[record.stamp.time_ns] = record.stamp.arrival_ns
        latencies: list[float] = []
        from_read: list[float] = []
        start_real = wall0 * 1e9
        for received_ns, _, payload in got.messages:
            pose_time = json.loads(payload)["time_ns"]
            i = bisect.bisect_left(measured, pose_time)
            best = min((j for j in (i - 1, i) if 0 <= j < len(measured)),
                       key=lambda j: abs(measured[j] - pose_time))  # fmt: skip
            if abs(measured[best] - pose_time) > 2_000_000:
                continue
            written = sim.real_ns(last_chunk_ns[best])
            if written < start_real:
                continue
            latencies.append((received_ns - written) / 1e6)
            if pose_time in read_at:
                from_read.append((received_ns - read_at[pose_time]) / 1e6)
        used = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
        p50, p99, worst = _percentiles(latencies)
        r50, r99, _ = _percentiles(from_read)
        return Result(
            name, imu_hz, len(latencies), p50, p99, worst,
            100.0 * used / (wall1 - wall0), sim.late_ns_max / 1e6, r50, r99, client.messages,
        )  # fmt: skip


async def _peer(broker: Broker, rate_hz: float, count: int, size: int) -> list[float]:
    """Bare aiomqtt: publish with a send stamp, measure at a subscriber."""
    got: list[float] = []
    done = asyncio.Event()

    async def subscriber(ready: asyncio.Event) -> None:
        async with aiomqtt.Client(broker.host, broker.port) as client:
            await client.subscribe("peer/pose")
            ready.set()
            async for message in client.messages:
                now = time.monotonic_ns()
                assert isinstance(message.payload, bytes)
                sent = int(message.payload[:20])
                got.append((now - sent) / 1e6)
                if len(got) >= count:
                    done.set()
                    return

    ready = asyncio.Event()
    task = asyncio.create_task(subscriber(ready))
    await ready.wait()
    pad = b" " * max(0, size - 20)
    async with aiomqtt.Client(broker.host, broker.port) as client:
        next_t = time.monotonic()
        for _ in range(count):
            await client.publish("peer/pose", f"{time.monotonic_ns():020d}".encode() + pad)
            next_t += 1.0 / rate_hz
            await asyncio.sleep(max(0.0, next_t - time.monotonic()))
        try:
            async with asyncio.timeout(5):
                await done.wait()
        except TimeoutError:
            pass
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)
    return got


def measure_peer(rate_hz: float, seconds: float, tmp: Path) -> tuple[float, float, float]:
    with Broker(tmp / f"peer-{rate_hz:g}") as broker:
        latencies = asyncio.run(_peer(broker, rate_hz, int(rate_hz * seconds), 520))
    return _percentiles(latencies)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench latency")
    parser.add_argument("--seconds", type=float, default=10.0, help="driving time per scenario")
    parser.add_argument(
        "--pose-rate", type=float, default=10.0, help="[daemon] pose_rate_hz (0: every sample)"
    )
    parser.add_argument(
        "--foxglove",
        action="store_true",
        help="each scenario without and with a Foxglove client subscribed to every channel "
        "([foxglove] on); writes the latency_foxglove section",
    )
    args = parser.parse_args(argv)
    sys.setswitchinterval(0.001)  # the subscriber shares this process with the simulator
    if args.foxglove:
        return foxglove_side_by_side(args.seconds, args.pose_rate)
    rows = []
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="memsnav-bench-latency-") as tmp_name:
        tmp = Path(tmp_name)
        for name, imu_hz, baud in (("paper rates", 20.0, 38400), ("IMU 200 Hz", 200.0, 115200)):
            result = measure_daemon(
                name.replace(" ", "-"),
                imu_hz=imu_hz,
                imu_baud=baud,
                drive_s=args.seconds,
                pose_rate_hz=args.pose_rate,
                tmp=tmp,
            )
            peer_rate = args.pose_rate or imu_hz
            peer = measure_peer(peer_rate, min(args.seconds, 15.0), tmp)
            rows.append((name, result, peer))
            print(
                f"{name}: {result.poses} poses, p50 {result.p50_ms:.2f} ms, "
                f"p99 {result.p99_ms:.2f} ms, max {result.max_ms:.2f} ms, "
                f"from read p50 {result.read_p50_ms:.2f} / p99 {result.read_p99_ms:.2f} ms, "
                f"daemon CPU {result.cpu_percent:.1f} %; peer p50 {peer[0]:.2f} ms, "
                f"p99 {peer[1]:.2f} ms"
            )
    lines = [
        "## Latency: IMU packet -> pose at an MQTT subscriber (`bench_latency.py`)",
        "",
        "Last byte of an IMU packet written to its pty -> the pose from that sample received "
        "by an MQTT subscriber (mosquitto on loopback); the daemon is `memsnav run` as a "
        f"subprocess, poses at {args.pose_rate:g} Hz (0: one per IMU sample; each pose is "
        "measured against the IMU packet it was computed from), compass 8 Hz, GPS 1 Hz, "
        "PPS, recording to MCAP. CPU is the "
        "daemon process's user+system time over the measured window, in % of one core. "
        "Peer: a bare aiomqtt publish -> subscribe round trip at the same rate, 520-byte "
        "payload, on a broker of its own. Targets: p99 <= 5 ms; CPU <= 5 % at the paper's "
        "rates.",
        "",
        "Columns p50/p99/max count from the moment the simulator was due to write the "
        "packet's last chunk (a late simulator inflates them); *read* columns count from "
        "the daemon's own arrival stamp of that chunk (the reader's wake-up excluded).",
        "",
        "| scenario | poses | p50 (ms) | p99 (ms) | max (ms) | read p50 (ms) | read p99 (ms) "
        "| daemon CPU (% core) | peer p50 (ms) | peer p99 (ms) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r, peer in rows:
        lines.append(
            f"| {name} | {r.poses} | {r.p50_ms:.2f} | {r.p99_ms:.2f} | {r.max_ms:.2f} "
            f"| {r.read_p50_ms:.2f} | {r.read_p99_ms:.2f} | {r.cpu_percent:.1f} "
            f"| {peer[0]:.2f} | {peer[1]:.2f} |"
        )
    lines += [
        "",
        f"Load average at the start: {load:.1f} (the machine is shared with other work; "
        "the simulator and the subscriber run in the bench process). Worst lateness of "
        f"the simulator's writes: {max(r.sim_late_ms for _, r, _ in rows):.2f} ms.",
    ]
    write_section("latency", "\n".join(lines))
    return 0


def foxglove_side_by_side(seconds: float, pose_rate_hz: float) -> int:
    """The daemon's latency and CPU with no Foxglove server, and with the server on and
    one client subscribed to every channel, reading all."""
    rows = []
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="memsnav-bench-latency-") as tmp_name:
        tmp = Path(tmp_name)
        for name, imu_hz, baud in (("paper rates", 20.0, 38400), ("IMU 200 Hz", 200.0, 115200)):
            for live in (False, True):
                label = f"{name}, {'Foxglove client' if live else 'no Foxglove'}"
                result = measure_daemon(
                    label.replace(" ", "-").replace(",", ""),
                    imu_hz=imu_hz,
                    imu_baud=baud,
                    drive_s=seconds,
                    pose_rate_hz=pose_rate_hz,
                    tmp=tmp,
                    foxglove=live,
                )
                rows.append((label, result))
                print(
                    f"{label}: p50 {result.p50_ms:.2f} ms, p99 {result.p99_ms:.2f} ms, "
                    f"CPU {result.cpu_percent:.1f} %, Foxglove messages "
                    f"{result.foxglove_messages}"
                )
    lines = [
        "## Latency and CPU with a Foxglove client (`bench_latency.py --foxglove`)",
        "",
        "As the latency section (IMU packet written -> pose at an MQTT subscriber; daemon "
        f"CPU in % of one core; poses at {pose_rate_hz:g} Hz, {seconds:g} s of driving "
        "a scenario), each scenario twice: without the Foxglove server, and with "
        "`[foxglove]` on and one WebSocket client (in the bench process) subscribed to "
        "every channel and reading all it gets. Target: the latency and CPU targets hold "
        "with a client connected.",
        "",
        "| scenario | poses | p50 (ms) | p99 (ms) | max (ms) | daemon CPU (% core) "
        "| Foxglove messages received |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for label, r in rows:
        lines.append(
            f"| {label} | {r.poses} | {r.p50_ms:.2f} | {r.p99_ms:.2f} | {r.max_ms:.2f} "
            f"| {r.cpu_percent:.1f} | {r.foxglove_messages} |"
        )
    lines += [
        "",
        f"Load average at the start: {load:.1f} (the machine is shared with other work).",
    ]
    write_section("latency_foxglove", "\n".join(lines))
    return 0
