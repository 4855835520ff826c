"""The MQTT publisher: a bounded outgoing queue and aiomqtt's reconnect pattern.

``publish()`` never blocks and never raises: it appends to a bounded queue
(when full, the oldest message is dropped and counted), so the pipeline goes
on whatever the broker does.  One task (:meth:`MqttPublisher.run`) owns the
connection: ``async with aiomqtt.Client(...)`` publishes the queue in order;
on ``MqttError`` the message in flight goes back to the head of the queue,
the task waits ``reconnect_s`` and connects again (the client is reusable,
not reentrant).  The status topic is retained, its last will says
``offline``, and only the newest status waits (older ones are superseded).

The client speaks MQTT 5, so a broker that refuses a publish (its ACL: PUBACK
reason code >= 0x80, for QoS 1 and 2; a QoS 0 message is dropped unseen) says
so: the message is counted in ``denied`` (not sent again), and the first
refusal on each topic is one warning.
"""

from __future__ import annotations

import asyncio
import errno
import logging
import ssl
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import aiomqtt
from paho.mqtt.properties import Properties
from paho.mqtt.reasoncodes import ReasonCode

from daemon import payloads
from daemon.config import MqttConfig, read_secret_file

log = logging.getLogger("memsnav.mqtt")


@dataclass(frozen=True, slots=True)
class Outgoing:
    topic: str
    payload: bytes
    qos: int
    retain: bool = False


@dataclass(slots=True)
class MqttStats:
    connected: bool = False
    connects: int = 0
    disconnects: int = 0
    published: int = 0
    dropped_queue_full: int = 0
    failed_connects: int = 0  # attempts that never connected
    denied: int = 0  # publishes the broker refused (its ACL), not sent again
    last_error: str | None = None  # of the last failure; None while connected
    published_by_topic: dict[str, int] = field(default_factory=dict)
    denied_by_topic: dict[str, int] = field(default_factory=dict)

    def as_dict(self, queued: int) -> dict[str, object]:
        return {
            "connected": self.connected,
            "connects": self.connects,
            "disconnects": self.disconnects,
            "published": self.published,
            "queued": queued,
            "dropped_queue_full": self.dropped_queue_full,
            "failed_connects": self.failed_connects,
            "denied": self.denied,
            "denied_topics": dict(self.denied_by_topic),
            "last_error": self.last_error,
        }


class MqttPublisher:
    def __init__(self, config: MqttConfig, vehicle: str) -> None:
        self.config = config
        self.vehicle = vehicle
        self.stats = MqttStats()
        self._queue: deque[Outgoing] = deque()
        self._status: Outgoing | None = None  # newest status, published before the queue
        self._wake = asyncio.Event()
        self._password = password(config)
        self._key_password = key_password(config)
        self._ack: ReasonCode | None = None  # of the publish in flight (one at a time)

    def topic(self, name: str) -> str:
        return payloads.topic(self.config.topic_prefix, self.vehicle, name)

    # -- called by the pipeline's outputs: cheap, never blocks -----------------

    def publish(self, name: str, payload: bytes, qos: int | None = None) -> None:
        message = Outgoing(self.topic(name), payload, self.config.qos if qos is None else qos)
        if len(self._queue) >= self.config.queue_size:
            self._queue.popleft()
            self.stats.dropped_queue_full += 1
        self._queue.append(message)
        self._wake.set()

    def publish_status(self, payload: bytes) -> None:
        self._status = Outgoing(self.topic(payloads.STATUS), payload, qos=1, retain=True)
        self._wake.set()

    @property
    def queued(self) -> int:
        return len(self._queue) + (self._status is not None)

    def as_dict(self) -> dict[str, object]:
        return self.stats.as_dict(self.queued)

    # -- the connection task ------------------------------------------------------

    def client(self) -> aiomqtt.Client:
        cfg = self.config
        will = aiomqtt.Will(
            self.topic(payloads.STATUS),
            payloads.offline_payload(self.vehicle, "connection lost"),
            qos=1,
            retain=True,
        )
        tls = tls_parameters(cfg, self._key_password)
        return aiomqtt.Client(
            cfg.host,
            cfg.port,
            username=cfg.username,
            password=self._password,
            identifier=cfg.client_id or f"memsnav-{self.vehicle}",
            protocol=aiomqtt.ProtocolVersion.V5,
            will=will,
            keepalive=cfg.keepalive_s,
            tls_params=tls,
            timeout=10.0,
        )

    def _watch_acks(self, client: aiomqtt.Client) -> None:
        """Keep the reason code of each PUBACK: aiomqtt (2.5) drops it, so its paho
        callback is wrapped (the send loop has one publish in flight at a time)."""
        paho = client._client  # private: aiomqtt has no public hook for it
        forward: Callable[..., None] | None = paho.on_publish

        def on_publish(
            paho_client: Any, userdata: Any, mid: int, code: ReasonCode, props: Properties
        ) -> None:
            self._ack = code
            if forward is not None:
                forward(paho_client, userdata, mid, code, props)

        paho.on_publish = on_publish

    async def run(self) -> None:
        """Connect, publish, reconnect; forever (cancel to stop)."""
        quiet_closed_socket_race(asyncio.get_running_loop())
        while True:
            try:
                client = self.client()
                self._watch_acks(client)
                async with client:
                    self.stats.connected = True
                    self.stats.connects += 1
                    self.stats.last_error = None
                    log.info("connected to %s:%d", self.config.host, self.config.port)
                    # Iterating the (unsubscribed) message stream is how aiomqtt reports
                    # a lost connection while there is nothing to send.
                    async with asyncio.TaskGroup() as tasks:
                        tasks.create_task(_until_disconnected(client))
                        tasks.create_task(self._send_loop(client))
            except* aiomqtt.MqttError as group:
                exc = group.exceptions[0]
                if self.stats.connected:
                    self.stats.disconnects += 1
                    log.warning("broker connection lost: %s", exc)
                elif self.stats.last_error is None:  # the first failure of an outage
                    log.warning(
                        "broker %s:%d not reachable: %s", self.config.host, self.config.port, exc
                    )
                else:
                    log.debug("broker not reachable: %s", exc)
                if not self.stats.connected:
                    self.stats.failed_connects += 1
                self.stats.last_error = str(exc) or type(exc).__name__
            finally:
                self.stats.connected = False
            await asyncio.sleep(self.config.reconnect_s)

    async def _send_loop(self, client: aiomqtt.Client) -> None:
        while True:
            message = self._next()
            if message is None:
                self._wake.clear()
                await self._wake.wait()
                continue
            self._ack = None
            try:
                await client.publish(
                    message.topic, message.payload, qos=message.qos, retain=message.retain
                )
            except BaseException:
                # a lost connection cancels this task from the task group while the
                # publish waits: the message was not confirmed, so it is sent again
                self._put_back(message)
                raise
            ack = self._take_ack()
            if ack is not None and ack.is_failure:
                self._denied(message.topic, ack)
                continue
            self.stats.published += 1
            by_topic = self.stats.published_by_topic
            by_topic[message.topic] = by_topic.get(message.topic, 0) + 1

    def _take_ack(self) -> ReasonCode | None:
        ack, self._ack = self._ack, None
        return ack

    def _denied(self, topic: str, code: ReasonCode) -> None:
        self.stats.denied += 1
        by_topic = self.stats.denied_by_topic
        by_topic[topic] = by_topic.get(topic, 0) + 1
        if by_topic[topic] == 1:  # one warning per topic; the count goes on in the status
            log.warning(
                "the broker refuses publishes on %s: %s (reason code 0x%02x; its ACL?)",
                topic, code, code.value,
            )  # fmt: skip

    def _next(self) -> Outgoing | None:
        if self._status is not None:
            message, self._status = self._status, None
            return message
        return self._queue.popleft() if self._queue else None

    def _put_back(self, message: Outgoing) -> None:
        if message.retain:
            if self._status is None:
                self._status = message
        else:
            self._queue.appendleft(message)

    async def say_offline(self, reason: str, timeout_s: float = 2.0) -> bool:
        """Clean stop: a retained offline status (the will is only for lost connections)."""
        try:
            async with asyncio.timeout(timeout_s):
                async with self.client() as client:
                    await client.publish(
                        self.topic(payloads.STATUS),
                        payloads.offline_payload(self.vehicle, reason),
                        qos=1,
                        retain=True,
                    )
        except (aiomqtt.MqttError, TimeoutError, OSError) as exc:
            log.warning("could not publish the offline status: %s", str(exc) or repr(exc))
            return False
        return True


async def _until_disconnected(client: aiomqtt.Client) -> None:
    async for _ in client.messages:
        pass
    raise aiomqtt.MqttError("disconnected")


def _secret(value: str | None, path: str | None, key: str) -> str | None:
    """The secret given in the config, or read from its file (checked by preflight)."""
    return read_secret_file(path, key) if path is not None else value


def tls_parameters(
    cfg: MqttConfig, key_password: str | None = None
) -> aiomqtt.TLSParameters | None:
    """``[mqtt]``'s TLS settings for aiomqtt (the daemon and ``memsnav monitor``)."""
    if not cfg.tls:
        return None
    return aiomqtt.TLSParameters(
        ca_certs=cfg.ca_file,
        certfile=cfg.cert_file,
        keyfile=cfg.key_file,
        keyfile_password=key_password,
        cert_reqs=ssl.CERT_REQUIRED,
    )


def password(config: MqttConfig) -> str | None:
    """``[mqtt]``'s password, from the config or its file (the daemon and the monitor)."""
    return _secret(config.password, config.password_file, "mqtt.password_file")


def key_password(config: MqttConfig) -> str | None:
    """The TLS key's passphrase, from the config or its file."""
    return _secret(config.key_password, config.key_password_file, "mqtt.key_password_file")


def quiet_closed_socket_race(loop: asyncio.AbstractEventLoop) -> None:
    """One warning line, not an error with a traceback, for a known aiomqtt (2.5) race.

    aiomqtt hands the broker's socket to the loop (``add_reader`` / ``add_writer``)
    from a thread-safe callback; when the connection drops before that callback runs,
    it meets a closed descriptor and the loop logs an error, although the client just
    reconnects.  Every other error goes to the handler the loop had.
    """
    previous = loop.get_exception_handler()
    if getattr(previous, "quiets_socket_race", False):
        return  # installed by an earlier run() of this loop

    def handler(loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
        exc = context.get("exception")
        handle = context.get("handle")
        callback = getattr(handle, "_callback", None)
        args = getattr(handle, "_args", None) or (None,)
        closed = (isinstance(exc, OSError) and exc.errno == errno.EBADF) or (
            isinstance(exc, ValueError) and args[0] == -1  # closed before fileno() was read
        )
        if closed and callback in (loop.add_reader, loop.add_writer):
            log.warning("broker socket closed before the loop watched it (%s)", exc)
            return
        if previous is not None:
            previous(loop, context)
        else:
            loop.default_exception_handler(context)

    handler.quiets_socket_race = True  # type: ignore[attr-defined]
    loop.set_exception_handler(handler)
