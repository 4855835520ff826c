"""Serial transport: a pyserial port read by the asyncio loop, each chunk stamped at arrival.

Parsing lives elsewhere (the framers are sans-IO); this module only moves
bytes.  The port is opened non-blocking with an explicit baud rate (never
auto-detected) and read with ``loop.add_reader`` on its file descriptor: the
callback stamps ``time.monotonic_ns()`` as soon as the descriptor is readable,
reads everything available, and hands ``(data, arrival_ns)`` on.

A read error or a hang-up (USB adapter unplugged, pty master closed) is not
swallowed: the reader stops and :meth:`SerialReader.wait_closed` /
:func:`read_chunks` raise :class:`SerialPortError`, so the daemon's session
supervisor can reopen the port.  Works the same on real ports and on
pseudo-terminals (which, note, do not pace bytes at the baud rate).
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import os
import time
from collections.abc import Callable

import serial

ChunkCallback = Callable[[bytes, int], None]

READ_SIZE = 65536  # more than any device sends between two loop wake-ups


class SerialPortError(OSError):
    """The port failed or hung up; the session should close it and reopen."""


def open_serial(port: str, baud: int, *, exclusive: bool = True) -> serial.Serial:
    """Open ``port`` at ``baud`` 8N1, no flow control, non-blocking reads.

    ``exclusive`` takes a POSIX advisory lock so two daemons cannot share a
    device (pyserial refuses the second open).
    """
    if baud <= 0:
        raise ValueError(f"baud must be positive, got {baud}")
    try:
        return serial.Serial(
            port=port,
            baudrate=baud,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            xonxoff=False,
            rtscts=False,
            dsrdtr=False,
            timeout=0,  # reads never block
            write_timeout=2.0,  # a command write that cannot finish in 2 s is an error
            exclusive=exclusive,
        )
    except serial.SerialException as exc:
        raise SerialPortError(errno.EIO, f"cannot open {port} at {baud} baud: {exc}") from exc


class SerialReader:
    """Reads an open port from the running asyncio loop; one callback per chunk.

    ``on_chunk(data, arrival_ns)`` runs in the loop thread.  Use as::

        reader = SerialReader(ser, on_chunk)
        reader.start()
        ...
        await reader.wait_closed()   # raises SerialPortError on failure/hang-up
    """

    def __init__(self, ser: serial.Serial, on_chunk: ChunkCallback) -> None:
        self._ser = ser
        self._fd: int = ser.fileno()
        self._on_chunk = on_chunk
        self._loop: asyncio.AbstractEventLoop | None = None
        self._done: asyncio.Future[None] | None = None
        self.bytes_read = 0
        self.chunks = 0

    @property
    def port(self) -> str:
        return str(self._ser.port)

    def start(self) -> None:
        if self._loop is not None:
            raise RuntimeError("reader already started")
        self._loop = asyncio.get_running_loop()
        self._done = self._loop.create_future()
        self._loop.add_reader(self._fd, self._on_readable)

    def _on_readable(self) -> None:
        arrival_ns = time.monotonic_ns()  # first thing: the chunk's arrival time
        try:
            data = os.read(self._fd, READ_SIZE)
        except BlockingIOError:
            return  # spurious wake-up
        except OSError as exc:  # EIO when a pty master closes or a USB adapter goes
            self._fail(SerialPortError(exc.errno, f"{self.port}: read failed: {exc.strerror}"))
            return
        if not data:
            self._fail(SerialPortError(errno.EIO, f"{self.port}: hang-up (end of file)"))
            return
        self.bytes_read += len(data)
        self.chunks += 1
        try:
            self._on_chunk(data, arrival_ns)
        except Exception as exc:  # a consumer bug must not leave a dead reader behind
            self._stop_reading()
            if self._done is not None and not self._done.done():
                self._done.set_exception(exc)

    def _stop_reading(self) -> None:
        if self._loop is not None:
            self._loop.remove_reader(self._fd)

    def _fail(self, exc: SerialPortError) -> None:
        self._stop_reading()
        if self._done is not None and not self._done.done():
            self._done.set_exception(exc)

    def write(self, data: bytes) -> int:
        """Send a command; raises SerialPortError if the port cannot take it."""
        return write(self._ser, data)

    async def wait_closed(self) -> None:
        """Wait until :meth:`close` (returns) or a failure (raises SerialPortError)."""
        if self._done is None:
            raise RuntimeError("reader not started")
        await asyncio.shield(self._done)

    def close(self) -> None:
        """Stop reading and close the port (idempotent)."""
        self._stop_reading()
        if self._done is not None and not self._done.done():
            self._done.set_result(None)
        with contextlib.suppress(OSError, serial.SerialException):
            self._ser.close()


def write(ser: serial.Serial, data: bytes) -> int:
    """Send bytes to an open port (commands are short; the write timeout bounds it)."""
    try:
        written = ser.write(data)
        ser.flush()
    except (serial.SerialException, OSError) as exc:
        raise SerialPortError(errno.EIO, f"{ser.port}: write failed: {exc}") from exc
    return int(written or 0)


async def read_chunks(ser: serial.Serial, on_chunk: ChunkCallback) -> None:
    """Read ``ser`` until it fails (raises SerialPortError) or the task is cancelled.

    On cancellation the reader is removed from the loop; the port stays open
    (its owner closes it).
    """
    reader = SerialReader(ser, on_chunk)
    reader.start()
    try:
        await reader.wait_closed()
    finally:
        reader._stop_reading()
