"""A simulated PPS line over a Unix datagram socket.

The simulator (or a test) owns a :class:`PpsSimSender` and calls
``send(sequence, host_ns)`` at each simulated edge; the daemon owns a
:class:`SimPpsSource` bound to the same path and iterates
``PpsEdge(source="sim")`` exactly as it would from a kernel PPS device.

Wire format of one datagram (16 bytes, network order)::

    offset 0  U64  sequence   assert counter of the simulated source
    offset 8  I64  host_ns    CLOCK_MONOTONIC time of the edge, ns

Datagrams of another size are counted in ``SimPpsSource.malformed`` and
skipped.  The source binds (creates) the socket path and removes it on
close; a sender with no listener does not fail, it counts the edge in
``PpsSimSender.undelivered``.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import struct
from types import TracebackType

from drivers.pps.source import ClosingSource
from drivers.records import PpsEdge

DATAGRAM = struct.Struct("!Qq")


class PpsSimSender:
    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self.sent = 0
        self.undelivered = 0

    def send(self, sequence: int, host_ns: int) -> bool:
        """Emit one edge; False (and counted) when no source is listening."""
        try:
            self._sock.sendto(DATAGRAM.pack(sequence, host_ns), self.path)
        except (FileNotFoundError, ConnectionRefusedError, BlockingIOError):
            self.undelivered += 1
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> PpsSimSender:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class SimPpsSource(ClosingSource):
    """Async iterator of edges received on ``path`` (bound at construction)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)  # a stale socket from a crashed run
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._sock.bind(self.path)
        self._closed = False
        self._pending: asyncio.Future[bytes] | None = None
        self.received = 0
        self.malformed = 0

    def __aiter__(self) -> SimPpsSource:
        return self

    async def __anext__(self) -> PpsEdge:
        loop = asyncio.get_running_loop()
        while True:
            if self._closed:
                raise StopAsyncIteration
            self._pending = asyncio.ensure_future(loop.sock_recv(self._sock, 64))
            try:
                data = await self._pending
            except (asyncio.CancelledError, OSError):
                if self._closed:  # close() from another task ends the iteration
                    raise StopAsyncIteration from None
                raise
            finally:
                self._pending = None
            if len(data) != DATAGRAM.size:
                self.malformed += 1
                continue
            sequence, host_ns = DATAGRAM.unpack(data)
            self.received += 1
            return PpsEdge(host_ns=host_ns, sequence=sequence, source="sim")

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._pending is not None:
            self._pending.cancel()
            with contextlib.suppress(asyncio.CancelledError, OSError):
                await self._pending
        self._sock.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
