"""``memsnav replay --mqtt URL``: the replay's poses on the broker, as the daemon publishes them.

The daemon's own :class:`daemon.mqtt.MqttPublisher` (bounded queue, aiomqtt
reconnect loop) runs on an asyncio loop in a thread of its own; the replay
hands it each pose from its thread through ``call_soon_threadsafe``, so the
replay never waits for the broker.  Topics and payloads are the daemon's
(``<prefix>/<vehicle>/pose``, :func:`daemon.payloads.pose_payload`).
"""

from __future__ import annotations

import asyncio
import dataclasses
import threading
import time
import urllib.parse

from daemon import payloads
from daemon.config import Config
from daemon.mqtt import MqttPublisher
from daemon.pipeline import NullOutput
from fusion.pose import Pose


def broker_from_url(url: str) -> tuple[str, int, bool]:
    """``mqtt://host[:port]`` or ``mqtts://host[:port]`` -> (host, port, tls)."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme not in ("mqtt", "mqtts", "tcp") or not parts.hostname:
        raise ValueError(f"--mqtt {url!r}: expected mqtt://HOST[:PORT] or mqtts://HOST[:PORT]")
    tls = parts.scheme == "mqtts"
    try:
        port = parts.port or (8883 if tls else 1883)
    except ValueError:
        raise ValueError(f"--mqtt {url!r}: bad port") from None
    return parts.hostname, port, tls


class PosePublisher(NullOutput):
    """A pipeline output publishing poses to MQTT from a background event loop."""

    def __init__(self, url: str, config: Config) -> None:
        host, port, tls = broker_from_url(url)
        mqtt = dataclasses.replace(config.mqtt, enabled=True, host=host, port=port, tls=tls)
        self.publisher = MqttPublisher(mqtt, config.daemon.vehicle)
        self._loop = asyncio.new_event_loop()
        self._task: asyncio.Task[None] | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="replay-mqtt", daemon=True)
        self._thread.start()
        self._ready.wait()

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._task = self._loop.create_task(self.publisher.run())
        self._loop.call_soon(self._ready.set)
        self._loop.run_forever()

    # -- PipelineOutput ---------------------------------------------------------------

    def on_pose(self, pose: Pose) -> None:
        data = payloads.dumps(payloads.pose_payload(pose))
        self._loop.call_soon_threadsafe(self.publisher.publish, payloads.POSE, data)

    # -- end --------------------------------------------------------------------------

    def close(self, drain_timeout_s: float = 5.0) -> None:
        """Wait (a bounded time) for the queue to drain, then stop the loop."""
        deadline = time.monotonic() + drain_timeout_s
        while self.publisher.queued and time.monotonic() < deadline:
            time.sleep(0.02)

        def stop() -> None:
            if self._task is None or self._task.done():
                self._loop.stop()
                return
            self._task.add_done_callback(lambda _: self._loop.stop())
            self._task.cancel()

        self._loop.call_soon_threadsafe(stop)
        self._thread.join(timeout=5.0)
        if not self._thread.is_alive():
            self._loop.close()

    def stats(self) -> dict[str, object]:
        return self.publisher.as_dict()
