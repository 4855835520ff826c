"""Foxglove live: the pipeline's outputs on a Foxglove WebSocket server (``foxglove-sdk``).

Off by default; ``[foxglove] enabled = true`` serves, on ``listen`` (loopback by
default), the recording's own topics with its own schemas and message bytes: the
recorder's :class:`recorder.writer.FileWriter` encodes them, its MCAP writer replaced
by the server's channels (:class:`LiveWriter`), so a Foxglove layout made on a
recording works live.  The SDK speaks the ``foxglove.sdk.v1`` WebSocket subprotocol.

The server never slows the pipeline: an output call only appends to a bounded queue
(when full, the item is dropped and counted); one thread encodes and hands messages to
the SDK, which keeps a bounded outbox per client and drops a slow client's oldest
messages (counted here by the times a client's outbox filled, the SDK's own report).
Nothing is encoded while no client is subscribed, once every channel is announced.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from drivers.records import ClockState, PpsEdge, RawChunk, Record
from fusion.pose import Pose
from recorder import writer as recorder_writer

log = logging.getLogger("memsnav.foxglove")

DEFAULT_LISTEN = "127.0.0.1:8765"
SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk 0.30 accepts (not foxglove.websocket.v1)
STOP_WAIT_S = 1.0  # how long a stop waits for the clients to close
SDK_OUTBOX_LOGGER = "foxglove.websocket.connected_client.send_lossy"


def parse_listen(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:8765`` for IPv6) -> (host, port); port 0: any free one."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host or not port_text.isdigit() or int(port_text) > 65535:
        raise ValueError(f"listen {text!r}: expected HOST:PORT, e.g. {DEFAULT_LISTEN}")
    return host.removeprefix("[").removesuffix("]"), int(port_text)


@dataclass(frozen=True, slots=True)
class FoxgloveConfig:
    """``[foxglove]``: the live WebSocket server (docs/foxglove.md)."""

    enabled: bool = False
    listen: str = DEFAULT_LISTEN  # a wider bind serves the vehicle's data to that network
    raw: bool = False  # also the /<port>/raw byte channels (many small messages)
    queue_size: int = 4096  # items between the pipeline and the server's thread
    client_backlog: int = 1024  # messages the SDK holds per client; then its oldest go

    def __post_init__(self) -> None:
        parse_listen(self.listen)
        if self.queue_size < 1 or self.client_backlog < 1:
            raise ValueError("queue_size and client_backlog must be >= 1")


class _Channels:
    """The MCAP writer's registration and message calls, onto the server's channels."""

    def __init__(self, context: Any, sent: Counter[str]) -> None:
        self.context = context
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.topics: dict[int, str] = {}
        self.sent = sent

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        from foxglove import Schema  # noqa: PLC0415

        schema_id = len(self.schemas) + 1
        self.schemas[schema_id] = Schema(name=name, encoding=encoding, data=data)
        return schema_id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: Mapping[str, str]
    ) -> int:
        from foxglove import Channel  # noqa: PLC0415

        channel = Channel(
            topic,
            schema=self.schemas[schema_id],
            message_encoding=message_encoding,
            context=self.context,
            metadata=dict(metadata),
        )
        channel_id = len(self.channels) + 1
        self.channels[channel_id] = channel
        self.topics[channel_id] = topic
        return channel_id

    def add_message(
        self,
        channel_id: int,
        log_time: int,
        data: bytes,
        publish_time: int,
        sequence: int | None = None,
    ) -> None:
        channel = self.channels[channel_id]
        if channel.has_sinks():
            channel.log(data, log_time=log_time)
            self.sent[self.topics[channel_id]] += 1

    def message_counts(self) -> dict[int, int]:
        return {}

    def close(self) -> None:
        for channel in self.channels.values():
            channel.close()


class LiveWriter(recorder_writer.FileWriter):
    """A FileWriter whose messages go to the server's channels instead of a file: its
    write_* methods (the recording's topics, schemas and bytes) run unchanged.  It sets
    the state FileWriter's own constructor sets for them, without opening a file."""

    def __init__(self, channels: _Channels, to_utc: Callable[[int], int]) -> None:
        self.to_utc = to_utc
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._topics: dict[int, str] = {}
        self._raw_channel_ids: dict[str, int] = {}
        self._record_channel_ids: dict[tuple[str, type], int] = {}
        self._writer = channels  # type: ignore[assignment]
        self._add_message = channels.add_message


@dataclass(slots=True)
class FoxgloveStats:
    listening: str | None = None  # host:port once started
    subscriptions: int = 0
    sent: Counter[str] = field(default_factory=Counter)  # messages handed to the SDK, by topic
    dropped_queue_full: int = 0  # items the pipeline offered while the queue was full
    client_outbox_full: int = 0  # times a client's outbox filled (its oldest then dropped)
    errors: int = 0
    last_error: str | None = None

    def as_dict(self) -> dict[str, object]:
        return {
            "listening": self.listening,
            "subscriptions": self.subscriptions,
            "sent": sum(self.sent.values()),
            "dropped_queue_full": self.dropped_queue_full,
            "client_outbox_full": self.client_outbox_full,
            "errors": self.errors,
            "last_error": self.last_error,
        }


class _OutboxFull(logging.Handler):
    """Counts the SDK's reports of a client whose outbox filled."""

    def __init__(self, stats: FoxgloveStats) -> None:
        super().__init__(logging.INFO)
        self.stats = stats

    def emit(self, record: logging.LogRecord) -> None:
        if "full" in record.getMessage():
            self.stats.client_outbox_full += 1


_STOP = object()


class FoxgloveServer:
    """A :class:`daemon.pipeline.PipelineOutput` serving Foxglove WebSocket clients."""

    def __init__(
        self, config: FoxgloveConfig, to_utc: Callable[[int], int], name: str = "memsnav"
    ) -> None:
        self.config = config
        self.name = name
        self.stats = FoxgloveStats()
        self._queue: queue.Queue[Any] = queue.Queue(config.queue_size)
        self._server: Any = None
        self._thread: threading.Thread | None = None
        self._channels: _Channels | None = None
        self._to_utc = to_utc
        self._announced: set[tuple[str, Any]] = set()  # (kind, key) with their channels made
        self.writer: LiveWriter | None = None
        self._latest_ns: int | None = None  # of the last pose
        self._outbox_handler = _OutboxFull(self.stats)

    # -- life ---------------------------------------------------------------------

    def start(self) -> None:
        import foxglove  # noqa: PLC0415 (a native library: loaded only when enabled)

        host, port = parse_listen(self.config.listen)
        sdk_log = logging.getLogger(SDK_OUTBOX_LOGGER)
        sdk_log.addHandler(self._outbox_handler)
        if sdk_log.getEffectiveLevel() > logging.INFO:
            sdk_log.setLevel(logging.INFO)
        root = logging.getLogger()
        if not root.handlers:  # set_log_level would call basicConfig: keep stderr quiet
            root.addHandler(logging.NullHandler())
        foxglove.set_log_level(logging.INFO)  # the SDK's logs into Python's logging
        context = foxglove.Context()
        self._channels = _Channels(context, self.stats.sent)
        self.writer = LiveWriter(self._channels, self._to_utc)
        listener: Any = self  # on_subscribe/on_unsubscribe of websocket.ServerListener
        self._server = foxglove.start_server(
            name=self.name,
            host=host,
            port=port,
            context=context,
            server_listener=listener,
            message_backlog_size=self.config.client_backlog,
        )
        self.stats.listening = f"{host}:{self._server.port}"
        self._thread = threading.Thread(target=self._run, name="foxglove", daemon=True)
        self._thread.start()
        log.info("foxglove: serving ws://%s (%s)", self.stats.listening, SUBPROTOCOL)

    @property
    def port(self) -> int:
        return int(self._server.port) if self._server is not None else 0

    def close(self) -> None:
        if self._thread is not None:
            while True:  # what waits is not sent: stopping must not wait on a full queue
                try:
                    self._queue.get_nowait()
                    self.stats.dropped_queue_full += 1
                except queue.Empty:
                    break
            self._queue.put(_STOP)
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._server is not None:
            # the SDK's stop waits for every client to close, a stuck one for half a
            # minute: the daemon's stop does not wait on that
            stopper = threading.Thread(target=self._server.stop, name="foxglove-stop")
            stopper.daemon = True
            stopper.start()
            stopper.join(timeout=STOP_WAIT_S)
            self._server = None
        if self._channels is not None:
            self._channels.close()
        logging.getLogger(SDK_OUTBOX_LOGGER).removeHandler(self._outbox_handler)

    def as_dict(self) -> dict[str, object]:
        return self.stats.as_dict()

    # -- the SDK's listener (its threads) -----------------------------------------

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.stats.subscriptions += 1

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.stats.subscriptions = max(0, self.stats.subscriptions - 1)

    # -- the pipeline's calls: one append each, never blocking --------------------

    def _offer(self, key: tuple[str, Any], method: str, *args: Any) -> None:
        if self.stats.subscriptions == 0 and key in self._announced:
            return  # nobody listens, and its channels are known: nothing to encode
        try:
            self._queue.put_nowait((key, method, args))
        except queue.Full:
            self.stats.dropped_queue_full += 1

    def on_raw(self, chunk: RawChunk) -> None:
        if self.config.raw:
            self._offer(("raw", chunk.port), "write_raw", chunk)

    def on_record(self, port: str, record: Record) -> None:
        self._offer(("record", (port, type(record))), "write_record", port, record)

    def on_pps(self, edge: PpsEdge) -> None:
        self._offer(("pps", None), "write_pps", edge)

    def on_clock(self, state: ClockState) -> None:
        self._offer(("clock", None), "write_clock", state)

    def on_pose(self, pose: Pose) -> None:
        self._offer(("pose", None), "write_pose", pose)

    def on_status(self, status: dict[str, object]) -> None:
        self._offer(("status", None), "write_status", dict(status))

    # -- the server's thread ---------------------------------------------------------

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            key, method, args = item
            if method == "write_pose":
                self._latest_ns = args[0].time_ns
            elif method == "write_status" and self._latest_ns is not None:
                args = (*args, self._latest_ns)  # on the data's clock (a replay's: then)
            try:
                getattr(self.writer, method)(*args)  # LiveWriter.write_*
                self._announced.add(key)
            except Exception as exc:  # a bad value must not end the live view
                self.stats.errors += 1
                self.stats.last_error = f"{method}: {exc}"
