"""No secret at rest: the MQTT password of a real broker (``allow_anonymous false``, a
password file made by mosquitto_passwd, an ACL) in no byte of what memsnav writes.

The real `memsnav run` on the simulator's ptys, its password written in the config
itself (the worst place), records with compression off so that every byte is
plain; then `replay` (with the recorded config, and with the config file itself),
`recover` of a truncated copy, the log file, stderr, the summary and every status
a second broker user received are searched for it, byte for byte and through an
independent MCAP reader (the ``mcap`` library, chunks decompressed).
"""

from __future__ import annotations

import asyncio
import gc
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import aiomqtt
import pytest
from mcap.reader import make_reader

from memsnav.mosquitto import Broker
from replay.sim.config import daemon_config_text
from replay.sim.devices import device_streams
from replay.sim.live import LiveSimulator
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import paper_drive

pytestmark = pytest.mark.slow

PASSWORD = "Zx9-not-in-any-file-qT4w"
ACL = "user car\ntopic write memsnav/sec/#\nuser reader\ntopic read memsnav/sec/#\n"


def _secret_in_mcap(path: Path) -> list[str]:
    """Where the password is in a recording, read record by record (chunks decompressed)."""
    found = []
    with path.open("rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            for what, blob in (
                ("message", message.data),
                ("schema", schema.data if schema else b""),
                ("channel", json.dumps(channel.metadata).encode()),
            ):
                if PASSWORD.encode() in blob:
                    found.append(f"{path.name}: {what} on {channel.topic}")
        for metadata in reader.iter_metadata():
            if PASSWORD in json.dumps(metadata.metadata):
                found.append(f"{path.name}: metadata {metadata.name}")
        for attachment in reader.iter_attachments():
            if PASSWORD.encode() in attachment.data:
                found.append(f"{path.name}: attachment {attachment.name}")
    return found


def _memsnav(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "memsnav", *args], capture_output=True, text=True, check=False
    )


def test_the_broker_password_is_in_no_byte_of_recordings_outputs_logs_or_status(
    tmp_path: Path,
) -> None:
    streams = device_streams(
        simulate_drive(paper_drive(7, duration_s=3.0, static_start_s=4.0, static_end_s=1.0), seed=7)
    )
    statuses: list[bytes] = []
    stop = threading.Event()
    with (
        Broker(tmp_path / "broker", users={"car": PASSWORD, "reader": "r"}, acl=ACL) as broker,
        LiveSimulator(streams, port_dir=tmp_path, pps_path=tmp_path / "pps.sock") as sim,
    ):
        config = tmp_path / "memsnav.toml"
        config.write_text(
            daemon_config_text(
                streams,
                port_paths=sim.ports,
                pps_path=str(tmp_path / "pps.sock"),
                vehicle="sec",
                extra=f"""
[mqtt]
host = "{broker.host}"
port = {broker.port}
username = "car"
password = "{PASSWORD}"
qos = 1
reconnect_s = 0.2
[recorder]
directory = "{tmp_path / "rec"}"
compression = "none"
flush_interval_s = 0.2
fsync = false
""",
            ).replace(
                "[daemon]\n",
                f'[daemon]\nstatus_interval_s = 0.2\nlog_level = "debug"\n'
                f'log_file = "{tmp_path / "memsnav.log"}"\n',
            )
        )

        def listen() -> None:
            async def main() -> None:
                await subscribe_as_reader(broker, statuses, stop)
                gc.collect()

            asyncio.run(main())

        listener = threading.Thread(target=listen, daemon=True)
        listener.start()
        stderr_path = tmp_path / "run.stderr"
        with stderr_path.open("w") as stderr:
            daemon = subprocess.Popen(
                [sys.executable, "-m", "memsnav", "run", "--config", str(config),
                 "--summary", str(tmp_path / "summary.json")],
                stderr=stderr,
            )  # fmt: skip
            try:
                deadline = time.monotonic() + 60
                while not statuses:  # the status is published: connected with the password
                    assert daemon.poll() is None, stderr_path.read_text()
                    assert time.monotonic() < deadline, stderr_path.read_text()
                    time.sleep(0.05)
                sim.start()
                assert sim.wait(timeout=streams.drive.trajectory.duration_s + 20)
                time.sleep(1.0)
                daemon.send_signal(signal.SIGHUP)  # a second file, the log reopened
                time.sleep(1.0)
                daemon.send_signal(signal.SIGTERM)
                assert daemon.wait(30) == 0, stderr_path.read_text()
            finally:
                if daemon.poll() is None:
                    daemon.kill()
                    daemon.wait()
                stop.set()
                listener.join(10)

    recordings = sorted((tmp_path / "rec").glob("*.mcap"))
    assert len(recordings) == 2
    first = recordings[0]
    # the outputs of the readers: replay with the recorded config and with the config
    # file itself, recover of a copy cut short
    out = tmp_path / "out"
    out.mkdir()
    replayed = _memsnav("replay", str(first), "-o", str(out / "replay.mcap"))
    assert replayed.returncode == 0, replayed.stderr
    again = _memsnav("replay", str(first), "--config", str(config), "-o", str(out / "again.mcap"))
    assert again.returncode == 0, again.stderr
    cut = tmp_path / "cut.mcap"  # a copy of the recording, cut short
    shutil.copyfile(first, cut)
    os.truncate(cut, first.stat().st_size * 2 // 3)
    recovered = _memsnav("recover", str(cut), "-o", str(out / "recovered.mcap"))
    assert recovered.returncode == 0, recovered.stderr

    # the password was there to leak: used to connect, and written in the config file
    assert PASSWORD in config.read_text()
    running = [json.loads(s) for s in statuses if b'"mqtt"' in s]  # not the offline one
    assert running and running[-1]["mqtt"]["connected"] and running[-1]["mqtt"]["denied"] == 0
    written = [*recordings, *sorted(out.iterdir())]
    everything = [*written, tmp_path / "memsnav.log", stderr_path, tmp_path / "summary.json"]
    for path in everything:
        assert PASSWORD.encode() not in path.read_bytes(), path.name
    for path in written:
        assert _secret_in_mcap(path) == [], path.name
    for text in (replayed.stdout, replayed.stderr, again.stdout, recovered.stdout):
        assert PASSWORD not in text
    assert not any(PASSWORD.encode() in status for status in statuses)
    # ... and the config is recorded all the same, the password's place marked
    with first.open("rb") as f:
        config_meta = next(m for m in make_reader(f).iter_metadata() if m.name == "config")
    assert 'password = "<redacted>"' in config_meta.metadata["text"]
    assert 'username = "car"' in config_meta.metadata["text"]


async def subscribe_as_reader(broker: Broker, out: list[bytes], stop: threading.Event) -> None:
    """Every status the daemon publishes, read as the broker's second user."""
    while not stop.is_set():
        try:
            async with aiomqtt.Client(
                broker.host, broker.port, username="reader", password="r"
            ) as client:
                await client.subscribe("memsnav/sec/status", qos=1)
                while not stop.is_set():
                    try:
                        async with asyncio.timeout(0.2):
                            message = await anext(aiter(client.messages))
                    except TimeoutError:
                        continue
                    assert isinstance(message.payload, bytes)
                    out.append(message.payload)
        except aiomqtt.MqttError:
            await asyncio.sleep(0.1)
