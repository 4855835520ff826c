"""``memsnav demo``: a simulated vehicle read by the real daemon, end to end.

The simulator (``replay.sim``) drives the paper's parking-lot route and plays
the IMU, GPS and compass bytes on three pseudo-terminals at the devices' real
pace, plus PPS edges on a Unix datagram socket.  The real daemon runtime
(``daemon.runtime.Daemon``: pyserial sessions, timebase, filter, recorder,
MQTT) reads them with the built-in demo configuration (written to the output
folder as ``demo.toml``), records MCAP, and publishes to a private mosquitto
on a free loopback port when mosquitto is installed.  At the end: samples
per device, what was dropped, the pose error against the simulator's truth,
and a trajectory plot.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import datetime as dt
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import aiomqtt
import numpy as np

from daemon.config import parse_config
from daemon.payloads import finite_or_null
from daemon.pipeline import NullOutput
from daemon.runtime import Daemon
from drivers.records import GpsFix, Record
from fusion.pose import Pose
from memsnav.errors import BAD_INPUT, DONE, FAILED, INTERRUPTED, report
from memsnav.mosquitto import Broker, BrokerMissingError, subscribe
from recorder.partial import OutputPathError, check_output_dir
from replay.metrics import fix_track, pose_track, position_errors, truth_track
from replay.plots import plot_trajectory
from replay.sim.config import daemon_config_text
from replay.sim.devices import DeviceStreams, device_streams
from replay.sim.live import LiveSimulator
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import paper_drive

STATIC_START_S = 12.0  # the filter initialises on a static start (PPS locks meanwhile)
# The simulated GPS starts its clock this far ahead of the host's UTC, so the measurement
# times (publish_time) step forward by a few seconds when PPS locks (host UTC before, GPS
# UTC after), never backwards; the simulation and the devices' start take about that long.
# (log_time is the host clock at arrival: it does not step.)
GPS_CLOCK_AHEAD_S = 5
STATIC_END_S = 3.0
# The drive ends at the end of a leg of the lot, so it lasts within about 10 s of what was
# asked; below 30 s there is no leg left to drive (the static start alone takes 12 s), and
# an hour keeps the demo's memory (every pose and fix is kept for the plot) reasonable.
MIN_DURATION_S = 30.0
MAX_DURATION_S = 3600.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--duration",
        type=float,
        default=90.0,
        help=f"seconds of simulated drive, {MIN_DURATION_S:g} to {MAX_DURATION_S:g} "
        "(default %(default)s): a 12 s static start, the drive, a 3 s static end; the "
        "drive ends at the end of a leg of the lot, so within about 10 s of this",
    )
    parser.add_argument(
        "--seed", type=int, default=1, help="which parking-lot drive (default %(default)s)"
    )
    parser.add_argument(
        "--output",
        "-o",
        type=Path,
        help="output folder, new or a folder (default ./memsnav-demo-<UTC time>)",
    )
    parser.add_argument("--no-mqtt", action="store_true", help="do not start a private broker")


def demo_config(
    streams: DeviceStreams, sim: LiveSimulator, out: Path, broker: Broker | None
) -> str:
    """The built-in demo configuration: the simulated ports, PPS, a local broker, MCAP."""
    mqtt = (
        f'[mqtt]\nhost = "{broker.host}"\nport = {broker.port}\nreconnect_s = 0.5\n'
        if broker is not None
        else "[mqtt]\nenabled = false\n"
    )
    recorder = f'[recorder]\ndirectory = "{out / "recordings"}"\nfsync = false\n'
    text = daemon_config_text(
        streams,
        port_paths=sim.ports,
        pps_path=str(sim.port_dir / "pps.sock"),
        vehicle="demo",
        extra=mqtt + recorder,
    )
    return text.replace("[daemon]\n", '[daemon]\npose_rate_hz = 10.0\nlog_level = "warning"\n')


class Collector(NullOutput):
    """Keeps the poses and GPS fixes for the summary and the plot."""

    def __init__(self) -> None:
        self.poses: list[Pose] = []
        self.fixes: list[GpsFix] = []

    def on_pose(self, pose: Pose) -> None:
        self.poses.append(pose)

    def on_record(self, port: str, record: Record) -> None:
        if isinstance(record, GpsFix) and record.lat_rad is not None:
            self.fixes.append(record)


async def _count_received(broker: Broker, counts: dict[str, int]) -> None:
    def count(message: aiomqtt.Message) -> None:
        name = str(message.topic).removeprefix("memsnav/demo/")
        counts[name] = counts.get(name, 0) + 1

    await subscribe(broker.host, broker.port, "memsnav/demo/#", count, retry_s=0.5)


async def _run_demo(
    daemon: Daemon, sim: LiveSimulator, broker: Broker | None, received: dict[str, int]
) -> dict[str, Any]:
    counter = asyncio.create_task(_count_received(broker, received)) if broker else None
    daemon_task = asyncio.create_task(daemon.run())
    await asyncio.sleep(0.5)  # the sessions open the ports
    sim.start()
    total = sim.duration_s
    started = time.monotonic()
    tty = sys.stdout.isatty()
    last_line = 0.0
    while not sim.done:
        await asyncio.sleep(0.5)
        if daemon_task.done():
            break
        elapsed = time.monotonic() - started
        if not tty and elapsed - last_line < 10.0:
            continue
        last_line = elapsed
        quality = daemon.pipeline.timebase.quality(time.monotonic_ns()).name
        line = f"  {elapsed:5.1f}/{total:.0f} s  clock {quality:<13} "
        line += f"poses {daemon.pipeline.filter.poses:5d}"
        print("\r" + line if tty else line, end="" if tty else "\n", flush=True)
    if tty:
        print()
    await asyncio.sleep(1.0)  # the last bytes through the pipeline
    daemon.request_stop("demo finished")
    summary = await daemon_task
    if counter is not None:
        await asyncio.sleep(0.3)
        counter.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await counter
    return summary


def run(args: argparse.Namespace) -> int:
    if not MIN_DURATION_S <= args.duration <= MAX_DURATION_S:  # NaN too
        return report(
            "demo",
            f"--duration {args.duration:g}: from {MIN_DURATION_S:g} to {MAX_DURATION_S:g} s",
            BAD_INPUT,
        )
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    try:
        out = check_output_dir(args.output or Path(f"memsnav-demo-{stamp}"))
        out.mkdir(exist_ok=True)
    except (OutputPathError, OSError) as exc:
        return report("demo", exc, BAD_INPUT)
    driving_s = max(10.0, args.duration - STATIC_START_S - STATIC_END_S - 8.0)
    print(f"memsnav demo: simulating the paper's parking-lot drive (seed {args.seed})")
    trajectory = paper_drive(
        args.seed,
        duration_s=driving_s,
        static_start_s=STATIC_START_S,
        static_end_s=STATIC_END_S,
        start_utc_ns=(time.time_ns() // 1_000_000_000 + GPS_CLOCK_AHEAD_S) * 1_000_000_000,
    )
    streams = device_streams(simulate_drive(trajectory, seed=args.seed))
    broker: Broker | None = None
    if not args.no_mqtt:
        try:
            broker = Broker(out / "mosquitto")
            broker.start()
        except BrokerMissingError as exc:
            print(f"  {exc}: publishing nowhere")
            broker = None
    try:
        ports = out / "ports"
        ports.mkdir(exist_ok=True)
        with LiveSimulator(streams, pps_path=ports / "pps.sock", port_dir=ports) as sim:
            config_text = demo_config(streams, sim, out, broker)
            (out / "demo.toml").write_text(config_text)
            config = parse_config(config_text, str(out / "demo.toml"))
            where = f"mqtt://{broker.host}:{broker.port}" if broker else "nowhere (no broker)"
            print(f"  devices on {', '.join(sim.ports.values())}")
            print(f"  publishing to {where}, topics memsnav/demo/#")
            print(f"  recording to {out / 'recordings'}")
            print(
                f"  {sim.duration_s:.0f} s of drive at real pace (asked {args.duration:g} s; "
                "it ends at the end of a leg) ..."
            )
            collector = Collector()
            daemon = Daemon(config, extra_outputs=[collector])
            received: dict[str, int] = {}
            summary = asyncio.run(_run_demo(daemon, sim, broker, received))
            interrupted = not sim.done  # Ctrl-C: the daemon stopped before the drive ended
            sent = dict(sim.sent)
            lost = dict(sim.lost)
    finally:
        if broker is not None:
            broker.stop()
    result = _report(
        summary=summary,
        sent=sent,
        lost=lost,
        received=received,
        collector=collector,
        streams=streams,
        out=out,
        mqtt=broker is not None,
        model_set=config.filter.model_set,
    )
    result["interrupted"] = interrupted
    # strict JSON: a value that could not be computed (no pose yet) is null, never NaN
    text = json.dumps(finite_or_null(result), indent=2, default=str, allow_nan=False)
    (out / "summary.json").write_text(text)
    print(f"  summary: {out / 'summary.json'}")
    if result["interrupted"]:
        return INTERRUPTED
    return DONE if result["poses"] > 0 else FAILED


def _report(
    *,
    summary: dict[str, Any],
    sent: dict[str, int],
    lost: dict[str, int],
    received: dict[str, int],
    collector: Collector,
    streams: DeviceStreams,
    out: Path,
    mqtt: bool,
    model_set: str,
) -> dict[str, Any]:
    ports = summary["pipeline"]["ports"]
    recording = summary["recording"]
    print("\nsamples per device (sent by the simulator -> decoded by the daemon):")
    kinds = {"imu": "ImuSample", "gps": "GpsFix", "compass": "CompassReading"}
    for name, kind in kinds.items():
        got = ports[name]["records"].get(kind, 0)
        print(
            f"  {name:8s} {sent.get(name, 0):6d} -> {got:6d}   framer rejected "
            f"{ports[name]['rejected']}, bytes dropped {ports[name]['bytes_dropped']}"
        )
    print(
        f"dropped: recorder {recording.get('dropped', 0)}, "
        f"lost in closed ports {sum(lost.values())}"
    )
    truth = truth_track(streams.drive.truth)
    errors = position_errors(pose_track(collector.poses), truth)
    horizontal = np.hypot(errors.north_m, errors.east_m)
    rms = float(np.sqrt(np.mean(horizontal**2))) if len(horizontal) else math.nan
    worst = float(np.max(horizontal)) if len(horizontal) else math.nan
    print(f"poses: {len(collector.poses)}; error vs truth: RMS {rms:.2f} m, max {worst:.2f} m")
    if mqtt:
        print(f"MQTT messages received by a subscriber: {received}")
    plot = out / "trajectory.png"
    plot_trajectory(
        plot,
        truth,
        fix_track(collector.fixes),
        {model_set: pose_track(collector.poses)},
        interval_s=1,
        title="memsnav demo",
    )
    print(f"trajectory plot: {plot}")
    print(f"recordings: {', '.join(recording.get('files', []))}")
    return {
        "sent": sent,
        "lost_in_closed_ports": lost,
        "decoded": {name: ports[name]["records"] for name in ports},
        "recording": recording,
        "poses": len(collector.poses),
        "pose_error_rms_m": rms,
        "pose_error_max_m": worst,
        "mqtt_received": received,
        "plot": str(plot),
    }
