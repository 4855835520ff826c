"""Device and PPS sessions on real pseudo-terminals and sockets: reconnect backoff (capped,
with a fake clock for a simulated day), polled devices, one line per state change."""

from __future__ import annotations

import asyncio
import logging
import os
import random
import time
from pathlib import Path

import pytest

from daemon.config import DeviceConfig, PpsConfig
from daemon.session import Backoff, DeviceSession, PpsSession, Supervisor
from drivers.pps.sim import PpsSimSender
from drivers.records import PpsEdge


def test_backoff_grows_while_a_device_that_worked_stays_away() -> None:
    # A device delivers, then its port vanishes for 2 s: the reopen attempts back off
    # exponentially (0.05, 0.1, 0.2, 0.4, 0.8 s ... with jitter), they do not hammer
    # the port at the shortest delay because the device once worked.
    master, slave = os.openpty()
    port = os.ttyname(slave)
    device = DeviceConfig(
        protocol="hmr3300", port=port, baud=19200, reconnect_min_s=0.05, reconnect_max_s=0.8
    )
    chunks: list[bytes] = []
    session = DeviceSession(
        "compass", device, lambda _n, d, _t: chunks.append(d), rng=random.Random(1)
    )

    async def main() -> None:
        task = asyncio.create_task(session.run())
        for _ in range(200):
            await asyncio.sleep(0.02)
            if session.stats.state == "open":
                os.write(master, b"$HMR,123.4,5.6,7.8*00\r\n")
            if chunks:
                break
        os.close(master)  # unplugged: the pty's slave path goes away
        os.close(slave)
        await asyncio.sleep(2.0)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)

    asyncio.run(main())
    assert chunks
    # exponential: about 6-9 attempts in 2 s; at the shortest delay it was 40 or more
    assert 3 <= session.stats.failures <= 15, session.stats


def test_a_polled_device_that_stops_taking_polls_fails_its_session_not_the_loop() -> None:
    # The device's input is never read: the poll writes fill the pty and then block
    # up to the write timeout. That must happen off the event loop, and the failed
    # write must end the session (counted, reopened), not stop polling silently.
    master, slave = os.openpty()
    port = os.ttyname(slave)
    device = DeviceConfig(
        protocol="rga300ca", port=port, baud=38400, poll="G" * 100, poll_hz=200.0,
        silence_s=30.0, reconnect_min_s=0.1, reconnect_max_s=0.2,
    )  # fmt: skip
    events: list[tuple[str, str]] = []
    session = DeviceSession(
        "imu", device, lambda _n, _d, _t: None, lambda _n, e, d: events.append((e, d))
    )
    lags: list[float] = []

    async def ticker() -> None:
        while True:
            before = time.monotonic()
            await asyncio.sleep(0.02)
            lags.append(time.monotonic() - before - 0.02)

    async def main() -> None:
        tick = asyncio.create_task(ticker())
        task = asyncio.create_task(session.run())
        for _ in range(300):
            await asyncio.sleep(0.02)
            os.write(master, b"\x00")  # the device talks, so it is not silent
            if session.stats.failures:
                break
        task.cancel()
        tick.cancel()
        await asyncio.gather(task, tick, return_exceptions=True)

    try:
        asyncio.run(main())
    finally:
        os.close(master)
        os.close(slave)
    assert session.stats.failures >= 1, session.stats
    assert "write" in (session.stats.last_error or "")
    assert any(e == "device-lost" for e, _ in events)
    assert max(lags) < 0.5  # the blocked write never held the loop


class FakeClock:
    """asyncio.sleep for a session: the delay is added to a simulated clock and the
    loop only yields, so a day of backoff runs in a second."""

    def __init__(self) -> None:
        self.now_s = 0.0
        self.delays: list[float] = []

    async def sleep(self, delay_s: float) -> None:
        self.delays.append(delay_s)
        self.now_s += delay_s
        await asyncio.sleep(0)


def _run_for(session_run: object, clock: FakeClock, simulated_s: float) -> None:
    assert callable(session_run)

    async def main() -> None:
        task = asyncio.create_task(session_run())
        while clock.now_s < simulated_s:
            await asyncio.sleep(0.001)
            assert not task.done(), task  # it never ends (or raises) by itself
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)

    asyncio.run(main())


def test_an_absent_device_backs_off_for_a_simulated_day_without_an_exception(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # The backoff was min_s * 2**(n-1): a float overflow at the 1025th failure, about
    # 64 minutes after an unplug with the defaults (OverflowError, then task restarts).
    device = DeviceConfig(protocol="hmr3300", port=str(tmp_path / "unplugged"), baud=19200)
    clock = FakeClock()
    events: list[str] = []
    session = DeviceSession(
        "compass", device, lambda _n, _d, _t: None, lambda _n, e, _d: events.append(e),
        rng=random.Random(3), sleep=clock.sleep,
    )  # fmt: skip
    with caplog.at_level(logging.DEBUG, logger="memsnav"):
        _run_for(session.run, clock, 24 * 3600.0)
    assert session.stats.failures == len(clock.delays) > 1025  # every attempt counted
    assert max(clock.delays) <= device.reconnect_max_s  # capped, whatever the count
    assert min(clock.delays[-100:]) >= device.reconnect_max_s / 2  # at the ceiling, jittered
    assert events == ["device-missing"]  # one event for the whole day
    warnings = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1 and "unplugged" in warnings[0].getMessage()
    assert session.stats.state == "reconnecting"


def test_backoff_arithmetic_is_capped_for_any_number_of_failures() -> None:
    backoff = Backoff(0.2, 5.0, random.Random(1))
    delays = [backoff.next_delay() for _ in range(5000)]
    assert delays[0] <= 0.2 and all(0.1 <= d <= 5.0 for d in delays)
    backoff.failures = 10**12  # a century of failures in a row
    assert 2.5 <= backoff.next_delay() <= 5.0
    backoff.reset()
    assert backoff.next_delay() <= 0.2


def test_a_missing_pps_device_is_one_warning_then_counted_retries(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # It was a full traceback from the supervisor on every retry (FileNotFoundError from
    # the kernel PPS open), restarting linearly up to every 30 s.
    config = PpsConfig(source="kernel", path=str(tmp_path / "pps0"))
    clock = FakeClock()
    events: list[tuple[str, str]] = []
    session = PpsSession(
        config, lambda _e: None, lambda n, e, _d: events.append((n, e)),
        rng=random.Random(2), sleep=clock.sleep,
    )  # fmt: skip
    with caplog.at_level(logging.DEBUG, logger="memsnav"):
        _run_for(session.run, clock, 24 * 3600.0)
    assert session.stats.failures == len(clock.delays) > 2000
    assert max(clock.delays) <= config.reconnect_max_s
    assert events == [("pps", "device-missing")]
    assert "pps0" in (session.stats.last_error or "")
    loud = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(loud) == 1 and loud[0].exc_info is None  # one line, no traceback


def test_a_pps_source_that_comes_back_is_reopened_and_its_edges_delivered(
    tmp_path: Path,
) -> None:
    # The simulated PPS source binds its socket in a directory that appears late.
    directory = tmp_path / "run"
    config = PpsConfig(
        source="sim", path=str(directory / "pps.sock"), reconnect_min_s=0.02, reconnect_max_s=0.1
    )
    edges: list[PpsEdge] = []
    events: list[str] = []
    session = PpsSession(config, edges.append, lambda _n, e, _d: events.append(e))

    async def main() -> None:
        task = asyncio.create_task(session.run())
        await asyncio.sleep(0.3)
        assert session.stats.state == "reconnecting" and session.stats.failures >= 2
        directory.mkdir()
        with PpsSimSender(config.path) as sender:
            for i in range(200):
                await asyncio.sleep(0.01)
                sender.send(i + 1, time.monotonic_ns())
                if edges:
                    break
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)

    asyncio.run(main())
    assert edges and session.stats.state == "open" and session.stats.opens == 1
    assert events == ["device-missing", "device-open"]


def test_a_task_failing_the_same_way_again_is_one_line_not_a_traceback(
    caplog: pytest.LogCaptureFixture,
) -> None:
    async def main() -> Supervisor:
        supervisor = Supervisor(restart_delay_s=0.001)

        async def broken() -> None:
            raise RuntimeError("the same fault")

        supervisor.start("broken", broken)
        while supervisor.tasks["broken"].restarts < 4:
            await asyncio.sleep(0.005)
        await supervisor.stop()
        return supervisor

    with caplog.at_level(logging.WARNING, logger="memsnav"):
        supervisor = asyncio.run(main())
    failures = [r for r in caplog.records if "broken" in r.getMessage()]
    assert len(failures) >= 4 and supervisor.tasks["broken"].restarts >= 4
    assert failures[0].exc_info is not None  # the first: with its traceback
    assert all(r.exc_info is None for r in failures[1:])  # the repeats: one line each
    assert "failed again (2 in a row)" in failures[1].getMessage()
