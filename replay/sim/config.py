"""The daemon configuration that matches a simulated vehicle.

:func:`daemon_config_text` writes the TOML the daemon (``memsnav run``) and
replay need to read the simulated devices: each port's protocol, baud and
options, its fixed latency (device output latency + the minimum serial read
latency, what ``[devices.<name>] latency_us`` means), the PPS source, and the
filter's magnetic declination (the one the compass was simulated with) and the
GPS's and compass's correlated errors (the ones they were simulated with).
``memsnav simulate`` stores it in each MCAP file (metadata ``config``), as the
daemon stores its own; ``memsnav demo`` and the end-to-end test append their
``[mqtt]`` and ``[recorder]`` tables (``extra``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from replay.sim.devices import DeviceStreams, PortSpec
from replay.sim.sensors import SimulatedDrive

_DEVICE_PATHS = {"imu": "/dev/imu", "gps": "/dev/gps", "compass": "/dev/compass"}


def port_latency_us(spec: PortSpec) -> float:
    """The fixed part of measurement -> host read, without the bytes' own time on the wire
    (the daemon adds that from the baud rate): output latency + the minimum read latency.
    The read jitter (uniform 0..read_jitter_ns) comes on top; the daemon's periodic
    smoothing (a lower envelope of the arrival times) takes it out."""
    return spec.output_latency_s * 1e6 + spec.read_latency_ns / 1e3


def compass_error_sigma_deg(drive: SimulatedDrive) -> float:
    """The simulated compass's slowly changing error as one sigma: its residual deviation
    (RMS over the heading: a1 sin h + b1 cos h + a2 sin 2h + b2 cos 2h) and its GM."""
    cm = drive.compass_model
    deviation2 = sum(a * a for a in cm.deviation_deg) / 2.0
    return math.sqrt(deviation2 + cm.gm_sigma_deg**2)


def filter_table(drive: SimulatedDrive) -> dict[str, float]:
    """The ``[filter]`` table of the simulated vehicle: the declination the compass was
    simulated with, and the GPS's and compass's time-correlated errors as simulated (model
    set full gives them states; the paper's sets take both as white)."""
    gps, compass = drive.gps_model, compass_error_sigma_deg(drive)
    table = {"declination_deg": round(math.degrees(drive.declination_rad), 6)}
    if gps.horizontal_sigma_m > 0 and gps.correlation_time_s > 0:
        table["gps_error_sigma_m"] = gps.horizontal_sigma_m
        table["gps_error_tau_s"] = gps.correlation_time_s
    if compass > 0 and drive.compass_model.gm_correlation_time_s > 0:
        table["compass_error_sigma_deg"] = round(compass, 3)
        table["compass_error_tau_s"] = drive.compass_model.gm_correlation_time_s
    return table


def _toml(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def daemon_config_text(
    streams: DeviceStreams,
    *,
    port_paths: Mapping[str, str] | None = None,
    pps_path: str | None = None,
    vehicle: str = "sim",
    sensor_model: str = "rga300ca-paper",
    reconnect_s: tuple[float, float] | None = None,
    extra: str = "",
) -> str:
    """TOML for ``daemon.config.parse_config``; ``extra`` is appended as is.

    ``reconnect_s``: (min, max) reopen backoff of every port, e.g. (0.1, 0.5) for tests
    that unplug a port and want it back quickly (the daemon's default is 0.2-5 s)."""
    paths = {**_DEVICE_PATHS, **(port_paths or {})}
    lines = [
        "# memsnav daemon configuration for the simulated vehicle (written by replay.sim)",
        "[daemon]",
        f"vehicle = {_toml(vehicle)}",
        f"sensor_model = {_toml(sensor_model)}",
        "",
    ]
    for name, stream in streams.streams.items():
        spec = stream.spec
        lines += [
            f"[devices.{name}]",
            f"protocol = {_toml(spec.protocol)}",
            f"port = {_toml(paths.get(name, f'/dev/{name}'))}",
            f"baud = {spec.baud}",
            f"latency_us = {_toml(round(port_latency_us(spec), 1))}",
        ]
        if reconnect_s is not None:
            lines += [
                f"reconnect_min_s = {reconnect_s[0]!r}",
                f"reconnect_max_s = {reconnect_s[1]!r}",
            ]
        if spec.options:
            lines.append(f"[devices.{name}.options]")
            lines += [f"{k} = {_toml(v)}" for k, v in spec.options.items()]
        lines.append("")
    lines += [
        "[pps]",
        f'source = "{"sim" if pps_path else "none"}"',
    ]
    if pps_path:
        lines.append(f"path = {_toml(pps_path)}")
    lines += ["", "[filter]"]
    lines += [f"{key} = {_toml(value)}" for key, value in filter_table(streams.drive).items()]
    lines.append("")
    text = "\n".join(lines)
    return text + ("\n" + extra.strip() + "\n" if extra.strip() else "")
