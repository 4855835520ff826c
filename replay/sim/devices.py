"""Device byte streams: a simulated drive as the exact bytes each serial port carries, and when.

Every record goes through its driver's encoder (``drivers.registry.encode``),
so the bytes are what the real device sends and what the real framers and
decoders read back.  Timing, per port (:class:`PortSpec`):

* a device starts sending ``output_latency_s`` after the measurement (IMU: the
  packet after the sample, GPS: the NMEA cycle after the epoch's fix is
  computed, compass: the line after its reading);
* the bytes leave at the baud rate, ``bits_per_byte`` (10 for 8N1) per byte; a
  message waits while the previous one is still on the wire (a link that
  cannot carry its data rate is refused: :class:`LinkOverloadedError`);
* the host sees them in chunks of at most ``fifo_bytes`` (UART FIFO / USB
  packet), each ``read_latency_ns`` + uniform(0, ``read_jitter_ns``) after the
  chunk's last byte left the wire; arrival times never go backwards.

Times are on the simulated GPS/UTC scale, mapped to the host monotonic clock
with the drive's :class:`~replay.sim.clock.HostClock` (drift, steps).

The GPS port carries, per epoch, what a SiRF Star II sends: in NMEA (the
default: GGA, GSA, RMC every second and a GSV group every ``gsv_every_s``),
or in SiRF binary (``protocol = "sirf"``: MID 52 PPS time, MID 41 geodetic
navigation data, MID 7 clock status, MID 4 tracker data every
``gsv_every_s``).

Usage::

    streams = device_streams(drive)              # default ports and options
    for chunk in streams.chunks():               # all ports, in arrival order
        pipeline.feed(chunk.port, chunk.arrival_ns, chunk.data)
    streams.counts()                             # {"imu": ..., "gps": ..., "compass": ...}
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from drivers import registry
from drivers.gpstime import leap_seconds_at_utc
from drivers.hmr3300.options import load_options as hmr3300_options
from drivers.records import (
    ClockStatus,
    CompassReading,
    GpsFix,
    GpsTimeMark,
    ImuSample,
    ImuVariant,
    RawChunk,
    Record,
    SatelliteInfo,
    SatelliteView,
    Stamp,
)
from drivers.rga300ca.options import load_options as rga300ca_options
from replay.sim.clock import NS, HostClock
from replay.sim.sensors import SimulatedDrive


class LinkOverloadedError(ValueError):
    """More bytes per second than the baud rate carries."""


@dataclass(frozen=True, slots=True)
class PortSpec:
    """One serial device as the simulator drives it."""

    name: str  # the daemon's device name: "imu", "gps", "compass"
    protocol: str  # drivers.registry protocol
    baud: int
    options: Mapping[str, object] = field(default_factory=dict)  # the protocol's options table
    output_latency_s: float = 0.002  # measurement -> first byte on the wire
    bits_per_byte: int = 10  # 8N1: start + 8 data + stop
    fifo_bytes: int = 16  # at most this many bytes per host read
    read_latency_ns: int = 200_000  # last byte of a chunk on the wire -> read() returns
    read_jitter_ns: int = 1_000_000  # + uniform 0..jitter (scheduling, USB polling)
    gsv_every_s: int = 5  # GPS only: satellites every this many epochs

    @property
    def byte_time_ns(self) -> float:
        return self.bits_per_byte * NS / self.baud


DEFAULT_PORTS: dict[str, PortSpec] = {
    # RGA300CA continuous mode, 38400 8N1 (VRPN); the packet follows the sample
    "imu": PortSpec("imu", "rga300ca", 38_400, output_latency_s=0.001),
    # SiRF Star II NMEA at 4800 8N1 (NMEA-0183 default); the cycle starts ~100 ms after the epoch
    "gps": PortSpec("gps", "nmea", 4_800, output_latency_s=0.100),
    # HMR3300 heading mode, 19200 8N1
    "compass": PortSpec("compass", "hmr3300", 19_200, output_latency_s=0.002),
}

# the same receiver in SiRF binary mode (SiRF's binary default is 38400 8N1)
SIRF_GPS_PORT = PortSpec("gps", "sirf", 38_400, output_latency_s=0.100)


@dataclass(frozen=True, slots=True)
class WireMessage:
    """One device message on the wire: the bytes of one or more records."""

    measured_utc_ns: int  # measurement time of the record(s) it carries
    start_utc_ns: int  # first byte's start bit
    end_utc_ns: int  # last byte's stop bit
    data: bytes
    samples: int  # how many of the device's samples it carries (IMU packet, fix, heading line)


@dataclass(frozen=True, slots=True)
class DeviceStream:
    spec: PortSpec
    messages: list[WireMessage]
    chunks: list[RawChunk]
    chunk_samples: list[int]  # per chunk: samples whose last byte it carries

    @property
    def samples(self) -> int:
        return sum(m.samples for m in self.messages)

    @property
    def data(self) -> bytes:
        return b"".join(c.data for c in self.chunks)


@dataclass(frozen=True, slots=True)
class DeviceStreams:
    """The three ports of one simulated drive, plus its PPS edges and host clock."""

    streams: dict[str, DeviceStream]
    drive: SimulatedDrive

    @property
    def clock(self) -> HostClock:
        return self.drive.clock

    def counts(self) -> dict[str, int]:
        """Samples per port: IMU packets, GPS fixes (epochs), compass readings."""
        return {name: s.samples for name, s in self.streams.items()}

    def chunks(self) -> Iterator[RawChunk]:
        """Every port's chunks merged in arrival order (ties: port order)."""
        order = {name: i for i, name in enumerate(self.streams)}
        yield from heapq.merge(
            *(s.chunks for s in self.streams.values()),
            key=lambda c: (c.arrival_ns, order[c.port]),
        )


def device_streams(
    drive: SimulatedDrive,
    ports: Mapping[str, PortSpec] | None = None,
    *,
    seed: int | None = None,
) -> DeviceStreams:
    """Encode ``drive`` for each port and time every byte (see the module docstring).

    ``seed`` drives the read jitter (default: the drive's seed).
    """
    ports = dict(DEFAULT_PORTS if ports is None else ports)
    rng = np.random.default_rng([drive.seed if seed is None else seed, 9301])
    streams: dict[str, DeviceStream] = {}
    for name, spec in ports.items():
        if spec.protocol == "rga300ca":
            payloads = _imu_payloads(drive, spec)
        elif spec.protocol == "hmr3300":
            payloads = _compass_payloads(drive, spec)
        elif spec.protocol in ("nmea", "sirf"):
            payloads = _gps_payloads(drive, spec)
        else:
            raise ValueError(f"port {name!r}: the simulator has no device for {spec.protocol!r}")
        messages = _schedule(payloads, spec, name)
        chunks, completes = _chunk(messages, spec, drive.clock, rng, name)
        streams[name] = DeviceStream(spec, messages, chunks, completes)
    return DeviceStreams(streams=streams, drive=drive)


# ---------------------------------------------------------------------------------------------
# records -> payloads (measurement time, bytes, samples)

_Payload = tuple[int, bytes, int]


class _Encoder:
    """``drivers.registry.encode`` for one port, with its options validated once.

    The RGA300CA and HMR3300 modules accept their parsed options object in
    place of the table; parsing the table for each of ~14,000 packets would
    dominate the simulation's run time.
    """

    def __init__(self, spec: PortSpec) -> None:
        self.module = registry.protocol_module(spec.protocol)
        self.options: object = spec.options
        registry.make_decoder(spec.protocol, spec.options)  # strict check, errors name the key
        if spec.protocol == "rga300ca":
            self.options = rga300ca_options(spec.options)
        elif spec.protocol == "hmr3300":
            self.options = hmr3300_options(spec.options)

    def __call__(self, record: Record) -> bytes:
        data: bytes = self.module.encode(record, self.options)
        return data


def _time_of(record: ImuSample | CompassReading | GpsFix) -> int:
    if record.stamp.time_ns is None:
        raise ValueError("simulated records carry their measurement time")
    return record.stamp.time_ns


def _imu_payloads(drive: SimulatedDrive, spec: PortSpec) -> list[_Payload]:
    variant = str(spec.options.get("variant", "aa55"))
    tick_ns = float(spec.options.get("timer_tick_ns", 790.0))  # type: ignore[arg-type]
    down = spec.options.get("timer_direction", "down") == "down"
    # the timer counts the unit's own oscillator, which also paces its samples: in
    # device time the samples are exactly one nominal period apart
    period_ns = NS / drive.imu_rate_hz
    encode = _Encoder(spec)
    out: list[_Payload] = []
    for index, sample in enumerate(drive.imu):
        t = _time_of(sample)
        ticks = round(index * period_ns / tick_ns)
        g = math.hypot(sample.accel_y or 0.0, sample.accel_z or 0.0)
        record = replace(
            sample,
            variant=ImuVariant(variant),
            # the unit's own level estimate from its accelerometers
            roll=math.atan2(-(sample.accel_y or 0.0), -(sample.accel_z or -1.0)),
            pitch=math.atan2(sample.accel_x or 0.0, g),
            timer_raw=(-ticks if down else ticks) % 65536,
            temperature_c=31.0,
            part_number=0,
            status=0,
        )
        out.append((t, encode(record), 1))
    return out


def _compass_payloads(drive: SimulatedDrive, spec: PortSpec) -> list[_Payload]:
    encode = _Encoder(spec)
    return [(_time_of(r), encode(r), 1) for r in drive.compass]


def _gps_payloads(drive: SimulatedDrive, spec: PortSpec) -> list[_Payload]:
    sky = _Sky(drive.seed)
    encode = _Encoder(spec)
    out: list[_Payload] = []
    for i, fix in enumerate(drive.gps):
        t = _time_of(fix)
        records: list[Record] = []
        show_sats = spec.gsv_every_s > 0 and i % spec.gsv_every_s == 0
        if spec.protocol == "sirf":
            week, tow = fix.gps_week, fix.gps_tow_s
            stamp = Stamp(arrival_ns=0)
            records.append(
                GpsTimeMark(
                    stamp, "sirf:52", t, week, tow, leap_seconds_at_utc(t), pps_aligned=True
                )
            )
            records.append(fix)
            records.append(
                ClockStatus(
                    stamp,
                    gps_week=week or 0,
                    gps_tow_s=tow or 0.0,
                    svs_used=fix.num_sats or 0,
                    drift_hz=94_315.0,
                    bias_ns=250_000.0,
                    estimated_gps_time_ms=round((tow or 0.0) * 1000),
                )
            )
        else:
            records.append(fix)
        if show_sats:
            records.append(sky.view(t, fix.num_sats or 0))
        data = b"".join(encode(r) for r in records)
        out.append((t, data, 1))
    return out


class _Sky:
    """A plausible, slowly turning constellation for GSV / MID 4 (deterministic per seed)."""

    def __init__(self, seed: int) -> None:
        rng = np.random.default_rng([seed, 4242])
        self.prns = sorted(rng.choice(np.arange(1, 33), size=10, replace=False).tolist())
        self.elev = rng.uniform(10.0, 80.0, 10)
        self.azim = rng.uniform(0.0, 360.0, 10)
        self.snr = rng.uniform(33.0, 46.0, 10)

    def view(self, utc_ns: int, used: int) -> SatelliteView:
        turn = (utc_ns / NS % 86_164) / 86_164 * 720.0  # two orbits a sidereal day
        order = np.argsort(-self.elev)
        sats = tuple(
            SatelliteInfo(
                prn=int(self.prns[i]),
                elevation_rad=math.radians(round(float(self.elev[i]))),
                azimuth_rad=math.radians(round(float((self.azim[i] + turn) % 360.0))),
                snr_dbhz=float(round(float(self.snr[i]))),
                used=bool(rank < used),
            )
            for rank, i in enumerate(order.tolist())
        )
        return SatelliteView(stamp=Stamp(arrival_ns=0), source="sim", satellites=sats)


# ---------------------------------------------------------------------------------------------
# timing


def _schedule(payloads: list[_Payload], spec: PortSpec, name: str) -> list[WireMessage]:
    byte_ns = spec.byte_time_ns
    messages: list[WireMessage] = []
    free_at = -(2**62)
    latency = round(spec.output_latency_s * NS)
    for measured, data, samples in payloads:
        start = max(measured + latency, free_at)
        end = start + round(len(data) * byte_ns)
        messages.append(WireMessage(measured, start, end, data, samples))
        free_at = end
    if len(messages) > 10:
        span = messages[-1].measured_utc_ns - messages[0].measured_utc_ns
        busy = sum(m.end_utc_ns - m.start_utc_ns for m in messages)
        if span > 0 and busy > 0.98 * span:
            raise LinkOverloadedError(
                f"port {name!r}: {busy / span:.0%} of the time on the wire at {spec.baud} baud"
            )
    return messages


def _chunk(
    messages: list[WireMessage],
    spec: PortSpec,
    clock: HostClock,
    rng: np.random.Generator,
    name: str,
) -> tuple[list[RawChunk], list[int]]:
    byte_ns = spec.byte_time_ns
    chunks: list[RawChunk] = []
    completes: list[int] = []
    last = -(2**62)
    for m in messages:
        for at in range(0, len(m.data), spec.fifo_bytes):
            piece = m.data[at : at + spec.fifo_bytes]
            wire_end = m.start_utc_ns + round((at + len(piece)) * byte_ns)
            delay = spec.read_latency_ns + int(rng.integers(0, spec.read_jitter_ns + 1))
            arrival = max(clock.host_ns(wire_end) + delay, last)
            chunks.append(RawChunk(port=name, arrival_ns=arrival, data=piece))
            completes.append(m.samples if at + spec.fifo_bytes >= len(m.data) else 0)
            last = arrival
    return chunks, completes


# ---------------------------------------------------------------------------------------------
# a receiver at the wrong baud rate


def misread_at_baud(data: bytes, tx_baud: int, rx_baud: int, bits_per_byte: int = 10) -> bytes:
    """The bytes a UART at ``rx_baud`` makes of ``data`` sent at ``tx_baud`` (8N1 both).

    The receiver waits for a falling edge (start bit), samples each bit in its
    middle at its own rate and delivers the 8 data bits; a low stop bit is a
    framing error, which Linux (no PARMRK) delivers as the byte read anyway.
    """
    n_bits = len(data) * bits_per_byte
    line = np.ones(n_bits + 4 * bits_per_byte, dtype=np.uint8)  # idle high after the data
    for i, byte in enumerate(data):
        base = i * bits_per_byte
        line[base] = 0  # start bit
        for b in range(8):
            line[base + 1 + b] = (byte >> b) & 1  # LSB first; the stop bit stays 1

    def level(t: float) -> int:
        index = int(t * tx_baud)
        return int(line[index]) if index < len(line) else 1

    out = bytearray()
    t = 0.0
    end = n_bits / tx_baud
    step = 1.0 / (4 * max(tx_baud, rx_baud))
    while t < end:
        if level(t) == 1:
            t += step
            continue
        value = 0
        for b in range(8):
            value |= level(t + (1.5 + b) / rx_baud) << b
        out.append(value)
        t += 9.5 / rx_baud  # at the stop bit's middle: hunt for the next start bit from here
        while t < end and level(t) == 0:
            t += step
    return bytes(out)
