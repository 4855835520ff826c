"""Device sessions, the PPS session and the task supervisor.

A :class:`DeviceSession` owns one serial device: open it, send the driver's
start-up commands, read it (every chunk to the pipeline with its arrival
time), and when it fails, hangs up or falls silent for ``silence_s``: close,
wait a jittered exponential backoff (:class:`Backoff`, capped whatever the
run time), open again.  It never ends by itself.  A :class:`PpsSession` does
the same for the PPS source.  Both say one line per change of state (open,
lost, missing), count every failure and keep the last error in their stats.

:class:`Supervisor` runs named long-lived tasks; a task that raises is
logged (with its traceback the first time an error is seen, in one line when
it repeats), counted and restarted after a backoff, so no failure disappears
and no device is lost for good.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
import time
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import serial

from daemon.config import DeviceConfig, PpsConfig
from drivers.pps import open_source
from drivers.records import PpsEdge
from drivers.serialport import SerialPortError, SerialReader, open_serial

log = logging.getLogger("memsnav.session")

ChunkSink = Callable[[str, bytes, int], None]  # (device name, data, arrival_ns)
EventSink = Callable[[str, str, str], None]  # (device name, event, detail)
Sleep = Callable[[float], Awaitable[None]]  # asyncio.sleep, or a test's fake clock
MAX_DOUBLINGS = 64  # past this many failures in a row the delay is the ceiling anyway


# How long past its silence and longest backoff a session may go without opening,
# reading, failing or sending: longer is a hung open or write (a wedged USB driver),
# which a restart of the daemon can cure and the session cannot.
STUCK_MARGIN_S = 5.0


class SilenceError(Exception):
    """No bytes for longer than the device's ``silence_s``."""


@dataclass(slots=True)
class Backoff:
    """Jittered exponential backoff: ``min_s * 2**(n-1)`` capped at ``max_s``, times a
    random 0.5..1 (devices do not retry in step), for the n-th failure in a row.

    Capped arithmetic: the exponent stops at :data:`MAX_DOUBLINGS`, so a device that
    stays away for days never overflows a float (it did after 1024 failures, ~64 min).
    """

    min_s: float
    max_s: float
    rng: random.Random = field(default_factory=random.Random)
    failures: int = 0  # in a row, since the last reset()

    def next_delay(self) -> float:
        self.failures += 1
        exponent = min(self.failures - 1, MAX_DOUBLINGS)
        ceiling = min(self.max_s, self.min_s * 2.0**exponent)
        return ceiling * self.rng.uniform(0.5, 1.0)

    def reset(self) -> None:
        self.failures = 0


@dataclass(slots=True)
class SessionStats:
    state: str = "starting"  # starting, open, reconnecting
    opens: int = 0
    failures: int = 0
    silences: int = 0
    chunks: int = 0
    bytes: int = 0
    commands_sent: int = 0
    last_error: str | None = None
    last_open_mono_s: float | None = None
    last_close_mono_s: float | None = None
    reconnect_s: list[float] = field(default_factory=list)  # close -> reopened, last few

    def as_dict(self) -> dict[str, object]:
        return {
            "state": self.state,
            "opens": self.opens,
            "failures": self.failures,
            "silences": self.silences,
            "chunks": self.chunks,
            "bytes": self.bytes,
            "last_error": self.last_error,
            "last_reconnect_s": self.reconnect_s[-1] if self.reconnect_s else None,
        }


class DeviceSession:
    def __init__(
        self,
        name: str,
        device: DeviceConfig,
        on_chunk: ChunkSink,
        on_event: EventSink | None = None,
        rng: random.Random | None = None,
        *,
        sleep: Sleep = asyncio.sleep,
    ) -> None:
        self.name = name
        self.device = device
        self.on_chunk = on_chunk
        self.on_event = on_event or (lambda _n, _e, _d: None)
        self.stats = SessionStats()
        self.backoff = Backoff(
            device.reconnect_min_s, device.reconnect_max_s, rng or random.Random()
        )
        self._sleep = sleep
        self._last_chunk_mono = 0.0
        self._delivered = False  # data since the backoff last started over
        self._progress_mono = time.monotonic()  # last open, chunk, failure or command

    def working(self) -> bool:
        """Reading, or reopening on schedule: all a restart of the daemon would do.

        False only when the session has been stuck (an open, a start-up command or a
        poll hung) for longer than its silence, its longest backoff and a margin.
        """
        dev = self.device
        stuck_after = dev.silence_s + dev.reconnect_max_s + STUCK_MARGIN_S
        return time.monotonic() - self._progress_mono <= stuck_after

    def _chunk(self, data: bytes, arrival_ns: int) -> None:
        self._last_chunk_mono = self._progress_mono = arrival_ns / 1e9
        self._delivered = True
        self.stats.chunks += 1
        self.stats.bytes += len(data)
        self.on_chunk(self.name, data, arrival_ns)

    async def run(self) -> None:
        while True:
            self._progress_mono = time.monotonic()
            try:
                await self._session()
            except (SerialPortError, OSError, serial.SerialException, SilenceError) as exc:
                self._progress_mono = time.monotonic()
                note_failure(self.name, self.stats, exc, self.on_event)
            if self._delivered:  # it worked for a while: start the backoff over
                self._delivered = False
                self.backoff.reset()
            await self._sleep(self.backoff.next_delay())

    async def _session(self) -> None:
        dev = self.device
        ser = await asyncio.to_thread(_open, dev.port, dev.baud)
        reader = SerialReader(ser, self._chunk)
        try:
            now = time.monotonic()
            if self.stats.last_close_mono_s is not None:
                self.stats.reconnect_s = [
                    *self.stats.reconnect_s[-9:],
                    round(now - self.stats.last_close_mono_s, 3),
                ]
            self.stats.opens += 1
            self.stats.last_open_mono_s = self._progress_mono = now
            self.stats.state = "open"
            self._last_chunk_mono = now
            self.on_event(self.name, "device-open", f"{dev.port} at {dev.baud} baud")
            log.info("%s: opened %s at %d baud", self.name, dev.port, dev.baud)
            reader.start()
            for command in dev.startup_commands():
                await asyncio.to_thread(reader.write, command)
                self.stats.commands_sent += 1
                self._progress_mono = time.monotonic()
            poller = None
            if dev.poll_hz > 0:
                poller = asyncio.create_task(self._poll(reader), name=f"poll:{self.name}")
            try:
                await self._watch(reader, poller)
            finally:
                if poller is not None:
                    poller.cancel()
                    with contextlib.suppress(BaseException):
                        await poller
        finally:
            reader.close()

    async def _poll(self, reader: SerialReader) -> None:
        """Polled devices: the poll command on a fixed grid (no drift, no burst catch-up)."""
        period = 1.0 / self.device.poll_hz
        command = self.device.poll.encode("latin-1")
        next_t = time.monotonic()
        while True:
            # off the loop, as the start-up commands: a device that stops reading blocks the
            # write (tcdrain) up to its timeout, which must not stall every other device
            await asyncio.to_thread(reader.write, command)
            self.stats.commands_sent += 1
            next_t += period
            now = time.monotonic()
            if next_t < now:
                next_t = now + period
            await asyncio.sleep(next_t - now)

    async def _watch(self, reader: SerialReader, poller: asyncio.Task[None] | None) -> None:
        """Until the reader or the poller fails (raises) or the device falls silent
        (SilenceError): a failed poll write ends the session like a failed read."""
        silence = self.device.silence_s
        closed = asyncio.ensure_future(reader.wait_closed())
        watched: set[asyncio.Future[None]] = {closed} if poller is None else {closed, poller}
        try:
            while True:
                done, _ = await asyncio.wait(watched, timeout=min(0.25, silence / 4))
                if poller in done:
                    poller.result()  # raises the write's error
                    raise SerialPortError(f"{self.device.port}: poll task ended")
                if done:
                    closed.result()  # raises SerialPortError on failure
                    return
                quiet = time.monotonic() - self._last_chunk_mono
                if quiet > silence:
                    self.stats.silences += 1
                    raise SilenceError(f"{self.device.port}: silent for {quiet:.1f} s")
        finally:
            closed.cancel()
            with contextlib.suppress(BaseException):
                await closed


def note_failure(name: str, stats: SessionStats, exc: BaseException, on_event: EventSink) -> None:
    """Count a failed session; one warning (and event) when it changes the state, the
    repeats of a failing reopen at debug level."""
    stats.failures += 1
    stats.last_error = str(exc) or type(exc).__name__
    if stats.state in ("open", "starting"):
        stats.last_close_mono_s = time.monotonic()
        what = "device-lost" if stats.state == "open" else "device-missing"
        on_event(name, what, stats.last_error)
        log.warning("%s: %s; reopening", name, stats.last_error)
    else:
        log.debug("%s: %s", name, stats.last_error)
    stats.state = "reconnecting"


def _open(port: str, baud: int) -> serial.Serial:
    try:
        return open_serial(port, baud)
    except (ValueError, OverflowError) as exc:  # a speed the driver or termios refuses
        raise SerialPortError(f"cannot open {port} at {baud} baud: {exc}") from exc


class PpsSession:
    """The PPS source (``[pps]``), opened, read and reopened like a device.

    A missing ``/dev/pps0`` (or a DCD tty unplugged) is one warning and a
    ``device-missing`` event, then quiet retries on a capped backoff, counted in
    ``stats``; every edge goes to ``on_edge``.
    """

    def __init__(
        self,
        config: PpsConfig,
        on_edge: Callable[[PpsEdge], None],
        on_event: EventSink | None = None,
        rng: random.Random | None = None,
        *,
        sleep: Sleep = asyncio.sleep,
    ) -> None:
        self.config = config
        self.on_edge = on_edge
        self.on_event = on_event or (lambda _n, _e, _d: None)
        self.stats = SessionStats()
        self.backoff = Backoff(
            config.reconnect_min_s, config.reconnect_max_s, rng or random.Random()
        )
        self._sleep = sleep

    async def run(self) -> None:
        spec = f"{self.config.source}:{self.config.path}"
        while True:
            delivered = False
            try:
                source = open_source(spec)
                try:
                    self.stats.opens += 1
                    self.stats.state = "open"
                    self.stats.last_open_mono_s = time.monotonic()
                    self.on_event("pps", "device-open", spec)
                    log.info("pps: opened %s", spec)
                    async for edge in source:
                        delivered = True
                        self.stats.chunks += 1
                        self.on_edge(edge)
                    raise OSError(f"{spec}: the source ended")
                finally:
                    await source.close()
            except (OSError, serial.SerialException) as exc:
                note_failure("pps", self.stats, exc, self.on_event)
            if delivered:
                self.backoff.reset()
            await self._sleep(self.backoff.next_delay())


@dataclass(slots=True)
class TaskRecord:
    name: str
    factory: Callable[[], Awaitable[None]]
    task: asyncio.Task[None] | None = None
    restarts: int = 0
    last_error: str | None = None
    repeats: int = 0  # restarts in a row for the same error


class Supervisor:
    """Named long-lived tasks; a crash is logged, counted and the task restarted."""

    def __init__(self, on_event: EventSink | None = None, restart_delay_s: float = 1.0) -> None:
        self.tasks: dict[str, TaskRecord] = {}
        self.on_event = on_event or (lambda _n, _e, _d: None)
        self.restart_delay_s = restart_delay_s

    def start(self, name: str, factory: Callable[[], Awaitable[None]]) -> None:
        record = TaskRecord(name, factory)
        self.tasks[name] = record
        record.task = asyncio.create_task(self._keep(record), name=name)

    async def _keep(self, record: TaskRecord) -> None:
        while True:
            try:
                await record.factory()
                log.warning("task %s ended; restarting", record.name)
                record.last_error = "ended"
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                error = f"{type(exc).__name__}: {exc}"
                if error != record.last_error:  # a new error: with its traceback, once
                    record.repeats = 0
                    log.exception("task %s failed; restarting", record.name)
                else:
                    record.repeats += 1
                    log.warning(
                        "task %s failed again (%d in a row): %s; restarting",
                        record.name, record.repeats + 1, error,
                    )  # fmt: skip
                record.last_error = error
            record.restarts += 1
            self.on_event(record.name, "task-restart", record.last_error or "")
            await asyncio.sleep(min(30.0, self.restart_delay_s * record.restarts))

    async def stop(self) -> None:
        tasks = [r.task for r in self.tasks.values() if r.task is not None]
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task

    def as_dict(self) -> Mapping[str, Any]:
        return {
            name: {"restarts": r.restarts, "last_error": r.last_error}
            for name, r in self.tasks.items()
        }
