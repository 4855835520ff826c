"""A private mosquitto broker on a free loopback port: for ``memsnav demo``, tests, benches.

    with Broker(tmp_path) as broker:        # starts, waits until it accepts connections
        ... broker.port ...
        broker.stop(); broker.start()       # a broker outage, same port

Raises :class:`BrokerMissingError` with a clear message when mosquitto is not
installed (``./dev setup`` installs it).  The generated configuration listens on 127.0.0.1 only,
anonymous, no persistence, logging to the broker's own log file.

:func:`subscribe` is the listening side for the same users: every message on a topic
to a callback, reconnecting through broker outages, until a stop event is set.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType

import aiomqtt


class BrokerMissingError(RuntimeError):
    pass


def mosquitto_path() -> str:
    for candidate in ("mosquitto", "/usr/sbin/mosquitto"):
        found = shutil.which(candidate)
        if found:
            return found
    raise BrokerMissingError(
        "mosquitto is not installed: install it (apt-get install mosquitto, or ./dev setup)"
    )


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:  # the kernel picks one
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class Broker:
    def __init__(
        self,
        directory: str | Path | None = None,
        port: int | None = None,
        *,
        tls: tuple[Path, Path, Path] | None = None,
        users: dict[str, str] | None = None,
        acl: str | None = None,
    ) -> None:
        """``tls``: (CA, server certificate, server key) PEM files; ``users``: name -> password
        (then anonymous clients are refused); ``acl``: the text of a mosquitto ACL file."""
        self.binary = mosquitto_path()
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if directory is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="memsnav-broker-")
            directory = self._tmp.name
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.port = port or free_port()
        self.host = "127.0.0.1"
        self.config_path = self.directory / "mosquitto.conf"
        self.log_path = self.directory / "mosquitto.log"
        lines = [f"listener {self.port} 127.0.0.1"]
        if os.geteuid() == 0:
            lines.append("user root")  # else it drops to 'mosquitto' and cannot read our files
        if tls is not None:
            ca, cert, key = tls
            lines += [f"cafile {ca}", f"certfile {cert}", f"keyfile {key}"]
        if users:
            passwd = self.directory / "passwd"
            passwd.write_text("")
            for name, password in users.items():
                subprocess.run(
                    [shutil.which("mosquitto_passwd") or "mosquitto_passwd", "-b", str(passwd),
                     name, password],
                    check=True, capture_output=True,
                )  # fmt: skip
            lines += ["allow_anonymous false", f"password_file {passwd}"]
        else:
            lines.append("allow_anonymous true")
        if acl is not None:
            acl_path = self.directory / "acl"
            acl_path.write_text(acl)
            lines.append(f"acl_file {acl_path}")
        self.config_path.write_text(
            "\n".join(lines) + "\n"
            "persistence false\n"
            f"log_dest file {self.log_path}\n"
            "log_type error\nlog_type warning\nlog_type notice\n"
            "max_queued_messages 100000\n"
        )
        self._proc: subprocess.Popen[bytes] | None = None

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def start(self, timeout_s: float = 10.0) -> None:
        if self.running:
            return
        self._proc = subprocess.Popen(
            [self.binary, "-c", str(self.config_path)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._proc.poll() is not None:
                err = self._proc.stderr.read().decode() if self._proc.stderr else ""
                log = self.log_path.read_text() if self.log_path.exists() else ""
                raise RuntimeError(f"mosquitto exited at start: {err}{log}")
            with (
                contextlib.suppress(OSError),
                socket.create_connection((self.host, self.port), timeout=0.2),
            ):
                return
            time.sleep(0.02)
        self.stop()
        raise RuntimeError(f"mosquitto did not listen on port {self.port} within {timeout_s} s")

    def stop(self) -> None:
        """Kill the broker (an outage: clients see the connection drop)."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.kill()
        proc.wait(5)
        if proc.stderr:
            proc.stderr.close()

    def __enter__(self) -> Broker:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
        if self._tmp is not None:
            self._tmp.cleanup()


async def subscribe(
    host: str,
    port: int,
    topic: str,
    on_message: Callable[[aiomqtt.Message], None],
    *,
    qos: int = 0,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    retry_s: float = 0.1,
) -> None:
    """Hand every message on ``topic`` to ``on_message`` until ``stop`` is set (or the task
    is cancelled), connecting again ``retry_s`` after the broker goes away.  ``ready`` is set
    once the first subscription stands."""
    while stop is None or not stop.is_set():
        try:
            async with aiomqtt.Client(host, port) as client:
                await client.subscribe(topic, qos=qos)
                if ready is not None:
                    ready.set()
                while stop is None or not stop.is_set():
                    try:
                        async with asyncio.timeout(0.2):  # look at ``stop`` now and then
                            message = await anext(aiter(client.messages))
                    except TimeoutError:
                        continue
                    on_message(message)
        except aiomqtt.MqttError:
            await asyncio.sleep(retry_s)
