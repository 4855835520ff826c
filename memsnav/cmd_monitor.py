"""``memsnav monitor [--config FILE] [--vehicle NAME|+] [--once]``: vehicles live from MQTT.

Reads ``<prefix>/<vehicle>/status`` and ``.../pose`` (docs/mqtt.md) from the broker
the daemon's ``[mqtt]`` table names (host, port, TLS, credentials; ``--host`` and
``--port`` override), for one vehicle or all (``+``).  On a terminal the view redraws
in place (rich); piped, it prints each vehicle's lines when its status comes;
``--once`` prints one snapshot and exits (1 when nothing came within ``--timeout``).
Keys the daemon does not send (yet) are left out, so newer status fields show up when
their daemon sends them.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import aiomqtt

from daemon.config import Config, MqttConfig, load_config
from daemon.mqtt import key_password, password, tls_parameters
from drivers.tables import ConfigError

ONCE_GRACE_S = 1.5  # --once: how long after a status it waits for the rest


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="the daemon's config: its [mqtt] broker, TLS and credentials, its vehicle",
    )
    parser.add_argument("--host", help="broker host (default: the config's)")
    parser.add_argument("--port", type=int, help="broker port (default: the config's)")
    parser.add_argument(
        "--vehicle", metavar="NAME|+", help="one vehicle, or + for all (default: the config's)"
    )
    parser.add_argument("--once", action="store_true", help="print one snapshot and exit")
    parser.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="--once: wait this long for a status (default %(default)s)",
    )


@dataclass(slots=True)
class Vehicle:
    """What the monitor knows of one vehicle: its last status and pose, and rates."""

    name: str
    status: dict[str, Any] = field(default_factory=dict)
    pose: dict[str, Any] = field(default_factory=dict)
    status_at: float = 0.0  # monotonic s of the last status
    rates: dict[str, float] = field(default_factory=dict)  # records/s by port

    def on_status(self, status: dict[str, Any], now: float) -> None:
        # rates over the daemon's own clock (its uptime): a retained status comes at
        # once on connecting, however old it is
        previous = self.status
        before, after = previous.get("uptime_s"), status.get("uptime_s")
        if isinstance(before, int | float) and isinstance(after, int | float) and after > before:
            for port, info in _dict(status.get("ports")).items():
                then = _dict(_dict(previous.get("ports")).get(port))
                count = sum(_dict(info.get("records")).values())
                count_then = sum(_dict(then.get("records")).values())
                if count >= count_then:
                    self.rates[port] = (count - count_then) / (after - before)
        self.status, self.status_at = status, now


def _dict(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def _num(value: Any, fmt: str, unit: str = "") -> str:
    return "-" if not isinstance(value, int | float) else f"{value:{fmt}}{unit}"


def _size(n: Any) -> str:
    if not isinstance(n, int | float):
        return "-"
    for unit in ("B", "kB", "MB", "GB"):
        if abs(n) < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return "-"  # not reached


def vehicle_lines(v: Vehicle) -> list[str]:
    """The vehicle's state as lines of text: the screen's panel and the piped output."""
    s = v.status
    lines = [f"vehicle {v.name}: {s.get('state', 'no status yet')}"
             + (f", up {_num(s['uptime_s'], '.0f', ' s')}" if "uptime_s" in s else "")
             + (f" ({s['reason']})" if "reason" in s else "")]  # fmt: skip
    clock, pps = _dict(s.get("clock")), _dict(s.get("pps"))
    if clock or pps:
        sigma = clock.get("sigma_ns")
        sigma_text = _num(sigma / 1e6 if isinstance(sigma, int | float) else None, ".3f", " ms")
        lines.append(
            f"  clock    {clock.get('quality', '-')}, sigma {sigma_text}, "
            f"PPS {pps.get('source', '-')}{' MISSING' if pps.get('missing') else ''}, "
            f"last edge {_num(clock.get('pps_age_s'), '.1f', ' s')} ago, "
            f"accepted {clock.get('pps_accepted', '-')}/{clock.get('pps_edges', '-')}"
        )
    for port, info in _dict(s.get("ports")).items():
        session = _dict(info.get("session"))
        drops = f"{info.get('bytes_dropped', 0)} B dropped, {info.get('rejected', 0)} rejected"
        lines.append(
            f"  {port:<8} {info.get('protocol', '-')} {session.get('state', '-')}, "
            f"{_num(v.rates.get(port), '.1f', '/s')}, {drops}, "
            f"age {_num(info.get('age_s'), '.2f', ' s')}, "
            f"last error {session.get('last_error') or '-'}"
        )
    rec = _dict(s.get("recorder"))
    if rec:
        current = rec.get("current_file")
        free = rec.get("free_bytes", rec.get("disk_free_bytes"))
        lines.append(
            f"  recorder {rec.get('state', '-')}, {Path(current).name if current else '-'}, "
            f"{_size(rec.get('bytes_written'))} written, free {_size(free)}, "
            f"dropped {rec.get('dropped', 0)}"
            + (f", errors {len(rec['errors'])}" if rec.get("errors") else "")
        )
    filt = _dict(s.get("filter"))
    if filt or v.pose:
        model = v.pose.get("model_set", filt.get("model_set", "-"))
        updates = " ".join(f"{k} {n}" for k, n in _dict(filt.get("updates")).items())
        extra = "".join(f", {key} {filt[key]}" for key in ("integrity", "resets") if key in filt)
        lines.append(
            f"  filter   {model}, poses {filt.get('poses', '-')}, updates {updates or '-'}, "
            f"errors {filt.get('errors', 0)}{extra}"
        )
    p = v.pose
    if p:
        lines.append(
            f"  pose     {_num(p.get('lat_deg'), '.7f')} {_num(p.get('lon_deg'), '.7f')}, "
            f"sigma N {_num(p.get('sigma_north_m'), '.2f')} E "
            f"{_num(p.get('sigma_east_m'), '.2f', ' m')}, heading "
            f"{_num(p.get('heading_deg'), '.1f')} (sigma {_num(p.get('sigma_heading_deg'), '.1f')})"
            f" deg, {_num(p.get('speed_mps'), '.1f', ' m/s')}, "
            f"GPS age {_num(p.get('gps_age_s'), '.1f', ' s')}, {p.get('time_quality', '-')}"
        )
    mqtt = _dict(s.get("mqtt"))
    if mqtt:
        lines.append(
            f"  mqtt     {'connected' if mqtt.get('connected') else 'DISCONNECTED'}, "
            f"published {mqtt.get('published', '-')}, queued {mqtt.get('queued', '-')}, "
            f"dropped {mqtt.get('dropped_queue_full', 0)}"
            + (f", last error {mqtt['last_error']}" if mqtt.get("last_error") else "")
        )
    return lines


class Monitor:
    """The vehicles seen so far, fed by MQTT messages."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.vehicles: dict[str, Vehicle] = {}

    def on_message(self, topic: str, payload: bytes, now: float) -> Vehicle | None:
        """The vehicle whose status came (None for a pose or something unreadable)."""
        if not topic.startswith(self.prefix + "/"):
            return None
        name, _, kind = topic[len(self.prefix) + 1 :].partition("/")
        try:
            message = json.loads(payload)
        except ValueError:
            return None
        if not isinstance(message, dict):
            return None
        vehicle = self.vehicles.setdefault(name, Vehicle(name))
        if kind == "pose":
            vehicle.pose = message
            return None
        vehicle.on_status(message, now)
        return vehicle

    def lines(self) -> list[str]:
        return [
            line for name in sorted(self.vehicles) for line in vehicle_lines(self.vehicles[name])
        ]


def _client(cfg: MqttConfig) -> aiomqtt.Client:
    return aiomqtt.Client(
        cfg.host,
        cfg.port,
        username=cfg.username,
        password=password(cfg),
        keepalive=cfg.keepalive_s,
        tls_params=tls_parameters(cfg, key_password(cfg)),
        timeout=10.0,
    )


async def _watch(args: argparse.Namespace, config: Config) -> int:
    cfg = config.mqtt
    vehicle = args.vehicle or config.daemon.vehicle
    monitor = Monitor(cfg.topic_prefix)
    live = None
    if not args.once and sys.stdout.isatty():
        from rich.live import Live  # noqa: PLC0415
        from rich.text import Text  # noqa: PLC0415

        def screen() -> Text:
            shown = monitor.lines() or [f"waiting for memsnav/{vehicle}/status ..."]
            return Text("\n".join([*shown, "", f"broker {cfg.host}:{cfg.port}, Ctrl-C quits"]))

        live = Live(screen(), auto_refresh=False, screen=False)
        live.start()
    deadline = time.monotonic() + args.timeout
    try:
        async with _client(cfg) as client:
            for name in ("status", "pose"):
                await client.subscribe(f"{cfg.topic_prefix}/{vehicle}/{name}", qos=1)
            messages = client.messages.__aiter__()
            while True:
                wait = max(0.05, deadline - time.monotonic()) if args.once else None
                try:
                    message = await asyncio.wait_for(messages.__anext__(), wait)
                except TimeoutError:
                    break
                payload = message.payload
                data = payload if isinstance(payload, bytes) else str(payload).encode()
                seen = monitor.on_message(str(message.topic), data, time.monotonic())
                if args.once:
                    # the retained statuses come at once, a pose within its period: a
                    # moment more for those, then the snapshot
                    if seen is not None:
                        deadline = min(deadline, time.monotonic() + ONCE_GRACE_S)
                    everyone = monitor.vehicles.values()
                    if vehicle != "+" and all(v.status and v.pose for v in everyone):
                        break
                elif live is not None:
                    live.update(screen(), refresh=True)
                elif seen is not None:
                    print("\n".join(vehicle_lines(seen)), flush=True)
    except aiomqtt.MqttError as exc:
        print(f"memsnav monitor: {cfg.host}:{cfg.port}: {exc}", file=sys.stderr)
        return 2
    finally:
        if live is not None:
            live.stop()
    if args.once:
        if not monitor.vehicles:
            print(f"memsnav monitor: no status of {vehicle} within {args.timeout:g} s",
                  file=sys.stderr)  # fmt: skip
            return 1
        print("\n".join(monitor.lines()), flush=True)
    return 0


def run(args: argparse.Namespace) -> int:
    try:
        config = load_config(args.config) if args.config else Config()
        mqtt = config.mqtt
        changes = {k: v for k, v in (("host", args.host), ("port", args.port)) if v is not None}
        if changes:
            import dataclasses  # noqa: PLC0415

            config = dataclasses.replace(config, mqtt=dataclasses.replace(mqtt, **changes))
    except (ConfigError, ValueError, OSError) as exc:
        print(f"memsnav monitor: {exc}", file=sys.stderr)
        return 2
    vehicle = args.vehicle or config.daemon.vehicle
    if vehicle != "+" and (not vehicle or any(c in vehicle for c in "/#+")):
        print(f"memsnav monitor: --vehicle {vehicle!r}: one topic level, or +", file=sys.stderr)
        return 2
    try:
        return asyncio.run(_watch(args, config))
    except BrokenPipeError:
        raise
    except OSError as exc:  # the password file, the CA file
        print(f"memsnav monitor: {exc}", file=sys.stderr)
        return 2
