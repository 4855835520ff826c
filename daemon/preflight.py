"""What the daemon checks before it starts, beyond the config text: the files it names.

:func:`preflight` is the one check ``memsnav check-config`` and ``memsnav run``
share, so what check-config accepts, run starts with.  Errors stop the
start; warnings are said (check-config prints them, run logs them) and the
daemon starts anyway:

- errors: an MQTT secret or certificate file that cannot be read (or is not
  UTF-8 text), a log file that cannot be opened for appending, a sensor model
  the filter cannot use, a PPS source without its path;
- warnings: credentials sent over plain TCP to a host that is not this one,
  a device port or PPS path that does not exist (yet: the daemon waits for it).
"""

from __future__ import annotations

import ipaddress
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

from daemon.config import Config, read_secret_file
from drivers.tables import ConfigError

MAX_SENSOR_MODEL_BYTES = 1 << 20  # a sensor model file is a few kB


@dataclass(slots=True)
class Verdict:
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def preflight(config: Config) -> Verdict:
    verdict = Verdict()
    _mqtt(config, verdict)
    _log_file(config, verdict)
    model_problem = sensor_model_problem(config)
    if model_problem is not None:
        verdict.errors.append(model_problem)
    for name, device in config.devices.items():
        if not _exists(device.port):
            verdict.warnings.append(
                f"devices.{name}.port: {device.port} does not exist (yet): the daemon waits for it"
            )
    pps = config.pps
    if pps.source != "none" and not pps.path:  # replay reads such configs; run cannot
        verdict.errors.append(f"pps.path: needed with source = {pps.source!r}")
    elif pps.source != "none" and not _exists(pps.path):
        verdict.warnings.append(
            f"pps.path: {pps.path} does not exist (yet): the daemon waits for it"
        )
    return verdict


def _mqtt(config: Config, verdict: Verdict) -> None:
    mqtt = config.mqtt
    if not mqtt.enabled:
        return
    for key in ("password_file", "key_password_file"):
        path = getattr(mqtt, key)
        if path is not None:
            try:
                read_secret_file(path, f"mqtt.{key}")
            except ConfigError as exc:
                verdict.errors.append(str(exc))
    for key in ("ca_file", "cert_file", "key_file"):
        path = getattr(mqtt, key)
        if path is not None:
            problem = _unreadable(path)
            if problem is not None:
                verdict.errors.append(f"mqtt.{key}: {path}: {problem}")
    if mqtt.credentials and not mqtt.tls and not _loopback(mqtt.host):
        verdict.warnings.append(
            f"mqtt: the username and password go to {mqtt.host} over plain TCP: set tls = true "
            "(require_tls = true refuses plain TCP)"
        )


def _log_file(config: Config, verdict: Verdict) -> None:
    log_file = config.daemon.log_file
    if log_file is None:
        return
    path = Path(log_file)
    where = f"daemon.log_file: {log_file}"
    if path.is_dir():
        verdict.errors.append(f"{where}: is a directory")
    elif not path.parent.is_dir():
        verdict.errors.append(f"{where}: its directory {path.parent} does not exist")
    elif path.exists() and not os.access(path, os.W_OK):
        verdict.errors.append(f"{where}: not writable")
    elif not path.exists() and not os.access(path.parent, os.W_OK | os.X_OK):
        verdict.errors.append(f"{where}: cannot be created in {path.parent} (permission)")


def sensor_model_problem(config: Config) -> str | None:
    """Why the daemon would fail to start its filter with this sensor model, or None."""
    if not config.daemon.run_filter:
        return None  # the daemon does not load the model then
    # the filter's modules are heavy (scipy): imported only when there is a model to try
    from daemon.pipeline import load_sensor_model  # noqa: PLC0415
    from fusion.navigator import Navigator  # noqa: PLC0415

    name = config.daemon.sensor_model
    where = f"daemon.sensor_model = {name!r}"
    if name.endswith(".toml") or "/" in name:  # a path: a small regular file
        try:
            info = os.stat(name)
        except OSError as exc:
            return f"{where}: cannot read it ({exc.strerror or exc})"
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_SENSOR_MODEL_BYTES:
            return f"{where}: not a sensor model file (a regular file up to 1 MB)"
    try:
        model = load_sensor_model(name)
    except OSError as exc:
        return f"{where}: cannot read it ({exc.strerror or exc})"
    except UnicodeDecodeError:
        return f"{where}: not a TOML file (not UTF-8 text)"
    except ValueError as exc:  # SensorModelError, naming the key
        return f"{where}: {str(exc).removeprefix(name + ': ')}"
    try:
        # the daemon's pipeline builds this navigator at start: the model set's needs
        Navigator(config.filter, model)
    except ValueError as exc:
        return f"{where}: {exc} (filter.model_set = {config.filter.model_set!r})"
    return None


def _unreadable(path: str) -> str | None:
    try:  # non-blocking: a FIFO given by mistake must not hang the check
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        return f"cannot read it ({exc.strerror or exc})"
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return "not a regular file"
    finally:
        os.close(fd)
    return None


def _exists(path: str) -> bool:
    try:
        os.stat(path)
    except (OSError, ValueError):
        return False
    return True


def _loopback(host: str) -> bool:
    if host == "localhost" or host.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
