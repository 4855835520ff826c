"""The live simulator on real pseudo-terminals: real pace, PPS over a real socket, faults."""

from __future__ import annotations

import os
import socket
import struct
import time
from pathlib import Path

import numpy as np
import pytest
import serial

from replay.sim.clock import NS
from replay.sim.devices import DEFAULT_PORTS, DeviceStreams, device_streams
from replay.sim.live import LiveSimulator
from replay.sim.sensors import simulate_drive
from replay.sim.trajectory import Route, RouteOptions, Straight, build_trajectory

PORTS = {k: v for k, v in DEFAULT_PORTS.items() if k != "compass"}


def _streams(metres: float, seed: int = 3) -> DeviceStreams:
    route = Route(RouteOptions(static_start_s=1.0, static_end_s=1.0), (Straight(metres, 20.0),))
    drive = simulate_drive(build_trajectory(route, seed=seed), seed=seed)
    return device_streams(drive, PORTS)


def _read_all(
    sers: dict[str, serial.Serial],
    until: float,
    got: dict[str, list[tuple[int, bytes]]],
    pps: tuple[socket.socket, list[tuple[int, int]]] | None = None,
) -> None:
    while time.monotonic() < until:
        for name, ser in sers.items():
            data = ser.read(4096)
            if data:
                got[name].append((time.monotonic_ns(), data))
        if pps is not None:  # a datagram queue holds only ~10 edges: keep reading
            pps[1].extend(_edges(pps[0]))
        time.sleep(0.0003)


def _pps_socket(path: Path) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(os.fspath(path))
    sock.setblocking(False)
    return sock


def _edges(sock: socket.socket) -> list[tuple[int, int]]:
    out = []
    while True:
        try:
            out.append(struct.unpack("!Qq", sock.recv(64)))
        except BlockingIOError:
            return out


def test_bytes_arrive_complete_at_the_devices_pace_with_pps(tmp_path: Path) -> None:
    streams = _streams(8.0)
    sock = _pps_socket(tmp_path / "pps.sock")
    with LiveSimulator(streams, pps_path=tmp_path / "pps.sock") as sim:
        sers = {n: serial.Serial(p, 38400, timeout=0) for n, p in sim.ports.items()}
        got: dict[str, list[tuple[int, bytes]]] = {n: [] for n in sers}
        sim.start()
        edges: list[tuple[int, int]] = []
        until = time.monotonic() + sim.start_delay_s + sim.duration_s + 0.5
        _read_all(sers, until, got, (sock, edges))
        assert sim.wait(2.0) and sim.error is None
        assert sim.sent == streams.counts()
        for name, ser in sers.items():
            stream = streams.streams[name]
            assert b"".join(b for _, b in got[name]) == stream.data  # nothing lost or altered
            # when did each chunk's last byte reach the reader, against its schedule?
            ends = np.cumsum([len(c.data) for c in stream.chunks])
            read_ends = np.cumsum([len(b) for _, b in got[name]])
            read_at = np.array([t for t, _ in got[name]])[np.searchsorted(read_ends, ends)]
            due = np.array([sim.real_ns(c.arrival_ns) for c in stream.chunks])
            err_ms = (read_at - due) / 1e6
            assert np.percentile(err_ms, 50) < 2.0, name
            assert np.percentile(err_ms, 95) < 25.0, name  # shared, loaded machine (load ~10)
            assert err_ms.min() > -0.05, name  # never early
            ser.close()
        edges += _edges(sock)
    sock.close()
    assert [s for s, _ in edges] == list(range(1, len(edges) + 1))
    assert len(edges) == sim.pps_sent == len(streams.drive.pps)
    # the edges carry the real monotonic time they were sent at, mapped from the sim clock
    sent_at = np.array([h for _, h in edges])
    due = np.array([sim.real_ns(e.host_ns) for e in streams.drive.pps])
    assert np.all(sent_at >= due) and np.median(sent_at - due) < 2_000_000
    # host clock 50 ppm fast against GPS: edges 1.00005 s apart on the real clock
    assert np.median(np.diff(due)) == pytest.approx(1.00005 * NS, abs=15_000)


def test_speed_factor_and_faults(tmp_path: Path) -> None:
    streams = _streams(250.0, seed=4)
    sock = _pps_socket(tmp_path / "pps.sock")
    with LiveSimulator(streams, pps_path=tmp_path / "pps.sock", speed=10.0) as sim:
        assert sim.duration_s == pytest.approx(streams.drive.trajectory.duration_s / 10, abs=0.1)
        gps = serial.Serial(sim.ports["gps"], 4800, timeout=0)
        imu = serial.Serial(sim.ports["imu"], 38400, timeout=0)
        got: dict[str, list[tuple[int, bytes]]] = {"gps": [], "imu": []}
        edges: list[tuple[int, int]] = []
        sim.start()
        _read_all({"gps": gps, "imu": imu}, time.monotonic() + 1.0, got, (sock, edges))
        sim.garbage("gps", 50)
        sim.wrong_baud("gps", 40, rx_baud=38400)  # what a reader at the wrong speed gets
        sim.pause_pps()
        sim.gps_outage(5.0)  # drive seconds
        # unplug the IMU: the reader sees a hang-up; the name comes back with a new pty
        sim.close_port("imu", reopen_after_s=0.3)
        with pytest.raises(serial.SerialException):
            for _ in range(50):
                imu.read(4096)
                time.sleep(0.01)
        imu.close()
        assert not os.path.lexists(sim.ports["imu"])  # unplugged: the name is gone
        time.sleep(0.5)
        assert sim.reopened["imu"] == 1
        assert os.readlink(sim.ports["imu"]).startswith("/dev/pts/")
        imu = serial.Serial(sim.ports["imu"], 38400, timeout=0)
        _read_all({"gps": gps}, time.monotonic() + 0.5, got, (sock, edges))
        sim.resume_pps()
        _read_all({"gps": gps, "imu": imu}, time.monotonic() + sim.duration_s, got, (sock, edges))
        assert sim.wait(10.0) and sim.error is None
        gps.close()
        imu.close()
        edges += _edges(sock)
    sock.close()
    assert not any(os.path.lexists(p) for p in sim.ports.values())  # closed: names gone
    assert sim.lost["imu"] > 0  # samples while unplugged are gone, and counted
    assert sim.sent["imu"] + sim.lost["imu"] == streams.counts()["imu"]
    assert sim.sent["gps"] == streams.counts()["gps"]
    # PPS paused: fewer edges than seconds, and the counter did not jump
    assert 0 < len(edges) < len(streams.drive.pps)
    assert [s for s, _ in edges] == list(range(1, len(edges) + 1))
    text = b"".join(b for _, b in got["gps"])
    assert b",0,00," in text  # GGA with fix quality 0: the outage
    assert text != streams.streams["gps"].data  # garbage went in
    assert b"\x00\x00\x00" in text  # the wrong-baud burst: 4800 baud bits read at 38400
