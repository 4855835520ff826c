"""The MQTT publisher against a real mosquitto: delivery, outage, bounded queue, resume."""

from __future__ import annotations

import asyncio
import gc
import json
import logging
import os
import subprocess
from dataclasses import replace
from pathlib import Path

import aiomqtt
import pytest

from daemon.config import MqttConfig
from daemon.mqtt import MqttPublisher, quiet_closed_socket_race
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
        gc.collect()  # clients of refused connections go while their loop still runs

    asyncio.run(main())


def test_no_message_is_lost_in_flight_when_the_connection_drops(broker: Broker) -> None:
    # A lost connection cancels the send task while a publish waits for the broker:
    # that message goes back to the head of the queue (it was lost, uncounted, once
    # per disconnect). Every message is then published, queued or counted as dropped.
    async def main() -> None:
        config = MqttConfig(
            host=broker.host, port=broker.port, queue_size=10_000, reconnect_s=0.2, qos=1
        )
        pub = MqttPublisher(config, "car1")
        task = asyncio.create_task(pub.run())
        await _until(lambda: pub.stats.connected)
        sent = 0

        async def produce() -> None:  # poses keep coming while the broker goes and comes
            nonlocal sent
            while True:
                pub.publish("pose", json.dumps({"i": sent}).encode())
                sent += 1
                await asyncio.sleep(0.001)

        producer = asyncio.create_task(produce())
        for _ in range(4):
            await asyncio.sleep(0.2)
            broker.stop()
            await _until(lambda: not pub.stats.connected)
            broker.start()
            await _until(lambda: pub.stats.connected)
        producer.cancel()
        await asyncio.gather(producer, return_exceptions=True)
        await _until(lambda: pub.queued == 0, 15.0)
        assert pub.stats.disconnects >= 4
        assert pub.stats.dropped_queue_full == 0
        assert pub.stats.published_by_topic["memsnav/car1/pose"] >= sent
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        gc.collect()

    asyncio.run(main())


def test_a_broker_never_reached_is_a_warning_and_counted(
    broker: Broker, caplog: pytest.LogCaptureFixture
) -> None:
    async def main() -> MqttPublisher:
        broker.stop()
        config = MqttConfig(host=broker.host, port=broker.port, reconnect_s=0.1)
        pub = MqttPublisher(config, "car1")
        task = asyncio.create_task(pub.run())
        await _until(lambda: pub.stats.failed_connects >= 3)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        gc.collect()
        return pub

    with caplog.at_level(logging.DEBUG, logger="memsnav"):
        pub = asyncio.run(main())
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "not reachable" in warnings[0].getMessage()
    assert pub.stats.connects == 0 and pub.stats.last_error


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
        gc.collect()

    asyncio.run(main())


def _certificates(directory: Path) -> tuple[Path, Path, Path]:
    """A throw-away CA and a server certificate for 127.0.0.1, made with openssl."""
    ca_key, ca, key, csr, cert = (
        directory / n for n in ("ca.key", "ca.pem", "server.key", "server.csr", "server.pem")
    )
    ext = directory / "ext.cnf"
    ext.write_text("subjectAltName=IP:127.0.0.1\n")
    for cmd in (
        ["req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", "/CN=test CA",
         "-keyout", ca_key, "-out", ca],
        ["req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=127.0.0.1", "-keyout", key,
         "-out", csr],
        ["x509", "-req", "-in", csr, "-CA", ca, "-CAkey", ca_key, "-CAcreateserial", "-days",
         "2", "-extfile", ext, "-out", cert],
    ):  # fmt: skip
        subprocess.run(["openssl", *map(str, cmd)], check=True, capture_output=True)
    return ca, cert, key


def test_tls_with_username_and_password_file(tmp_path: Path) -> None:
    ca, cert, key = _certificates(tmp_path)
    secret = tmp_path / "mqtt.password"
    secret.write_text("s3cret\n")
    with Broker(tmp_path / "tls-broker", tls=(ca, cert, key), users={"car": "s3cret"}) as broker:

        async def main() -> None:
            config = MqttConfig(
                host=broker.host, port=broker.port, tls=True, ca_file=str(ca),
                username="car", password_file=str(secret), qos=1, reconnect_s=0.2,
            )  # fmt: skip
            pub = MqttPublisher(config, "tls")
            task = asyncio.create_task(pub.run())
            await _until(lambda: pub.stats.connected)
            tls = aiomqtt.TLSParameters(ca_certs=str(ca))
            async with aiomqtt.Client(
                broker.host, broker.port, username="car", password="s3cret", tls_params=tls
            ) as client:
                await client.subscribe("memsnav/tls/pose", qos=1)
                pub.publish("pose", b'{"i": 1}')
                async with asyncio.timeout(5):
                    message = await anext(aiter(client.messages))
            assert message.payload == b'{"i": 1}'
            # A wrong password is refused: the publisher keeps retrying, never connects.
            bad = MqttPublisher(replace(config, password_file=None, password="wrong"), "tls")
            bad_task = asyncio.create_task(bad.run())
            await asyncio.sleep(1.0)
            assert not bad.stats.connected and bad.stats.last_error
            for t in (task, bad_task):
                t.cancel()
            await asyncio.gather(task, bad_task, return_exceptions=True)
            gc.collect()  # clients of refused connections go while their loop still runs

        asyncio.run(main())


def test_the_closed_socket_race_is_one_warning_and_other_errors_stay_errors(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """aiomqtt's add_writer on a socket closed before the loop ran it (seen in the
    end-to-end test's broker outage as an error with a traceback): one warning line."""
    loop = asyncio.new_event_loop()  # first: its own descriptors must not reuse the number
    read_fd, write_fd = os.pipe()
    os.close(read_fd)
    os.close(write_fd)  # a descriptor number that is closed now, as the broker's socket was
    try:
        quiet_closed_socket_race(loop)
        quiet_closed_socket_race(loop)  # a restarted publisher: installed once

        def fails() -> None:
            raise ValueError("a real bug")

        with caplog.at_level(logging.WARNING):
            loop.call_soon(loop.add_writer, write_fd, lambda: None)
            loop.call_soon(loop.add_reader, -1, lambda: None)  # closed before fileno()
            loop.call_soon(fails)
            loop.call_soon(loop.stop)
            loop.run_forever()
    finally:
        loop.close()
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    errors = [r for r in caplog.records if r.levelno == logging.ERROR]
    assert len(warnings) == 2
    assert all("closed before the loop watched it" in w.message for w in warnings)
    assert all(w.exc_info is None for w in warnings)  # no traceback
    assert len(errors) == 1 and errors[0].exc_info is not None  # the bug keeps its traceback
    assert isinstance(errors[0].exc_info[1], ValueError)


def test_publishes_the_broker_denies_are_counted_and_warned_once_per_topic(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # mosquitto with a password file and an ACL that lets "car" write its status and
    # poses but not its GPS fixes: over MQTT 3.1.1 those were "published", silently lost.
    acl = "user car\ntopic write memsnav/car1/status\ntopic write memsnav/car1/pose\n"
    with Broker(tmp_path / "acl-broker", users={"car": "pw-7f3a"}, acl=acl) as broker:

        async def main() -> MqttPublisher:
            config = MqttConfig(
                host=broker.host, port=broker.port, username="car", password="pw-7f3a",
                qos=1, reconnect_s=0.2,
            )  # fmt: skip
            pub = MqttPublisher(config, "car1")
            task = asyncio.create_task(pub.run())
            await _until(lambda: pub.stats.connected)
            pub.publish_status(b'{"state":"running"}')
            for i in range(5):
                pub.publish("pose", json.dumps({"i": i}).encode())
                pub.publish("gps/fix", json.dumps({"i": i}).encode())
            await _until(lambda: pub.queued == 0 and pub.stats.published + pub.stats.denied == 11)
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            gc.collect()
            return pub

        with caplog.at_level(logging.WARNING, logger="memsnav"):
            pub = asyncio.run(main())
    assert pub.stats.denied == 5
    assert pub.stats.denied_by_topic == {"memsnav/car1/gps/fix": 5}
    assert pub.stats.published_by_topic == {"memsnav/car1/status": 1, "memsnav/car1/pose": 5}
    status = pub.as_dict()
    assert status["denied"] == 5 and status["denied_topics"] == {"memsnav/car1/gps/fix": 5}
    warnings = [r.getMessage() for r in caplog.records if "refuses" in r.getMessage()]
    assert len(warnings) == 1  # one per topic, not one per message
    assert "memsnav/car1/gps/fix" in warnings[0] and "0x87" in warnings[0]  # Not authorized
    assert "pw-7f3a" not in caplog.text
