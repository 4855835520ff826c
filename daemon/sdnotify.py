"""The systemd notify protocol, done directly: one datagram per state change.

``NOTIFY_SOCKET`` names a Unix datagram socket (a path, or ``@name`` for the
abstract namespace); each message is newline-separated ``KEY=VALUE`` lines
(``READY=1``, ``STATUS=...``, ``WATCHDOG=1``, ``STOPPING=1``).  Outside
systemd (no ``NOTIFY_SOCKET``) every call is a no-op returning False.
``WATCHDOG_USEC`` (and ``WATCHDOG_PID``, when set, must be ours) gives the
watchdog period; we pet at half of it, and only while healthy.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


class Notifier:
    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET", "")
        if address.startswith("@"):
            address = "\0" + address[1:]
        self.address = address or None
        self.watchdog_interval_s = _watchdog_interval_s(env)
        self.sent = 0
        self.errors = 0

    @property
    def enabled(self) -> bool:
        return self.address is not None

    def notify(self, **fields: str | int) -> bool:
        """Send ``KEY=VALUE`` lines, e.g. ``notify(READY=1, STATUS="running")``."""
        if self.address is None:
            return False
        lines = "\n".join(f"{key}={_one_line(str(value))}" for key, value in fields.items())
        try:
            # Non-blocking: a full or stuck receiver must never stall the event loop.
            with socket.socket(
                socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC | socket.SOCK_NONBLOCK
            ) as sock:
                sock.sendto(lines.encode(), self.address)
        except OSError:
            self.errors += 1  # systemd gone, socket unreachable or full: never fatal
            return False
        self.sent += 1
        return True

    def ready(self, status: str) -> bool:
        return self.notify(READY=1, STATUS=status)

    def status(self, status: str) -> bool:
        return self.notify(STATUS=status)

    def watchdog(self) -> bool:
        return self.notify(WATCHDOG=1)

    def stopping(self, status: str = "stopping") -> bool:
        return self.notify(STOPPING=1, STATUS=status)

    def reloading_logs(self) -> bool:
        return self.notify(STATUS="reopening logs, rotating the recording")


def _one_line(text: str) -> str:
    return text.replace("\n", " ")


def _watchdog_interval_s(env: Mapping[str, str]) -> float | None:
    usec, pid = env.get("WATCHDOG_USEC"), env.get("WATCHDOG_PID")
    if not usec:
        return None
    try:
        if pid and int(pid) != os.getpid():
            return None  # meant for another process (we were forked by the real target)
        return int(usec) / 2e6
    except ValueError:
        return None
