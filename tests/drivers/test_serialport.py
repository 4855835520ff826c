"""The serial transport on real pseudo-terminals (os.openpty + pyserial)."""

from __future__ import annotations

import asyncio
import contextlib
import os
import time
from collections.abc import Iterator

import pytest

from drivers.serialport import SerialPortError, SerialReader, open_serial, read_chunks


@pytest.fixture
def pty() -> Iterator[tuple[int, str]]:
    master, slave = os.openpty()
    path = os.ttyname(slave)
    yield master, path
    for fd in (master, slave):
        with contextlib.suppress(OSError):
            os.close(fd)


def test_open_sets_baud_and_is_non_blocking(pty: tuple[int, str]) -> None:
    _, path = pty
    ser = open_serial(path, 38400)
    try:
        assert ser.baudrate == 38400
        assert ser.timeout == 0
        assert ser.read(100) == b""  # nothing there: returns at once
    finally:
        ser.close()


def test_open_rejects_bad_baud_and_missing_port(tmp_path: object) -> None:
    with pytest.raises(ValueError):
        open_serial("/dev/null", 0)
    with pytest.raises(SerialPortError):
        open_serial(f"{tmp_path}/no-such-tty", 9600)


def test_second_exclusive_open_is_refused(pty: tuple[int, str]) -> None:
    _, path = pty
    ser = open_serial(path, 9600)
    try:
        with pytest.raises(SerialPortError):
            open_serial(path, 9600)
    finally:
        ser.close()


def test_chunks_arrive_in_order_with_monotonic_stamps(pty: tuple[int, str]) -> None:
    master, path = pty
    payload = [bytes([i]) * 100 for i in range(20)]

    async def main() -> list[tuple[bytes, int]]:
        ser = open_serial(path, 115200)
        got: list[tuple[bytes, int]] = []
        reader = SerialReader(ser, lambda data, t: got.append((data, t)))
        reader.start()
        before = time.monotonic_ns()
        for part in payload:
            os.write(master, part)
            await asyncio.sleep(0.002)
        deadline = time.monotonic() + 5
        while sum(len(d) for d, _ in got) < 2000 and time.monotonic() < deadline:
            await asyncio.sleep(0.01)
        after = time.monotonic_ns()
        reader.close()
        await reader.wait_closed()  # a clean close returns
        assert all(before <= t <= after for _, t in got)
        return got

    got = asyncio.run(main())
    assert b"".join(d for d, _ in got) == b"".join(payload)
    stamps = [t for _, t in got]
    assert stamps == sorted(stamps)
    assert len(got) > 1  # separate writes arrive as separate chunks


def test_write_reaches_the_device(pty: tuple[int, str]) -> None:
    master, path = pty

    async def main() -> bytes:
        ser = open_serial(path, 38400)
        reader = SerialReader(ser, lambda data, t: None)
        reader.start()
        assert reader.write(b"R") == 1
        assert reader.write(b"*S\r\n") == 4
        reader.close()
        got = b""
        for _ in range(100):  # the pty may hand the two writes over in separate reads
            got += os.read(master, 100)
            if len(got) >= 5:
                break
        return got

    assert asyncio.run(main()) == b"R*S\r\n"


def test_hangup_raises_so_the_session_can_reconnect(pty: tuple[int, str]) -> None:
    master, path = pty

    async def main() -> bytes:
        ser = open_serial(path, 9600)
        got = bytearray()
        task = asyncio.create_task(read_chunks(ser, lambda data, t: got.extend(data)))
        os.write(master, b"last words")
        await asyncio.sleep(0.05)
        os.close(master)  # the "device" goes away
        with pytest.raises(SerialPortError):
            await asyncio.wait_for(task, 5)
        ser.close()
        return bytes(got)

    assert asyncio.run(main()) == b"last words"


def test_cancel_removes_the_reader(pty: tuple[int, str]) -> None:
    master, path = pty

    async def main() -> None:
        ser = open_serial(path, 9600)
        task = asyncio.create_task(read_chunks(ser, lambda data, t: None))
        await asyncio.sleep(0.01)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        # the descriptor is no longer watched: a second reader can take over
        got: list[bytes] = []
        reader = SerialReader(ser, lambda data, t: got.append(data))
        reader.start()
        os.write(master, b"x")
        for _ in range(100):
            if got:
                break
            await asyncio.sleep(0.01)
        reader.close()
        assert got == [b"x"]

    asyncio.run(main())


def test_consumer_exception_surfaces(pty: tuple[int, str]) -> None:
    master, path = pty

    def broken(data: bytes, arrival_ns: int) -> None:
        raise RuntimeError("consumer bug")

    async def main() -> None:
        ser = open_serial(path, 9600)
        reader = SerialReader(ser, broken)
        reader.start()
        os.write(master, b"x")
        with pytest.raises(RuntimeError, match="consumer bug"):
            await asyncio.wait_for(reader.wait_closed(), 5)
        reader.close()

    asyncio.run(main())


def test_imu_packets_through_a_pty_into_the_framer(pty: tuple[int, str]) -> None:
    # the transport and a framer together: odd-sized writes, every packet recovered in order
    import random

    from drivers import rga300ca
    from drivers.records import ImuSample, ImuVariant, Stamp

    master, path = pty
    samples = [
        ImuSample(Stamp(0), ImuVariant.AA55, gyro_z=0.01 * i, accel_z=-9.8, timer_raw=i)
        for i in range(200)
    ]
    stream = b"".join(rga300ca.encode(s) for s in samples)
    framer = rga300ca.make_framer()
    frames = []

    async def main() -> None:
        ser = open_serial(path, 38400)
        reader = SerialReader(ser, lambda data, t: frames.extend(framer.feed(data, t)))
        reader.start()
        rng = random.Random(3)
        at = 0
        while at < len(stream):
            n = rng.randint(1, 60)
            os.write(master, stream[at : at + n])
            at += n
            await asyncio.sleep(0)
        for _ in range(500):
            if len(frames) == len(samples):
                break
            await asyncio.sleep(0.01)
        reader.close()

    asyncio.run(main())
    decoder = rga300ca.make_decoder()
    got = [r for f in frames for r in decoder.decode(f)]
    assert [r.timer_raw for r in got] == list(range(200))  # type: ignore[union-attr]
    arrivals = [f.arrival_ns for f in frames]
    assert arrivals == sorted(arrivals) and arrivals[0] > 0
    assert framer.stats.bytes_in == len(stream)
