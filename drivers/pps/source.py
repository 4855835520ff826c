"""The interface every PPS source offers, and the thread bridge for blocking ones.

A PPS source is an async iterator of :class:`~drivers.records.PpsEdge` with
``close()``::

    async with source:               # or: try/finally: await source.close()
        async for edge in source:
            ...

Errors of the underlying device are raised from ``__anext__`` (the daemon's
supervisor decides whether to reopen).  The kernel and DCD sources wait in
blocking ioctls, so they run a worker thread (:class:`ThreadedPpsSource`)
that hands edges to the loop with ``call_soon_threadsafe``.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import AsyncIterator
from types import TracebackType
from typing import Protocol, Self, runtime_checkable

from drivers.records import PpsEdge


@runtime_checkable
class PpsSource(Protocol):
    def __aiter__(self) -> AsyncIterator[PpsEdge]: ...

    async def __anext__(self) -> PpsEdge: ...

    async def close(self) -> None: ...


class ClosingSource:
    """``async with source:`` closes it on the way out."""

    async def close(self) -> None:
        raise NotImplementedError

    async def __aenter__(self) -> Self:
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.close()


class _Closed:
    """Marker put on the queue when the source ends."""


class ThreadedPpsSource(ClosingSource):
    """Base for sources whose wait blocks: subclass and implement :meth:`wait_edge`.

    ``wait_edge()`` runs in a worker thread; it returns the next edge, or
    ``None`` after a bounded wait with no edge (so the thread can notice
    ``close()``), or raises ``OSError`` when the device fails.
    """

    def __init__(self) -> None:
        self._queue: asyncio.Queue[PpsEdge | BaseException | _Closed] | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._finished = False
        self._join_timeout_s = 5.0  # how long close() waits for the worker to end

    def wait_edge(self) -> PpsEdge | None:
        raise NotImplementedError

    def release(self) -> None:
        """Free the device (called once, from close())."""

    def _start(self) -> asyncio.Queue[PpsEdge | BaseException | _Closed]:
        if self._queue is None:
            loop = asyncio.get_running_loop()
            queue: asyncio.Queue[PpsEdge | BaseException | _Closed] = asyncio.Queue()
            self._queue = queue

            def run() -> None:
                while not self._stop.is_set():
                    try:
                        edge = self.wait_edge()
                    except BaseException as exc:  # handed to the consumer, not lost
                        if not self._stop.is_set():
                            loop.call_soon_threadsafe(queue.put_nowait, exc)
                        return
                    if edge is not None and not self._stop.is_set():
                        loop.call_soon_threadsafe(queue.put_nowait, edge)

            self._thread = threading.Thread(target=run, name=type(self).__name__, daemon=True)
            self._thread.start()
        return self._queue

    def __aiter__(self) -> ThreadedPpsSource:
        return self

    async def __anext__(self) -> PpsEdge:
        if self._finished:
            raise StopAsyncIteration
        item = await self._start().get()
        if isinstance(item, _Closed):
            self._finished = True
            raise StopAsyncIteration
        if isinstance(item, BaseException):
            self._finished = True
            raise item
        return item

    async def close(self) -> None:
        if self._stop.is_set():
            return
        self._stop.set()
        self.release()
        if self._queue is not None:
            self._queue.put_nowait(_Closed())
        # the worker wakes within its bounded wait; do not block the loop on it
        thread = self._thread
        if thread is not None and self._join_timeout_s > 0:
            await asyncio.to_thread(thread.join, self._join_timeout_s)
