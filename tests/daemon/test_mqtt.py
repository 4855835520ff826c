"""The MQTT publisher against a real mosquitto: delivery, outage, bounded queue, resume."""

from __future__ import annotations

import asyncio
import json

import aiomqtt

from daemon.config import MqttConfig
from daemon.mqtt import MqttPublisher
from tests.support.broker import Broker


async def _collect(broker: Broker, topic: str, out: list[dict[str, object]]) -> None:
    while True:
        try:
            async with aiomqtt.Client(broker.host, broker.port) as client:
                await client.subscribe(topic, qos=1)
                async for message in client.messages:
                    assert isinstance(message.payload, bytes)
                    out.append(
                        {"topic": str(message.topic), "retain": message.retain,
                         **json.loads(message.payload)}
                    )  # fmt: skip
        except aiomqtt.MqttError:
            await asyncio.sleep(0.05)  # back before the publisher (reconnect_s 1 s)


async def _until(predicate: object, timeout_s: float = 10.0) -> None:
    assert callable(predicate)
    async with asyncio.timeout(timeout_s):
        while not predicate():
            await asyncio.sleep(0.02)


def test_publish_outage_and_resume(broker: Broker) -> None:
    async def main() -> None:
        config = MqttConfig(host=broker.host, port=broker.port, queue_size=50, reconnect_s=1.0)
        pub = MqttPublisher(config, "car1")
        got: list[dict[str, object]] = []
        sub = asyncio.create_task(_collect(broker, "memsnav/car1/#", got))
        task = asyncio.create_task(pub.run())
        await _until(lambda: pub.stats.connected)
        await asyncio.sleep(0.3)  # the subscriber is in
        pub.publish_status(b'{"state":"running"}')
        for i in range(20):
            pub.publish("pose", json.dumps({"i": i}).encode())
        await _until(lambda: sum(1 for m in got if m["topic"].endswith("/pose")) == 20)

        broker.stop()  # the broker goes away: publishing must not block or raise
        await _until(lambda: not pub.stats.connected)
        for i in range(20, 120):
            pub.publish("pose", json.dumps({"i": i}).encode())
        assert pub.queued == 50 and pub.stats.dropped_queue_full == 50
        broker.start()
        await _until(lambda: any(m.get("i") == 119 for m in got), 15.0)
        seen = [m["i"] for m in got if m["topic"].endswith("/pose")]
        # Everything before the outage, then the newest 50 (the oldest were dropped), in order.
        assert seen[:20] == list(range(20))
        assert seen[-50:] == list(range(70, 120))
        assert pub.stats.connects >= 2 and pub.stats.disconnects >= 1
        assert any(m["topic"] == "memsnav/car1/status" for m in got)
        task.cancel()
        sub.cancel()
        await asyncio.gather(task, sub, return_exceptions=True)

    asyncio.run(main())


def test_clean_offline_status_is_retained(broker: Broker) -> None:
    async def main() -> None:
        pub = MqttPublisher(MqttConfig(host=broker.host, port=broker.port), "van")
        assert await pub.say_offline("stopped")
        got: list[dict[str, object]] = []
        sub = asyncio.create_task(_collect(broker, "memsnav/van/status", got))
        await _until(lambda: bool(got))
        assert got[0]["retain"] is True and got[0]["state"] == "offline"
        assert got[0]["reason"] == "stopped"
        sub.cancel()
        await asyncio.gather(sub, return_exceptions=True)

    asyncio.run(main())
