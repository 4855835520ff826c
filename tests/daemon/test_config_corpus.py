"""A corpus of hostile configs: `memsnav check-config` and `memsnav run` agree on every one.

Each entry is a good config with one thing changed (NaN, inf, huge, negative,
NUL, 70k strings, non-UTF-8, deep nesting, missing directories and files) or a
config file that is not one.  check-config runs in-process, `memsnav run` as the
real command in a subprocess with its IMU on a pseudo-terminal; "run started" is
the daemon's READY=1 on its notify socket (what systemd waits for), "refused" is
exit code 2 before it.  Both say the same one line per problem and never a
traceback; a run that started is stopped with SIGTERM after a moment of running
(its devices opened, its PPS retried) and must exit 0 with no traceback either.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from memsnav.cli import main

pytestmark = pytest.mark.slow

Tables = dict[str, dict[str, str]]  # table -> key -> the value as TOML text


def _base(tmp: Path, port: str) -> Tables:
    return {
        "daemon": {
            "vehicle": '"corpus"',
            "run_filter": "false",
            "status_interval_s": "0.2",
            "log_file": f'"{tmp / "log" / "memsnav.log"}"',
        },
        "devices.imu": {
            "protocol": '"rga300ca"',
            "port": f'"{port}"',
            "baud": "38400",
            "startup": '["C"]',
        },
        "mqtt": {"enabled": "false"},
        "recorder": {"directory": f'"{tmp / "rec"}"', "fsync": "false"},
    }


def _render(tables: Tables) -> str:
    return "".join(
        f"[{name}]\n" + "".join(f"{k} = {v}\n" for k, v in keys.items()) + "\n"
        for name, keys in tables.items()
    )


@dataclass(frozen=True)
class Entry:
    id: str
    changes: Tables  # merged into the base; a value of None-like "" removes the key
    refused: str | None  # a part of the one-line error; None: the daemon starts
    raw: bytes | None = None  # the whole file instead (not TOML, not UTF-8, ...)


def _deep(depth: int) -> str:
    return "[" * depth + "]" * depth


CORPUS = [
    # NaN and inf passed everywhere
    Entry("latency-nan", {"devices.imu": {"latency_us": "nan"}},
          "devices.imu.latency_us: nan is not a finite number"),
    Entry("pose-rate-inf", {"daemon": {"pose_rate_hz": "inf"}},
          "daemon.pose_rate_hz: inf is not a finite number"),
    Entry("pose-rate-400-digits", {"daemon": {"pose_rate_hz": "1" * 400}},
          "daemon.pose_rate_hz: out of range (TOML integers are 64-bit)"),
    Entry("status-interval-nan", {"daemon": {"status_interval_s": "nan"}},
          "daemon.status_interval_s: nan"),
    Entry("stop-timeout-inf", {"daemon": {"stop_timeout_s": "inf"}}, "daemon.stop_timeout_s: inf"),
    Entry("flush-interval-nan", {"recorder": {"flush_interval_s": "nan"}},
          "recorder.flush_interval_s: nan"),
    Entry("min-free-nan", {"recorder": {"min_free_mb": "nan"}}, "recorder.min_free_mb: nan"),
    Entry("free-space-check-negative", {"recorder": {"free_space_check_s": "-1"}},
          "recorder.free_space_check_s: must be > 0"),
    Entry("reconnect-inf", {"mqtt": {"reconnect_s": "inf"}}, "mqtt.reconnect_s: inf"),
    Entry("filter-gap-nan", {"filter": {"imu_gap_s": "nan"}}, "filter.imu_gap_s: nan"),
    Entry("imu-option-nan", {"devices.imu.options": {"rate_range_dps": "-inf"}},
          "devices.imu.options"),
    # huge and negative
    Entry("baud-10e15", {"devices.imu": {"baud": str(10**15)}},
          "devices.imu.baud: 1000000000000000 is out of range (50 to 1.2e+07)"),
    Entry("baud-negative", {"devices.imu": {"baud": "-9600"}}, "devices.imu.baud: -9600"),
    Entry("silence-negative", {"devices.imu": {"silence_s": "-1"}}, "devices.imu.silence_s"),
    Entry("queue-huge", {"mqtt": {"queue_size": str(10**12)}}, "mqtt.queue_size"),
    Entry("window-huge", {"timebase": {"window": str(10**9)}}, "timebase.window"),
    Entry("int-5000-digits", {"daemon": {"pose_rate_hz": "9" * 5000}}, "not valid TOML"),
    # strings: NUL, length, encoding, topic characters
    Entry("vehicle-70k", {"daemon": {"vehicle": '"' + "v" * 70_000 + '"'}},
          "daemon.vehicle: 70000 characters, at most 128"),
    Entry("vehicle-nul", {"daemon": {"vehicle": '"car\\u0000one"'}},
          "daemon.vehicle: contains a NUL character"),
    Entry("vehicle-wildcard", {"daemon": {"vehicle": '"car/+"'}}, "daemon.vehicle: must be one"),
    Entry("vehicle-empty", {"daemon": {"vehicle": '""'}}, "daemon.vehicle: must not be empty"),
    Entry("vehicle-control", {"daemon": {"vehicle": '"car\\u001b[2J"'}},
          "daemon.vehicle: holds a control character"),
    Entry("startup-not-latin1", {"devices.imu": {"startup": '["C\\u2126"]'}},
          "devices.imu.startup: 'C\u2126': not Latin-1 text"),
    Entry("port-nul", {"devices.imu": {"port": '"/dev/tty\\u0000S0"'}},
          "devices.imu.port: contains a NUL"),
    Entry("prefix-parent", {"recorder": {"prefix": '"../../x"'}}, "recorder.prefix"),
    Entry("prefix-glob", {"recorder": {"prefix": '"*"'}}, "recorder.prefix"),
    Entry("prefix-slash", {"recorder": {"prefix": '"/"'}}, "recorder.prefix"),
    Entry("pps-without-path", {"pps": {"source": '"kernel"'}}, "pps.path: needed"),
    # files and directories the config names
    Entry("log-dir-missing", {"daemon": {"log_file": '"{tmp}/nowhere/memsnav.log"'}},
          "daemon.log_file: {tmp}/nowhere/memsnav.log: its directory {tmp}/nowhere does not"),
    Entry("log-file-is-dir", {"daemon": {"log_file": '"{tmp}/log"'}}, "is a directory"),
    Entry("password-file-missing", {"mqtt": {"enabled": "true", "password_file": '"{tmp}/nope"'}},
          "mqtt.password_file: {tmp}/nope: cannot read: No such file or directory"),
    Entry("password-file-not-utf8",
          {"mqtt": {"enabled": "true", "password_file": '"{tmp}/latin1.password"'}},
          "mqtt.password_file: {tmp}/latin1.password: not UTF-8 text (byte 2)"),
    Entry("ca-file-missing",
          {"mqtt": {"enabled": "true", "tls": "true", "ca_file": '"{tmp}/ca.pem"'}},
          "mqtt.ca_file: {tmp}/ca.pem: cannot read it (No such file or directory)"),
    Entry("require-tls", {"mqtt": {"enabled": "true", "require_tls": "true"}},
          "mqtt.require_tls: true, but tls = false"),
    Entry("sensor-model-missing",
          {"daemon": {"run_filter": "true", "sensor_model": '"{tmp}/none.toml"'}},
          "daemon.sensor_model = '{tmp}/none.toml': cannot read it"),
    # files that are not configs
    Entry("config-not-utf8", {}, "not UTF-8 text (byte 9)", raw=b"[daemon]\n\xff\xfe = 1\n"),
    Entry("config-deep-arrays", {}, "not valid TOML: nested too deeply",
          raw=f"[daemon]\nvehicle = {_deep(3000)}\n".encode()),
    Entry("config-2mb", {}, "larger than 1048576 bytes", raw=b"#" * (2 << 20)),
    Entry("config-not-toml", {}, "not valid TOML", raw=b"[daemon\n"),
    # values at the edges that are good: the daemon starts
    Entry("base", {}, None),
    Entry("at-the-edges",
          {"daemon": {"vehicle": '"' + "v" * 128 + '"', "pose_rate_hz": "0"},
           "devices.imu": {"startup": '["C\\u00e9"]', "baud": "4000000", "latency_us": "1e7"}},
          None),
    # absent things the daemon waits for: a device, the PPS device, the broker
    Entry("absent",
          {"devices.imu": {"port": '"{tmp}/unplugged"'},
           "pps": {"source": '"kernel"', "path": '"{tmp}/pps0"', "reconnect_min_s": "0.05"},
           "mqtt": {"enabled": "true", "port": "9", "username": '"car"',
                    "password_file": '"{tmp}/good.password"', "reconnect_s": "0.1"}},
          None),
    Entry("with-filter", {"daemon": {"run_filter": "true"}}, None),
]  # fmt: skip


@pytest.fixture(scope="module")
def pty_port() -> Iterator[str]:
    master, slave = os.openpty()
    try:
        yield os.ttyname(slave)
    finally:
        os.close(master)
        os.close(slave)


def _write_config(entry: Entry, tmp: Path, port: str) -> Path:
    (tmp / "log").mkdir(exist_ok=True)
    (tmp / "latin1.password").write_bytes(b"ca\xf1a\n")
    (tmp / "good.password").write_text("s3cret-corpus\n")
    path = tmp / f"{entry.id}.toml"
    if entry.raw is not None:
        path.write_bytes(entry.raw)
        return path
    tables = _base(tmp, port)
    for name, keys in entry.changes.items():
        tables.setdefault(name, {}).update(
            {k: v.replace("{tmp}", str(tmp)) for k, v in keys.items()}
        )
    path.write_text(_render(tables))
    return path


@dataclass
class RunOutcome:
    started: bool
    returncode: int
    stderr: str


def _memsnav_run(config: Path, tmp: Path) -> RunOutcome:
    notify_path = tmp / "notify.sock"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as notify:
        notify.bind(str(notify_path))
        notify.settimeout(0.1)
        stderr_path = tmp / "run.stderr"
        with stderr_path.open("w") as stderr:  # a file: a chatty daemon never blocks on a pipe
            proc = subprocess.Popen(
                [sys.executable, "-m", "memsnav", "run", "--config", str(config)],
                env={**os.environ, "NOTIFY_SOCKET": str(notify_path)},
                stdout=subprocess.DEVNULL,
                stderr=stderr,
            )
            started = False
            deadline = time.monotonic() + 120
            try:
                while time.monotonic() < deadline and proc.poll() is None:
                    try:
                        started = b"READY=1" in notify.recv(4096)
                    except TimeoutError:
                        continue
                    if started:
                        time.sleep(1.5)  # running: devices open, PPS and broker retried
                        proc.send_signal(signal.SIGTERM)
                        break
                returncode = proc.wait(60)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    return RunOutcome(started, returncode, stderr_path.read_text())


@pytest.mark.parametrize("entry", CORPUS, ids=[e.id for e in CORPUS])
def test_check_config_and_run_agree(
    entry: Entry, tmp_path: Path, pty_port: str, capsys: pytest.CaptureFixture[str]
) -> None:
    config = _write_config(entry, tmp_path, pty_port)
    verdict = main(["check-config", str(config)])  # raises on a traceback
    checked = capsys.readouterr().err
    run = _memsnav_run(config, tmp_path)
    assert "Traceback" not in run.stderr, run.stderr
    if entry.refused is None:
        assert verdict == 0, checked
        assert run.started, run.stderr
        assert run.returncode == 0, run.stderr
        prefix = f"warning: {config}: "
        for warning in checked.splitlines():  # what check-config warns about, run logs
            assert warning.startswith(prefix) and warning.removeprefix(prefix) in run.stderr
        return
    expected = entry.refused.replace("{tmp}", str(tmp_path))
    assert verdict == 1
    assert not run.started and run.returncode == 2, run.stderr
    errors = [line for line in checked.splitlines() if not line.startswith("warning: ")]
    assert len(errors) == 1 and expected in errors[0], checked
    assert len(run.stderr.splitlines()) == 1, run.stderr  # one line, not a traceback
    # the same words: check-config's "invalid: X" is run's "memsnav run: X"
    assert run.stderr.strip().removeprefix("memsnav run: ") == errors[0].removeprefix("invalid: ")
