"""Device sessions on real pseudo-terminals: reconnect backoff, polled devices."""

from __future__ import annotations

import asyncio
import os
import random
import time

from daemon.config import DeviceConfig
from daemon.session import DeviceSession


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
