"""The daemon's configuration: one strict TOML file (``/etc/memsnav/memsnav.toml``).

Every table is built with :func:`drivers.tables.from_table`, so an unknown
key, a wrong type or a missing required key fails at start with the dotted
key named.  ``[filter]`` belongs to fusion (``FilterConfig``), ``[recorder]``
to the recorder (``RecorderConfig``), and each device's ``options`` table to
its protocol driver (checked by building the driver's framer and decoder).
``systemd/memsnav.example.toml`` documents every key.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from daemon.foxglove import FoxgloveConfig
from daemon.timebase import TimebaseConfig
from drivers import registry
from drivers.tables import ConfigError, from_table
from fusion.config import FilterConfig
from recorder.config import RecorderConfig

DEFAULT_PATH = "/etc/memsnav/memsnav.toml"
TOP_LEVEL = ("daemon", "devices", "pps", "timebase", "mqtt", "filter", "recorder", "foxglove")


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    """``[daemon]``: the vehicle, the filter's pace and the daemon's own health rules."""

    vehicle: str = "vehicle"  # MQTT topics: <topic_prefix>/<vehicle>/...
    run_filter: bool = True
    sensor_model: str = "rga300ca-paper"  # a shipped model name, or a path to a model TOML
    pose_rate_hz: float = 10.0  # poses published per second (0 = one per IMU sample)
    status_interval_s: float = 1.0
    healthy_imu_age_s: float = 2.0  # IMU samples this fresh: healthy (daemon.runtime.healthy)
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    log_file: str | None = None  # besides stderr (the journal); reopened on SIGHUP
    stop_timeout_s: float = 5.0  # SIGTERM -> recording closed with its summary within this

    def __post_init__(self) -> None:
        if not self.vehicle or "/" in self.vehicle or "+" in self.vehicle or "#" in self.vehicle:
            raise ValueError("vehicle must be a non-empty MQTT topic level (no / + #)")
        if self.pose_rate_hz < 0 or self.status_interval_s <= 0:
            raise ValueError("pose_rate_hz must be >= 0 and status_interval_s > 0")
        # <= 0 would never pet the watchdog, or stop without closing the recording
        if self.healthy_imu_age_s <= 0 or self.stop_timeout_s <= 0:
            raise ValueError("healthy_imu_age_s and stop_timeout_s must be > 0")


@dataclass(frozen=True, slots=True)
class DeviceConfig:
    """``[devices.<name>]``: one serial device."""

    protocol: str  # nmea | sirf | gps | rga300ca | hmr3300
    port: str  # e.g. /dev/imu (a udev symlink)
    baud: int
    latency_us: float = 0.0  # fixed delay measurement -> host read (USB adapter, device)
    timing: Literal["periodic", "arrival"] = "periodic"  # smooth a periodic stream, or not
    startup: tuple[str, ...] = ()  # commands sent in order after opening (latin-1 text)
    startup_hex: tuple[str, ...] = ()  # binary commands as hex (SiRF), sent after ``startup``
    poll: str = ""  # a command sent poll_hz times a second (polled IMU: "G")
    poll_hz: float = 0.0
    silence_s: float = 2.0  # no bytes for this long: the session reopens the port
    reconnect_min_s: float = 0.2  # jittered exponential backoff between reopen attempts
    reconnect_max_s: float = 5.0
    options: Any = None  # the protocol's own option table (drivers' make_framer/decoder)

    def __post_init__(self) -> None:
        if self.baud <= 0:
            raise ValueError("baud must be > 0")
        if self.poll_hz < 0 or (self.poll_hz > 0 and not self.poll):
            raise ValueError("poll_hz must be >= 0, and needs a poll command")
        for text in self.startup_hex:
            try:
                bytes.fromhex(text)
            except ValueError:
                raise ValueError(f"startup_hex: {text!r} is not hex bytes") from None
        if self.silence_s <= 0 or not 0 < self.reconnect_min_s <= self.reconnect_max_s:
            raise ValueError("silence_s > 0 and 0 < reconnect_min_s <= reconnect_max_s")

    @property
    def latency_ns(self) -> int:
        return round(self.latency_us * 1000)

    def startup_commands(self) -> list[bytes]:
        return [c.encode("latin-1") for c in self.startup] + [
            bytes.fromhex(h) for h in self.startup_hex
        ]


@dataclass(frozen=True, slots=True)
class PpsConfig:
    """``[pps]``: where PPS edges come from."""

    source: Literal["none", "kernel", "dcd", "dcd-low", "sim"] = "none"
    path: str = ""  # kernel: /dev/pps0; dcd: the tty; sim: the Unix datagram socket
    timeout_s: float = 2.0  # no edge for this long: PPS reported missing in status

    def __post_init__(self) -> None:
        if self.timeout_s <= 0:
            raise ValueError("timeout_s must be > 0")


@dataclass(frozen=True, slots=True)
class MqttConfig:
    """``[mqtt]``: the broker poses and status are published to."""

    enabled: bool = True
    host: str = "localhost"
    port: int = 1883
    client_id: str | None = None  # default memsnav-<vehicle>
    username: str | None = None
    password: str | None = None
    password_file: str | None = None  # read at start (keeps the secret out of this file)
    tls: bool = False
    ca_file: str | None = None  # None with tls: the system's CA store
    cert_file: str | None = None  # client certificate (mutual TLS)
    key_file: str | None = None
    qos: int = 0  # for poses and fixes; status is always QoS 1
    keepalive_s: int = 30
    queue_size: int = 1000  # outgoing messages held while the broker is away; oldest dropped
    topic_prefix: str = "memsnav"
    publish_fixes: bool = True  # raw GPS fixes on <prefix>/<vehicle>/gps/fix
    reconnect_s: float = 2.0

    def __post_init__(self) -> None:
        if self.qos not in (0, 1, 2):
            raise ValueError("qos must be 0, 1 or 2")
        if not 0 < self.port < 65536 or self.queue_size < 1:
            raise ValueError("port must be 1..65535 and queue_size >= 1")
        if self.password is not None and self.password_file is not None:
            raise ValueError("give password or password_file, not both")
        if not 0 <= self.keepalive_s <= 65535:  # MQTT's 16-bit keep alive; 0: none
            raise ValueError("keepalive_s must be 0..65535")
        if self.reconnect_s < 0.1:  # shorter spins on a broker that is down
            raise ValueError("reconnect_s must be >= 0.1")
        # the broker drops a connection whose will topic holds a wildcard, forever
        prefix = self.topic_prefix
        if not prefix or any(c in prefix for c in "+#\0") or prefix.startswith("$"):
            raise ValueError("topic_prefix must be non-empty MQTT topic levels (no + # NUL)")


@dataclass(frozen=True, slots=True)
class Config:
    daemon: DaemonConfig = field(default_factory=DaemonConfig)
    devices: Mapping[str, DeviceConfig] = field(default_factory=dict)
    pps: PpsConfig = field(default_factory=PpsConfig)
    timebase: TimebaseConfig = field(default_factory=TimebaseConfig)
    mqtt: MqttConfig = field(default_factory=MqttConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    foxglove: FoxgloveConfig = field(default_factory=FoxgloveConfig)  # daemon/foxglove.py
    source: str = "<defaults>"  # the file it came from
    text: str = ""  # the file's text, kept for the recording's metadata


def load_config(path: str | Path) -> Config:
    """Read and validate one TOML file; ConfigError names the file and the key."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    return parse_config(text, str(path))


def parse_config(text: str, source: str = "<string>") -> Config:
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    try:
        return config_from_table(table, source, text)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def config_from_table(table: Mapping[str, Any], source: str = "<table>", text: str = "") -> Config:
    for key in table:
        if key not in TOP_LEVEL:
            raise ConfigError(f"{key}: unknown table (known: {', '.join(TOP_LEVEL)})")
    devices_table = table.get("devices", {})
    if not isinstance(devices_table, Mapping):
        raise ConfigError("devices: expected a table of [devices.<name>] tables")
    devices = {name: _device(name, dev) for name, dev in devices_table.items()}
    return Config(
        daemon=from_table(DaemonConfig, table.get("daemon"), "daemon"),
        devices=devices,
        pps=from_table(PpsConfig, table.get("pps"), "pps"),
        timebase=from_table(TimebaseConfig, table.get("timebase"), "timebase"),
        mqtt=from_table(MqttConfig, table.get("mqtt"), "mqtt"),
        filter=from_table(FilterConfig, table.get("filter"), "filter"),
        recorder=from_table(RecorderConfig, table.get("recorder"), "recorder"),
        foxglove=from_table(FoxgloveConfig, table.get("foxglove"), "foxglove"),
        source=source,
        text=text,
    )


def _device(name: str, table: Any) -> DeviceConfig:
    where = f"devices.{name}"
    if not name.isidentifier():
        raise ConfigError(f"{where}: device names are letters, digits and _ (e.g. imu)")
    device = from_table(DeviceConfig, table, where)
    if device.protocol not in registry.PROTOCOLS:
        raise ConfigError(
            f"{where}.protocol: {device.protocol!r} is not one of {', '.join(registry.PROTOCOLS)}"
        )
    options = device.options
    if options is not None and not isinstance(options, Mapping):
        raise ConfigError(f"{where}.options: expected a table")
    try:  # the driver validates its own options strictly
        registry.make_framer(device.protocol, options)
        registry.make_decoder(device.protocol, options)
    except ConfigError as exc:
        raise ConfigError(f"{where}.options: {exc}") from None
    except ValueError as exc:
        raise ConfigError(f"{where}.options: {exc}") from None
    return device
