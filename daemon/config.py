"""The daemon's configuration: one strict TOML file (``/etc/memsnav/memsnav.toml``).

Every table is built with :func:`drivers.tables.from_table`, so an unknown
key, a wrong type, a missing required key, a non-finite number or a value out
of its range fails at start with the dotted key named.  ``[filter]`` belongs
to fusion (``FilterConfig``), ``[recorder]`` to the recorder
(``RecorderConfig``), and each device's ``options`` table to its protocol
driver (checked by building the driver's framer and decoder).  What this
module cannot see from the text alone (the files a config names) is checked by
:mod:`daemon.preflight`; ``memsnav check-config`` and ``memsnav run`` both go
through both.  ``systemd/memsnav.example.toml`` documents every key.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from daemon.foxglove import FoxgloveConfig
from daemon.timebase import TimebaseConfig
from drivers import registry
from drivers.tables import ConfigError, FieldError, from_table, limited
from fusion.config import FilterConfig
from recorder.config import RecorderConfig
from recorder.redact import redact_config_text

DEFAULT_PATH = "/etc/memsnav/memsnav.toml"
TOP_LEVEL = ("daemon", "devices", "pps", "timebase", "mqtt", "filter", "recorder", "foxglove")
MAX_CONFIG_BYTES = 1 << 20  # a config file is a few kB; /dev/zero is not one
MAX_SECRET_BYTES = 65535  # an MQTT password is a 16-bit-length string
HOUR_S = 3600.0


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    """``[daemon]``: the vehicle, the filter's pace and the daemon's own health rules."""

    # MQTT topics: <topic_prefix>/<vehicle>/...
    vehicle: str = limited("vehicle", max_length=128)
    run_filter: bool = True
    sensor_model: str = "rga300ca-paper"  # a shipped model name, or a path to a model TOML
    # poses published per second (0 = one per IMU sample)
    pose_rate_hz: float = limited(10.0, low=0.0, high=1000.0)
    status_interval_s: float = limited(1.0, low=0.01, high=HOUR_S)
    # IMU samples this fresh: healthy (daemon.runtime.healthy); > 0 or the watchdog starves
    healthy_imu_age_s: float = limited(2.0, low=0.01, high=HOUR_S)
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    log_file: str | None = None  # besides stderr (the journal); reopened on SIGHUP
    # SIGTERM -> recording closed with its summary within this
    stop_timeout_s: float = limited(5.0, low=0.5, high=600.0)

    def __post_init__(self) -> None:
        problem = topic_level_problem(self.vehicle)
        if problem is not None:
            raise FieldError("vehicle", problem)
        if self.log_file == "":
            raise FieldError("log_file", "empty (leave it out to log to the journal only)")


@dataclass(frozen=True, slots=True)
class DeviceConfig:
    """``[devices.<name>]``: one serial device."""

    protocol: str  # nmea | sirf | gps | rga300ca | hmr3300
    port: str  # e.g. /dev/imu (a udev symlink)
    baud: int = limited(low=50, high=12_000_000)  # B50 .. a fast USB UART (FT232H)
    # fixed delay measurement -> host read (USB adapter, device), up to 10 s
    latency_us: float = limited(0.0, low=0.0, high=10e6)
    timing: Literal["periodic", "arrival"] = "periodic"  # smooth a periodic stream, or not
    startup: tuple[str, ...] = ()  # commands sent in order after opening (latin-1 text)
    startup_hex: tuple[str, ...] = ()  # binary commands as hex (SiRF), sent after ``startup``
    poll: str = limited("", max_length=256)  # sent poll_hz times a second (polled IMU: "G")
    poll_hz: float = limited(0.0, low=0.0, high=1000.0)
    # no bytes for this long: the session reopens the port
    silence_s: float = limited(2.0, low=0.01, high=HOUR_S)
    # jittered exponential backoff between reopen attempts
    reconnect_min_s: float = limited(0.2, low=0.01, high=HOUR_S)
    reconnect_max_s: float = limited(5.0, low=0.01, high=HOUR_S)
    options: Any = None  # the protocol's own option table (drivers' make_framer/decoder)

    def __post_init__(self) -> None:
        if not self.port:
            raise FieldError("port", "empty")
        if self.poll_hz > 0 and not self.poll:
            raise FieldError("poll_hz", "needs a poll command")
        for key, texts in (("startup", self.startup), ("poll", (self.poll,))):
            for text in texts:
                if not _latin1(text):
                    raise FieldError(key, f"{text[:40]!r}: not Latin-1 text (use startup_hex)")
        for text in self.startup_hex:
            try:
                bytes.fromhex(text)
            except ValueError:
                raise FieldError("startup_hex", f"{text[:40]!r} is not hex bytes") from None
        if self.reconnect_min_s > self.reconnect_max_s:
            raise FieldError("reconnect_min_s", "must be <= reconnect_max_s")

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
    # no edge for this long: PPS reported missing in status
    timeout_s: float = limited(2.0, low=0.01, high=HOUR_S)
    # the source is reopened on a jittered exponential backoff between these
    reconnect_min_s: float = limited(0.5, low=0.01, high=HOUR_S)
    reconnect_max_s: float = limited(30.0, low=0.01, high=HOUR_S)

    def __post_init__(self) -> None:
        if self.reconnect_min_s > self.reconnect_max_s:
            raise FieldError("reconnect_min_s", "must be <= reconnect_max_s")


@dataclass(frozen=True, slots=True)
class MqttConfig:
    """``[mqtt]``: the broker poses and status are published to."""

    enabled: bool = True
    host: str = limited("localhost", max_length=253)  # a DNS name is at most 253 characters
    port: int = limited(1883, low=1, high=65535)
    client_id: str | None = limited(None, max_length=256)  # default memsnav-<vehicle>
    username: str | None = None
    password: str | None = None  # redacted in the recording; password_file is better
    password_file: str | None = None  # read at start (keeps the secret out of this file)
    tls: bool = False
    require_tls: bool = False  # refuse tls = false: credentials never cross plain TCP
    ca_file: str | None = None  # None with tls: the system's CA store
    cert_file: str | None = None  # client certificate (mutual TLS)
    key_file: str | None = None
    key_password: str | None = None  # the passphrase of an encrypted key_file (redacted)
    key_password_file: str | None = None  # ... or read from this file at start
    qos: int = limited(0, low=0, high=2)  # for poses and fixes; status is always QoS 1
    keepalive_s: int = limited(30, low=0, high=65535)  # MQTT's 16-bit keep alive; 0: none
    # outgoing messages held while the broker is away; oldest dropped
    queue_size: int = limited(1000, low=1, high=1_000_000)
    topic_prefix: str = limited("memsnav", max_length=1024)
    publish_fixes: bool = True  # raw GPS fixes on <prefix>/<vehicle>/gps/fix
    # between connection attempts; shorter spins on a broker that is down
    reconnect_s: float = limited(2.0, low=0.1, high=HOUR_S)

    def __post_init__(self) -> None:
        if not self.host:
            raise FieldError("host", "empty")
        if self.password is not None and self.password_file is not None:
            raise ValueError("give password or password_file, not both")
        if self.key_password is not None and self.key_password_file is not None:
            raise ValueError("give key_password or key_password_file, not both")
        for key in ("username", "password", "key_password"):
            value = getattr(self, key)
            if value is not None and len(value.encode()) > MAX_SECRET_BYTES:
                raise FieldError(key, f"longer than MQTT's {MAX_SECRET_BYTES} bytes")
        if self.enabled and self.require_tls and not self.tls:
            raise FieldError("require_tls", "true, but tls = false: set tls = true")
        # the broker drops a connection whose will topic holds a wildcard, forever
        prefix = self.topic_prefix
        if (
            not prefix
            or prefix.startswith("$")
            or any(topic_level_problem(level) for level in prefix.split("/"))
        ):
            raise FieldError(
                "topic_prefix", "must be non-empty MQTT topic levels (no + # $ or control chars)"
            )

    @property
    def credentials(self) -> bool:
        """A username or a password goes to the broker (plain text unless tls)."""
        return self.username is not None or self.password is not None or bool(self.password_file)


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
    # the file's text with its credentials redacted, kept for the recording's metadata
    text: str = ""


def load_config(path: str | Path) -> Config:
    """Read and validate one TOML file; ConfigError names the file and the key."""
    path = Path(path)
    return parse_config(read_text_file(path, MAX_CONFIG_BYTES), str(path))


def read_text_file(path: Path, max_bytes: int) -> str:
    """A small UTF-8 text file, or ConfigError naming it (never a traceback, never a hang
    on a device node: at most ``max_bytes + 1`` bytes are read)."""
    try:
        with path.open("rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise ConfigError(f"{path}: larger than {max_bytes} bytes: not a config file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start})") from None


def read_secret_file(path: str, key: str) -> str:
    """The secret in ``path`` (surrounding white space stripped); ConfigError names ``key``,
    never the content."""
    try:
        secret = read_text_file(Path(path), MAX_SECRET_BYTES).strip()
    except ConfigError as exc:
        raise ConfigError(f"{key}: {exc}") from None
    if not secret:
        raise ConfigError(f"{key}: {path} is empty")
    if "\0" in secret or "\n" in secret:
        raise ConfigError(f"{key}: {path} holds more than one line (or a NUL)")
    return secret


def parse_config(text: str, source: str = "<string>") -> Config:
    try:
        table = tomllib.loads(text)
    except RecursionError:
        raise ConfigError(f"{source}: not valid TOML: nested too deeply") from None
    except ValueError as exc:  # TOMLDecodeError, or an integer of more than 4300 digits
        raise ConfigError(f"{source}: not valid TOML: {str(exc).split(';')[0]}") from None
    try:
        config = config_from_table(table, source)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return replace(config, text=redact_config_text(text, table))


def config_from_table(table: Mapping[str, Any], source: str = "<table>", text: str = "") -> Config:
    """``text`` is kept as given: callers pass text that holds no credentials."""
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
    if not name.isidentifier() or not name.isascii() or len(name) > 64:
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


def topic_level_problem(level: str) -> str | None:
    """Why ``level`` cannot be one MQTT topic level, or None."""
    if not level:
        return "must not be empty (it is an MQTT topic level)"
    if any(c in level for c in "/+#"):
        return "must be one MQTT topic level (no / + #)"
    if any(ord(c) < 0x20 or 0x7F <= ord(c) < 0xA0 for c in level):
        return "holds a control character"
    return None


def _latin1(text: str) -> bool:
    try:
        text.encode("latin-1")
    except UnicodeEncodeError:
        return False
    return True
