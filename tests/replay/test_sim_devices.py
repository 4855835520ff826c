"""Device byte streams: through the real encoders, back through the real framers and decoders."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from daemon.config import parse_config
from drivers import registry
from drivers.records import CompassReading, GpsFix, GpsTimeMark, ImuSample, Record, SatelliteView
from replay.sim.clock import NS
from replay.sim.config import compass_error_sigma_deg, daemon_config_text
from replay.sim.devices import (
    DEFAULT_PORTS,
    SIRF_GPS_PORT,
    LinkOverloadedError,
    PortSpec,
    device_streams,
    misread_at_baud,
)
from replay.sim.sensors import CompassModel, GpsModel, SimulatedDrive, simulate_drive
from replay.sim.trajectory import paper_drive


@pytest.fixture(scope="module")
def drive() -> SimulatedDrive:
    return simulate_drive(paper_drive(5, duration_s=60.0, static_start_s=5.0), seed=5)


def decode_stream(protocol: str, chunks: list[Any], options: Any = None) -> list[Record]:
    framer = registry.make_framer(protocol, options)
    decoder = registry.make_decoder(protocol, options)
    out: list[Record] = []
    for chunk in chunks:
        for frame in framer.feed(chunk.data, chunk.arrival_ns):
            out.extend(decoder.decode(frame))
    for frame in framer.flush():
        out.extend(decoder.decode(frame))
    flush = getattr(decoder, "flush", None)
    if flush is not None:
        out.extend(flush())
    assert sum(framer.stats.rejected.values()) == 0
    return out


def test_imu_packets_decode_back_to_the_simulated_samples(drive: SimulatedDrive) -> None:
    streams = device_streams(drive, {"imu": DEFAULT_PORTS["imu"]})
    decoded = [
        r
        for r in decode_stream("rga300ca", streams.streams["imu"].chunks)
        if isinstance(r, ImuSample)
    ]
    assert len(decoded) == len(drive.imu) == streams.counts()["imu"]
    for sim, got in zip(drive.imu, decoded, strict=True):
        # the simulator quantises on the wire grid: the values come back exactly
        assert got.gyro_z == pytest.approx(sim.gyro_z, abs=1e-12)
        assert got.accel_x == pytest.approx(sim.accel_x, abs=1e-12)
        assert got.accel_y == pytest.approx(sim.accel_y, abs=1e-12)
        assert got.accel_z == pytest.approx(sim.accel_z, abs=1e-12)
    # the unit's 16-bit timer unwraps to the device clock: 20 Hz at 0.79 us/tick
    ticks = np.diff([s.timer_ticks for s in decoded])
    assert np.median(ticks) * 790e-9 == pytest.approx(0.05, rel=1e-4)


def test_gps_nmea_cycles_decode_back_to_the_fixes(drive: SimulatedDrive) -> None:
    streams = device_streams(drive, {"gps": DEFAULT_PORTS["gps"]})
    fixes = [
        r for r in decode_stream("nmea", streams.streams["gps"].chunks) if isinstance(r, GpsFix)
    ]
    assert len(fixes) == len(drive.gps) == streams.counts()["gps"]
    lsb = math.radians(1e-4 / 60.0)  # ddmm.mmmm
    for sim, got in zip(drive.gps, fixes, strict=True):
        assert got.time_utc_ns == sim.time_utc_ns
        assert got.fix_mode == sim.fix_mode
        assert got.lat_rad == pytest.approx(sim.lat_rad, abs=lsb)
        assert got.lon_rad == pytest.approx(sim.lon_rad, abs=lsb)
        assert got.speed_mps == pytest.approx(sim.speed_mps, abs=0.001)
    # a SiRF Star II cycle at 4800 baud: first byte ~100 ms after the epoch, done well within 1 s
    for m in streams.streams["gps"].messages:
        assert m.start_utc_ns - m.measured_utc_ns == 100_000_000
        assert (m.end_utc_ns - m.start_utc_ns) == round(len(m.data) * 10 * NS / 4800)
        assert m.end_utc_ns - m.measured_utc_ns < 900_000_000


def test_chunk_arrivals_follow_baud_latency_and_host_clock(drive: SimulatedDrive) -> None:
    spec = DEFAULT_PORTS["imu"]
    streams = device_streams(drive, {"imu": spec})
    stream = streams.streams["imu"]
    assert all(len(c.data) <= spec.fifo_bytes for c in stream.chunks)
    arrivals = [c.arrival_ns for c in stream.chunks]
    assert arrivals == sorted(arrivals)
    # each message's last chunk: host time of its last byte + read latency + jitter
    at = 0
    for m in stream.messages:
        n = -(-len(m.data) // spec.fifo_bytes)
        last = stream.chunks[at + n - 1]
        at += n
        wire_end = drive.clock.host_ns(m.end_utc_ns)
        delay = last.arrival_ns - wire_end
        assert spec.read_latency_ns <= delay <= spec.read_latency_ns + spec.read_jitter_ns
        assert m.start_utc_ns - m.measured_utc_ns == round(spec.output_latency_s * NS)
    assert sum(stream.chunk_samples) == len(stream.messages)


def test_streams_are_deterministic_and_merge_in_arrival_order(drive: SimulatedDrive) -> None:
    ports = {k: v for k, v in DEFAULT_PORTS.items() if k != "compass"}
    a = device_streams(drive, ports)
    b = device_streams(drive, ports)
    merged = list(a.chunks())
    assert merged == list(b.chunks())
    assert [c.arrival_ns for c in merged] == sorted(c.arrival_ns for c in merged)
    assert len(merged) == sum(len(s.chunks) for s in a.streams.values())


def test_an_overloaded_link_is_refused(drive: SimulatedDrive) -> None:
    slow = PortSpec("imu", "rga300ca", 4800)  # 24-byte packets at 20 Hz need 4800 bit/s + framing
    with pytest.raises(LinkOverloadedError, match="imu"):
        device_streams(drive, {"imu": slow})


def test_wrong_baud_reader_sees_garbage_right_baud_sees_the_data() -> None:
    data = b"$GPGGA,160006.00,5104.8031,N*12\r\n"
    assert misread_at_baud(data, 4800, 4800) == data
    fast = misread_at_baud(data, 4800, 38400)
    assert fast != data and len(fast) > len(data)  # one byte at 4800 looks like several
    framer = registry.make_framer("nmea")
    assert framer.feed(fast) == []


def test_compass_lines_decode_back_to_the_readings(drive: SimulatedDrive) -> None:
    streams = device_streams(drive, {"compass": DEFAULT_PORTS["compass"]})
    records = decode_stream("hmr3300", streams.streams["compass"].chunks)
    readings = [r for r in records if isinstance(r, CompassReading)]
    assert len(readings) == len(drive.compass) == streams.counts()["compass"]
    tenth = math.radians(0.1) / 2 + 1e-9
    for sim, got in zip(drive.compass, readings, strict=True):
        assert sim.heading_rad is not None and got.heading_rad is not None
        d = math.remainder(got.heading_rad - sim.heading_rad, 2 * math.pi)
        assert abs(d) <= tenth
        assert got.pitch_rad == pytest.approx(sim.pitch_rad, abs=tenth)
        assert got.roll_rad == pytest.approx(sim.roll_rad, abs=tenth)
    line = streams.streams["compass"].messages[0].data
    assert line.endswith(b"\r\n") and line.count(b",") == 2


def test_gps_sirf_binary_cycles_decode_back(drive: SimulatedDrive) -> None:
    streams = device_streams(drive, {"gps": SIRF_GPS_PORT})
    records = decode_stream("sirf", streams.streams["gps"].chunks)
    fixes = [r for r in records if isinstance(r, GpsFix)]
    marks = [r for r in records if isinstance(r, GpsTimeMark) and r.pps_aligned]
    assert len(fixes) == len(drive.gps) == len(marks)
    metre = 1.0 / 6_378_137.0
    for sim, got, mark in zip(drive.gps, fixes, marks, strict=True):
        assert got.time_utc_ns == sim.time_utc_ns == mark.utc_ns
        assert got.lat_rad == pytest.approx(sim.lat_rad, abs=2 * metre)  # ECEF in whole metres
        assert got.lon_rad == pytest.approx(sim.lon_rad, abs=3 * metre)
    assert any(isinstance(r, SatelliteView) for r in records)


def test_the_recorded_config_carries_the_simulated_gps_and_compass_errors() -> None:
    drive = simulate_drive(paper_drive(1, duration_s=20), seed=1)
    config = parse_config(daemon_config_text(device_streams(drive)))
    assert config.filter.gps_error_sigma_m == GpsModel().horizontal_sigma_m
    assert config.filter.gps_error_tau_s == GpsModel().correlation_time_s
    assert config.filter.compass_error_sigma_deg == pytest.approx(0.644, abs=1e-3)
    assert compass_error_sigma_deg(drive) == pytest.approx(math.sqrt(0.65 / 2 + 0.3**2))
    exact = simulate_drive(
        paper_drive(1, duration_s=20), seed=1,
        gps_model=GpsModel(horizontal_sigma_m=0.0),
        compass_model=CompassModel(deviation_deg=(0.0, 0.0, 0.0, 0.0), gm_sigma_deg=0.0),
    )  # fmt: skip
    config = parse_config(daemon_config_text(device_streams(exact)))
    assert config.filter.gps_error_sigma_m is None and config.filter.compass_error_sigma_deg is None
