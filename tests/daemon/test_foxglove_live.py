"""Foxglove live: ``memsnav run`` on ptys with ``[foxglove]`` on; real WebSocket clients.

One client speaks the SDK's subprotocol, checks the advertised channels and schemas
against the recording's, subscribes and decodes poses and fixes with the advertised
protobuf descriptors; a second subscribes to everything and never reads (a tiny
receive buffer): the pipeline goes on, its losses are counted and the recording
holds every sample the simulator sent.
"""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import ClientConnection, connect

from daemon.foxglove import SUBPROTOCOL
from memsnav.mosquitto import free_port
from recorder.reader import read_messages
from replay.sim.config import daemon_config_text
from replay.sim.live import LiveSimulator
from tests.daemon.test_end_to_end import SAMPLE_TYPES, e2e_streams

pytestmark = [
    pytest.mark.slow,
    # the connections are closed by hand: the stuck one in a thread of its own, which a
    # with-block would not do
    pytest.mark.filterwarnings("ignore:connect\\(\\) must be used as a context manager"),
]


def _connect(port: int, receive_buffer: int | None = None) -> ClientConnection:
    sock = socket.socket()
    if receive_buffer is not None:  # a client that stops reading stalls at once
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
    sock.settimeout(10)
    sock.connect(("127.0.0.1", port))
    return connect(f"ws://127.0.0.1:{port}", sock=sock, subprotocols=[SUBPROTOCOL], max_size=None)


def _advertised(ws: ClientConnection, wanted: set[str], timeout_s: float) -> dict[int, Any]:
    channels: dict[int, Any] = {}
    deadline = time.monotonic() + timeout_s
    while not wanted <= {c["topic"] for c in channels.values()}:
        assert time.monotonic() < deadline, sorted(c["topic"] for c in channels.values())
        try:
            message = ws.recv(timeout=0.5)
        except TimeoutError:
            continue
        if isinstance(message, str):
            data = json.loads(message)
            if data["op"] == "advertise":
                channels.update({c["id"]: c for c in data["channels"]})
            elif data["op"] == "unadvertise":
                for channel_id in data["channelIds"]:
                    channels.pop(channel_id, None)
    return channels


def _message_class(channel: dict[str, Any]) -> Any:
    """The message class from the advertised schema (a base64 FileDescriptorSet)."""
    import base64

    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def test_live_channels_are_the_recordings_and_a_stuck_client_stops_nothing(
    tmp_path: Path,
) -> None:
    streams = e2e_streams()
    port = free_port()
    with LiveSimulator(
        streams, port_dir=tmp_path, pps_path=tmp_path / "pps.sock", start_delay_s=0.5
    ) as sim:
        config = daemon_config_text(
            streams,
            port_paths=sim.ports,
            pps_path=str(tmp_path / "pps.sock"),
            vehicle="live",
            extra=f"""
[mqtt]
enabled = false
[recorder]
directory = "{tmp_path / "rec"}"
fsync = false
[foxglove]
enabled = true
listen = "127.0.0.1:{port}"
client_backlog = 8
""",
        )
        # statuses (a few kB each) 33 times a second: traffic enough to fill a stalled
        # client's socket buffers (about 2 MB on loopback) and then its outbox
        config = config.replace(
            "[daemon]\n", "[daemon]\npose_rate_hz = 10.0\nstatus_interval_s = 0.03\n"
        )
        config += "\n[timebase]\npps_tolerance_us = 5000.0\n"
        (tmp_path / "memsnav.toml").write_text(config)
        command = [
            sys.executable,
            "-m",
            "memsnav",
            "run",
            "--config",
            str(tmp_path / "memsnav.toml"),
        ]
        command += ["--summary", str(tmp_path / "summary.json")]
        daemon = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
        stuck: ClientConnection | None = None
        try:
            deadline = time.monotonic() + 30
            while True:  # the server listens once the daemon runs
                try:
                    client = _connect(port)
                    break
                except OSError:
                    assert daemon.poll() is None, daemon.stderr.read() if daemon.stderr else ""
                    assert time.monotonic() < deadline
                    time.sleep(0.2)
            # the stuck one: subscribed to the statuses from the start, reads nothing more
            stuck = _connect(port, receive_buffer=2048)
            stuck_channels = _advertised(stuck, {"/status"}, timeout_s=20)
            stuck.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": i, "channelId": c} for i, c in enumerate(stuck_channels)
            ]}))  # fmt: skip
            sim.start()
            wanted = {"/pose", "/pose/location", "/gps/fix", "/gps/location", "/imu/imu", "/tf"}
            channels = _advertised(client, wanted, timeout_s=40)
            by_topic = {c["topic"]: c for c in channels.values()}
            subscriptions = {1: "/pose", 2: "/gps/fix", 3: "/pose/location"}
            client.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": i, "channelId": by_topic[t]["id"]} for i, t in subscriptions.items()
            ]}))  # fmt: skip
            decoded: dict[str, list[Any]] = {t: [] for t in subscriptions.values()}
            classes = {t: _message_class(by_topic[t]) for t in subscriptions.values()}
            deadline = time.monotonic() + 20
            while min(len(v) for v in decoded.values()) < 5:
                assert time.monotonic() < deadline, {k: len(v) for k, v in decoded.items()}
                try:
                    message = client.recv(timeout=1)
                except TimeoutError:
                    continue
                if isinstance(message, bytes) and message[0] == 1:  # message data
                    subscription, _log_time = struct.unpack_from("<IQ", message, 1)
                    topic = subscriptions[subscription]
                    decoded[topic].append(classes[topic].FromString(message[13:]))
            assert sim.wait(timeout=streams.drive.trajectory.duration_s + 15)
            time.sleep(1.0)
            assert daemon.poll() is None, "the daemon died"
            daemon.terminate()
            assert daemon.wait(timeout=15) == 0
        finally:
            if daemon.poll() is None:
                daemon.kill()
                daemon.wait()
            if stuck is not None:
                threading.Thread(target=stuck.close, daemon=True).start()
        sent = dict(sim.sent)
    log = daemon.stderr.read() if daemon.stderr else ""
    assert "Traceback" not in log, log[-3000:]

    mcaps = sorted((tmp_path / "rec").glob("*.mcap"))
    recorded: dict[str, tuple[str, bytes]] = {}
    counts: Counter[str] = Counter()
    statuses = []
    for path in mcaps:
        for message in read_messages(path):
            if message.schema is not None:
                recorded[message.topic] = (message.schema.name, bytes(message.schema.data))
            for name, kind in SAMPLE_TYPES.items():
                if message.topic.startswith(f"/{name}/") and isinstance(message.record, kind):
                    counts[name] += 1
            if message.topic == "/status":
                statuses.append(json.loads(message.payload))
    # the same topics with the same schemas, byte for byte, as the recording
    for channel in channels.values():
        import base64

        topic = channel["topic"]
        assert topic in recorded, topic
        name, data = recorded[topic]
        assert channel["schemaName"] == name, topic
        if channel["schemaEncoding"] == "protobuf":
            assert base64.b64decode(channel["schema"]) == data, topic
    # live poses and fixes, decoded with the advertised descriptors
    pose = decoded["/pose"][-1]
    assert 50.9 < pose.lat_rad * 180 / 3.141592653589793 < 51.3  # the Calgary lot
    assert pose.sigma_north_m > 0 and pose.model_set
    fix = decoded["/gps/fix"][-1]
    assert fix.lat_rad != 0
    location = decoded["/pose/location"][-1]
    assert 50.9 < location.latitude < 51.3 and len(location.position_covariance) == 9
    # the stuck client lost messages, counted, and the recording lost nothing
    final = statuses[-1]["foxglove"]
    assert final["client_outbox_full"] >= 1, final
    assert final["sent"] > 0 and final["errors"] == 0, final
    assert counts["imu"] == sent["imu"] and counts["gps"] == sent["gps"], (counts, sent)
    assert counts["compass"] == sent["compass"], (counts, sent)


def test_replay_streams_a_recording_to_foxglove_at_its_pace(tmp_path: Path) -> None:
    from memsnav.cli import main

    drive = tmp_path / "drive.mcap"
    assert main(["simulate", "-o", str(drive), "--duration", "20", "--seed", "3"]) == 0
    port = free_port()
    command = [sys.executable, "-m", "memsnav", "replay", str(drive), "--json", "--foxglove"]
    replay = subprocess.Popen(
        [*command, f"127.0.0.1:{port}", "--speed", "x4"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                client = _connect(port)
                break
            except OSError:
                assert replay.poll() is None, replay.communicate()
                assert time.monotonic() < deadline
                time.sleep(0.2)
        channels = _advertised(client, {"/pose", "/pose/location"}, timeout_s=40)
        pose_channel = next(c for c in channels.values() if c["topic"] == "/pose")
        client.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": 7, "channelId": pose_channel["id"]}
        ]}))  # fmt: skip
        pose_class = _message_class(pose_channel)
        times = []
        while len(times) < 10:
            message = client.recv(timeout=10)
            if isinstance(message, bytes) and message[0] == 1:
                subscription, log_time = struct.unpack_from("<IQ", message, 1)
                assert subscription == 7
                pose = pose_class.FromString(message[13:])
                assert log_time == pose.time_ns  # a pose's log time is its own time
                times.append((time.monotonic(), pose.time_ns))
        client.close()
        out, err = replay.communicate(timeout=120)
    finally:
        if replay.poll() is None:
            replay.kill()
            replay.wait()
    assert replay.returncode == 0, err
    # paced: x4 the recording's time, not as fast as it can
    (wall0, data0), (wall1, data1) = times[0], times[-1]
    assert (data1 - data0) / 1e9 / (wall1 - wall0) < 8.0
    report = json.loads(out)
    assert report["foxglove"]["sent"] >= 10 and report["output"] is None
