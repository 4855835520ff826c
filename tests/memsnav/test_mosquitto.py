"""memsnav.mosquitto: the private broker and the reconnecting subscriber, on a real mosquitto."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable
from pathlib import Path

import aiomqtt

from memsnav.mosquitto import subscribe
from tests.support.broker import Broker


def _publish(broker: Broker, payloads: list[bytes]) -> None:
    async def main() -> None:
        async with aiomqtt.Client(broker.host, broker.port) as client:
            for payload in payloads:
                await client.publish("memsnav/t/pose", payload, qos=1)

    asyncio.run(main())


def _wait_for(condition: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return False


def test_subscriber_delivers_in_order_through_a_broker_outage_and_stops(tmp_path: Path) -> None:
    with Broker(tmp_path) as broker:
        got: list[bytes] = []
        ready, stop = threading.Event(), threading.Event()

        def keep(message: aiomqtt.Message) -> None:
            assert isinstance(message.payload, bytes)
            got.append(message.payload)

        def listen() -> None:
            asyncio.run(
                subscribe(broker.host, broker.port, "memsnav/t/#", keep, stop=stop, ready=ready)
            )

        thread = threading.Thread(target=listen, daemon=True)
        thread.start()
        assert ready.wait(10)
        _publish(broker, [b"a0", b"a1", b"a2"])
        assert _wait_for(lambda: len(got) == 3)
        broker.stop()  # an outage: the subscriber keeps trying
        time.sleep(0.3)
        ready.clear()
        broker.start()
        assert ready.wait(10)  # subscribed again on its own
        _publish(broker, [b"b0", b"b1"])
        assert _wait_for(lambda: len(got) == 5)
        assert got == [b"a0", b"a1", b"a2", b"b0", b"b1"]
        stop.set()
        thread.join(5)
        assert not thread.is_alive()
