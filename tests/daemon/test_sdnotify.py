"""sd_notify against a real Unix datagram notify socket (path and abstract)."""

from __future__ import annotations

import os
import socket
import uuid
from pathlib import Path

from daemon.sdnotify import Notifier


def _listen(address: str) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(address)
    sock.settimeout(2.0)
    return sock


def test_ready_status_watchdog_stopping_on_a_path_socket(tmp_path: Path) -> None:
    path = str(tmp_path / "notify.sock")
    with _listen(path) as sock:
        env = {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "4000000", "WATCHDOG_PID": str(os.getpid())}
        notifier = Notifier(env)
        assert notifier.enabled and notifier.watchdog_interval_s == 2.0
        assert notifier.ready("running: imu, gps")
        assert sock.recv(4096) == b"READY=1\nSTATUS=running: imu, gps"
        assert notifier.status("degraded\nline two")
        assert sock.recv(4096) == b"STATUS=degraded line two"
        assert notifier.watchdog()
        assert sock.recv(4096) == b"WATCHDOG=1"
        assert notifier.stopping()
        assert sock.recv(4096) == b"STOPPING=1\nSTATUS=stopping"
        assert notifier.sent == 4 and notifier.errors == 0


def test_abstract_socket() -> None:
    name = f"memsnav-test-{uuid.uuid4().hex}"
    with _listen("\0" + name) as sock:
        notifier = Notifier({"NOTIFY_SOCKET": "@" + name})
        assert notifier.watchdog()
        assert sock.recv(4096) == b"WATCHDOG=1"


def test_outside_systemd_is_a_no_op() -> None:
    notifier = Notifier({})
    assert not notifier.enabled and notifier.watchdog_interval_s is None
    assert not notifier.ready("x")


def test_watchdog_for_another_pid_is_ignored() -> None:
    env = {"WATCHDOG_USEC": "1000000", "WATCHDOG_PID": str(os.getpid() + 1)}
    assert Notifier(env).watchdog_interval_s is None


def test_gone_socket_is_counted_not_raised(tmp_path: Path) -> None:
    notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "nobody.sock")})
    assert not notifier.watchdog()
    assert notifier.errors == 1
