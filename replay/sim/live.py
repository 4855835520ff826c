"""A simulated vehicle on pseudo-terminals: device bytes at the devices' real pace, plus PPS.

:class:`LiveSimulator` plays :class:`~replay.sim.devices.DeviceStreams` on one
pty per device.  The reader (the daemon, with the real pyserial path) opens
``sim.ports[name]``: a symlink to the pty's slave side that stays the same
when a port is closed and reopened (a new pty behind the same name, as udev's
stable names do for a re-plugged USB adapter).  While a port is closed, and
after the simulator closes, the name does not exist (a reader reopening by
name gets "no such file", never a recycled /dev/pts/N of another pty).
PPS edges go to a :class:`drivers.pps.sim.PpsSimSender` on a Unix datagram
socket (the daemon binds it with ``SimPpsSource(path)``).

Ptys do not pace by baud rate: every chunk is written at its own arrival time
(the device's baud rate, output latency and the serial read latency are in
the chunk times, see :mod:`replay.sim.devices`).  Simulated host time maps to
the real ``time.monotonic_ns()`` as ``real = t0 + (sim_host - first) / speed``,
so at ``speed = 1`` the reader sees the simulated host clock drift (PPS edges
1.00005 s apart on the real clock for 50 ppm) and at ``speed = 10`` (soak) the
whole drive, PPS included, runs ten times faster.

API (one background thread; everything is safe to call from another thread)::

    streams = device_streams(simulate_drive(paper_drive(seed), seed=seed))
    with LiveSimulator(streams, pps_path=tmp / "pps.sock", speed=1.0) as sim:
        sim.ports            # {"imu": ".../imu", "gps": ".../gps", "compass": ".../compass"}
        ...                  # start the reader on sim.ports
        sim.start()          # playing begins after start_delay_s
        sim.close_port("imu", reopen_after_s=1.0)   # fault hooks, any time while playing
        sim.garbage("gps", 200)
        sim.wrong_baud("compass", 100, rx_baud=4800)
        sim.pause_pps(); sim.resume_pps()
        sim.gps_outage(10.0)
        sim.wait(timeout=...)  # True once everything was played
        sim.sent             # {"imu": samples whose last byte was written, ...}
    # leaving the block stops the thread and closes the ptys

``sent`` counts a sample when its message's last byte was written to the pty
(samples whose bytes were due while a port was closed, or still waiting in a
closed or overrun port's buffer, are counted in ``lost`` instead);
``pps_sent`` counts edges delivered.  ``real_ns(sim_host_ns)`` and
``sim_host_ns(real_ns)`` convert between the two time scales;
``utc_ns(real_ns)`` is the simulated GPS time at a real monotonic instant
(to compare a reader's poses with ``streams.drive.truth``).
"""

from __future__ import annotations

import collections
import contextlib
import errno
import heapq
import os
import tempfile
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

import numpy as np

from drivers import registry
from drivers.pps.sim import PpsSimSender
from drivers.records import FixMode, GpsFix
from replay.sim.clock import NS
from replay.sim.devices import DeviceStreams, misread_at_baud

_MAX_PENDING = 1 << 16  # bytes a port may hold while its reader is slow, then overrun


@dataclass(order=True, slots=True)
class _Event:
    sim_ns: int  # simulated host time
    order: int
    port: str = field(compare=False)  # "" for a PPS edge
    data: bytes = field(compare=False, default=b"")
    samples: int = field(compare=False, default=0)
    sequence: int = field(compare=False, default=0)
    gps_fix: int = field(compare=False, default=-1)  # index into drive.gps of the message


class _Pty:
    """One pty pair behind a stable symlink name."""

    def __init__(self, link: Path) -> None:
        self.link = link
        self.master = -1
        self.slave = -1
        self.open()

    def open(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no CR/LF translation: bytes are bytes
        os.set_blocking(self.master, False)
        tmp = self.link.with_name(self.link.name + ".new")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        tmp.symlink_to(os.ttyname(self.slave))
        tmp.replace(self.link)  # atomic: a reader never sees the name missing

    def close(self) -> None:
        # the name goes first, as /dev/ttyUSB0 does on an unplug: a reader reopening by
        # name must not find a recycled /dev/pts/N that another pty now owns
        with contextlib.suppress(FileNotFoundError):
            self.link.unlink()
        for fd in (self.master, self.slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self.slave = -1

    @property
    def is_open(self) -> bool:
        return self.master >= 0


class LiveSimulator:
    def __init__(
        self,
        streams: DeviceStreams,
        *,
        pps_path: str | os.PathLike[str] | None = None,
        speed: float = 1.0,
        start_delay_s: float = 0.2,
        port_dir: str | os.PathLike[str] | None = None,
        seed: int = 0,
    ) -> None:
        if speed <= 0:
            raise ValueError("speed must be > 0")
        self.streams = streams
        self.speed = speed
        self.start_delay_s = start_delay_s
        self._own_dir = (
            tempfile.TemporaryDirectory(prefix="memsnav-sim-") if port_dir is None else None
        )
        self.port_dir = Path(self._own_dir.name if self._own_dir else os.fspath(port_dir))  # type: ignore[arg-type]
        self._ptys = {name: _Pty(self.port_dir / name) for name in streams.streams}
        self.ports = {name: str(p.link) for name, p in self._ptys.items()}
        self._pps = PpsSimSender(pps_path) if pps_path is not None else None
        self._rng = np.random.default_rng([seed, 55])
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._events = self._build_events()
        self._first_sim_ns = self._events[0].sim_ns if self._events else 0
        self._t0_real_ns = 0
        self._pending: dict[str, bytearray] = {name: bytearray() for name in streams.streams}
        # stream positions: pending[0] is byte _head of everything queued; _awaiting holds
        # (end position, samples) of messages not yet completely written
        self._queued = dict.fromkeys(streams.streams, 0)
        self._head = dict.fromkeys(streams.streams, 0)
        self._awaiting: dict[str, collections.deque[tuple[int, int]]] = {
            name: collections.deque() for name in streams.streams
        }
        self._injected: dict[str, list[bytes]] = {name: [] for name in streams.streams}
        self._reopen_at: dict[str, int] = {}
        self._pps_paused = False
        self._outage_until_sim_ns = -1
        self.sent = dict.fromkeys(streams.streams, 0)
        self.lost = dict.fromkeys(streams.streams, 0)  # samples written into a closed port
        self.bytes_written = dict.fromkeys(streams.streams, 0)
        self.overrun_bytes = dict.fromkeys(streams.streams, 0)
        self.reopened = dict.fromkeys(streams.streams, 0)
        self.pps_sent = 0
        self.pps_skipped = 0
        self.late_ns_max = 0  # worst lateness of a write against its schedule
        self.error: BaseException | None = None

    # --- time scales --------------------------------------------------------------------

    def real_ns(self, sim_host_ns: int) -> int:
        return self._t0_real_ns + round((sim_host_ns - self._first_sim_ns) / self.speed)

    def sim_host_ns(self, real_ns: int) -> int:
        return self._first_sim_ns + round((real_ns - self._t0_real_ns) * self.speed)

    def utc_ns(self, real_ns: int) -> int:
        return self.streams.clock.utc_ns(self.sim_host_ns(real_ns))

    @property
    def started_real_ns(self) -> int:
        return self._t0_real_ns

    # --- control ------------------------------------------------------------------------

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError("already started")
        self._t0_real_ns = time.monotonic_ns() + round(self.start_delay_s * NS)
        self._thread = threading.Thread(target=self._run, name="memsnav-sim-live", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def wait(self, timeout: float | None = None) -> bool:
        """True once every event was played (or the thread failed: see ``error``)."""
        return self._done.wait(timeout)

    @property
    def done(self) -> bool:
        return self._done.is_set()

    @property
    def duration_s(self) -> float:
        """Real seconds the whole drive takes to play."""
        if not self._events:
            return 0.0
        return (self._events[-1].sim_ns - self._first_sim_ns) / self.speed / NS

    def close(self) -> None:
        self.stop()
        for p in self._ptys.values():
            p.close()
        if self._pps is not None:
            self._pps.close()
        if self._own_dir is not None:
            self._own_dir.cleanup()

    def __enter__(self) -> LiveSimulator:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # --- fault hooks --------------------------------------------------------------------

    def close_port(self, name: str, reopen_after_s: float | None = 1.0) -> None:
        """Unplug: close the pty (the reader sees a hang-up); a new one behind the same
        name after ``reopen_after_s`` real seconds (None: stays closed)."""
        with self._lock:
            self._ptys[name].close()
            self._drop(name, len(self._pending[name]))  # bytes in flight die with the port
            if reopen_after_s is not None:
                self._reopen_at[name] = time.monotonic_ns() + round(reopen_after_s * NS)

    def reopen_port(self, name: str) -> None:
        with self._lock:
            self._reopen(name)

    def garbage(self, name: str, nbytes: int) -> None:
        """Random bytes between two messages of the port (not inside one)."""
        data = self._rng.integers(0, 256, nbytes, dtype=np.uint8).tobytes()
        with self._lock:
            self._injected[name].append(data)

    def wrong_baud(self, name: str, nbytes: int, rx_baud: int) -> None:
        """What the port's own bytes look like to a reader set to ``rx_baud`` (a burst)."""
        stream = self.streams.streams[name]
        sample = stream.data[: max(nbytes, 1) * 4] or b"\x55" * nbytes
        data = misread_at_baud(sample, stream.spec.baud, rx_baud)[:nbytes]
        with self._lock:
            self._injected[name].append(data or b"\x00")

    def pause_pps(self) -> None:
        with self._lock:
            self._pps_paused = True

    def resume_pps(self) -> None:
        with self._lock:
            self._pps_paused = False

    def gps_outage(self, duration_s: float) -> None:
        """From now on for ``duration_s`` of drive time, the receiver reports no fix."""
        with self._lock:
            now_sim = self.sim_host_ns(time.monotonic_ns())
            self._outage_until_sim_ns = now_sim + round(duration_s * NS)

    # --- the player ---------------------------------------------------------------------

    def _build_events(self) -> list[_Event]:
        events: list[_Event] = []
        order = 0
        for name, stream in self.streams.streams.items():
            message = 0
            for chunk, samples in zip(stream.chunks, stream.chunk_samples, strict=True):
                gps_fix = message if stream.spec.protocol in ("nmea", "sirf") else -1
                events.append(
                    _Event(chunk.arrival_ns, order, name, chunk.data, samples, 0, gps_fix)
                )
                order += 1
                if samples:
                    message += 1
        for edge in self.streams.drive.pps:
            events.append(_Event(edge.host_ns, order, "", sequence=edge.sequence))
            order += 1
        heapq.heapify(events)
        return [heapq.heappop(events) for _ in range(len(events))]

    def _run(self) -> None:
        try:
            self._play()
        except BaseException as exc:  # surfaced through .error; the thread must not die silently
            self.error = exc
        finally:
            self._done.set()

    def _play(self) -> None:
        pps_sequence = 0
        outage_bytes: dict[int, bytes] = {}
        # (message, in the outage) per port, decided at each message's first chunk: a
        # receiver's cycle is all fix or all no-fix.  Switched mid-message, the half of a
        # normal cycle and the whole no-fix one with the same time read as two cycles
        # (one fix too many: a hole in the soak's numbering) or none (one too few).
        outage_of: dict[str, tuple[int, bool]] = {}
        for event in self._events:
            due = self.real_ns(event.sim_ns)
            while True:
                if self._stop.is_set():
                    return
                now = time.monotonic_ns()
                self._service(now)
                if now >= due:
                    break
                time.sleep(min((due - now) / NS, 0.05))
            self.late_ns_max = max(self.late_ns_max, time.monotonic_ns() - due)
            with self._lock:
                if not event.port:
                    if self._pps_paused or self._pps is None:
                        self.pps_skipped += 1
                        continue
                    pps_sequence += 1  # the kernel's assert counter: edges actually seen
                    if self._pps.send(pps_sequence, time.monotonic_ns()):
                        self.pps_sent += 1
                    continue
                data = event.data
                if event.gps_fix >= 0:
                    decided = outage_of.get(event.port)
                    if decided is None or decided[0] != event.gps_fix:
                        in_outage = event.sim_ns <= self._outage_until_sim_ns
                        decided = outage_of[event.port] = (event.gps_fix, in_outage)
                    if decided[1]:
                        data = self._no_fix_piece(event, outage_bytes)
                self._write(event.port, data, event.samples)

    def _no_fix_piece(self, event: _Event, cache: dict[int, bytes]) -> bytes:
        """The same chunk position in the message re-encoded as a no-fix cycle."""
        stream = self.streams.streams[event.port]
        if event.gps_fix not in cache:
            fix = self.streams.drive.gps[min(event.gps_fix, len(self.streams.drive.gps) - 1)]
            lost = GpsFix(
                stamp=fix.stamp,
                source=fix.source,
                time_utc_ns=fix.time_utc_ns,
                fix_mode=FixMode.NO_FIX,
                num_sats=0,
                gps_week=fix.gps_week,
                gps_tow_s=fix.gps_tow_s,
            )
            cache[event.gps_fix] = registry.encode(stream.spec.protocol, lost, stream.spec.options)
        # write the whole no-fix cycle with the message's last chunk, nothing before
        return cache[event.gps_fix] if event.samples else b""

    def _service(self, now: int) -> None:
        with self._lock:
            for name, at in list(self._reopen_at.items()):
                if now >= at:
                    self._reopen(name)
            for name in self._pending:
                if self._pending[name]:
                    self._flush(name)

    def _reopen(self, name: str) -> None:
        self._reopen_at.pop(name, None)
        pty = self._ptys[name]
        if not pty.is_open:
            pty.open()
            self.reopened[name] += 1

    def _write(self, name: str, data: bytes, samples: int) -> None:
        pty = self._ptys[name]
        if not pty.is_open:
            self.lost[name] += samples
            return
        injected = self._injected[name]
        pending = self._pending[name]
        pending += data
        self._queued[name] += len(data)
        if samples:  # a message ends here: injected bytes go between messages
            self._awaiting[name].append((self._queued[name], samples))
            for burst in injected:
                pending += burst
                self._queued[name] += len(burst)
            injected.clear()
        if len(pending) > _MAX_PENDING:  # the reader is not reading: the UART overruns
            self.overrun_bytes[name] += len(pending) - _MAX_PENDING
            self._drop(name, len(pending) - _MAX_PENDING)
        self._flush(name)

    def _drop(self, name: str, nbytes: int) -> None:
        """The oldest ``nbytes`` pending bytes never reach the reader."""
        del self._pending[name][:nbytes]
        self._head[name] += nbytes
        awaiting = self._awaiting[name]
        while awaiting and awaiting[0][0] <= self._head[name]:
            self.lost[name] += awaiting.popleft()[1]

    def _flush(self, name: str) -> None:
        pty = self._ptys[name]
        pending = self._pending[name]
        while pending and pty.is_open:
            try:
                n = os.write(pty.master, pending)
            except BlockingIOError:
                return
            except OSError as exc:
                if exc.errno in (errno.EIO, errno.EBADF):
                    return
                raise
            self.bytes_written[name] += n
            del pending[:n]
            self._head[name] += n
            awaiting = self._awaiting[name]
            while awaiting and awaiting[0][0] <= self._head[name]:
                self.sent[name] += awaiting.popleft()[1]
