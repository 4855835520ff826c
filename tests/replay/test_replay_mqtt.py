"""``memsnav replay --mqtt``: the replay's poses reach a real mosquitto broker."""

from __future__ import annotations

import asyncio
import json
import threading
from pathlib import Path

import aiomqtt
import pytest

from memsnav.cli import main
from memsnav.mosquitto import Broker
from recorder.reader import read_messages
from replay.mqtt import broker_from_url
from tests.replay.test_replay_daemon import make_daemon_recording


def test_broker_url() -> None:
    assert broker_from_url("mqtt://127.0.0.1:1999") == ("127.0.0.1", 1999, False)
    assert broker_from_url("mqtts://broker.example") == ("broker.example", 8883, True)
    assert broker_from_url("mqtt://host") == ("host", 1883, False)
    for bad in ("http://x", "mqtt://", "mqtt://h:99999"):
        with pytest.raises(ValueError, match="--mqtt"):
            broker_from_url(bad)


def test_poses_are_published(tmp_path: Path) -> None:
    recording = tmp_path / "drive.mcap"
    make_daemon_recording(recording, seed=4, duration_s=20.0)
    expected = sum(1 for _ in read_messages(recording, topics=["/pose"]))
    with Broker(tmp_path / "broker") as broker:
        received: list[dict[str, object]] = []
        subscribed = threading.Event()
        done = threading.Event()

        async def subscribe() -> None:
            async with aiomqtt.Client("127.0.0.1", broker.port) as client:
                await client.subscribe("memsnav/test/pose", qos=1)
                subscribed.set()
                async with asyncio.timeout(30):
                    async for message in client.messages:
                        assert isinstance(message.payload, bytes)
                        received.append(json.loads(message.payload))
                        if len(received) >= expected:
                            break
            done.set()

        thread = threading.Thread(target=lambda: asyncio.run(subscribe()), daemon=True)
        thread.start()
        assert subscribed.wait(10)
        out = tmp_path / "out.mcap"
        url = f"mqtt://127.0.0.1:{broker.port}"
        assert main(["replay", str(recording), "-o", str(out), "--mqtt", url]) == 0
        assert done.wait(30)
        thread.join(5)
    assert len(received) == expected > 50
    assert received[0]["model_set"] == "paper-ar"
    assert {"lat_deg", "lon_deg", "sigma_north_m", "time"} <= set(received[0])
