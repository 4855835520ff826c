"""Simulated PPS over a real Unix datagram socket, the tracker, and the DCD helpers."""

from __future__ import annotations

import asyncio
import os
import socket
import termios
from pathlib import Path

import pytest

from drivers.pps import DcdPpsSource, SimPpsSource, open_source
from drivers.pps.dcd import dcd_is_asserted, is_assert_wakeup, next_sequence
from drivers.pps.sim import PpsSimSender
from drivers.pps.source import PpsSource
from drivers.pps.tracker import EdgeStatus, PpsTracker
from drivers.records import PpsEdge

SEC = 1_000_000_000


def test_sim_edges_over_a_unix_socket(tmp_path: Path) -> None:
    path = tmp_path / "pps.sock"

    async def main() -> list[PpsEdge]:
        got: list[PpsEdge] = []
        async with SimPpsSource(path) as source:
            assert isinstance(source, PpsSource)
            with PpsSimSender(path) as sender:
                for seq in range(1, 6):
                    assert sender.send(seq, seq * SEC + 17)
                async for edge in source:
                    got.append(edge)
                    if len(got) == 5:
                        break
        assert not path.exists()  # closing the source removes its socket
        return got

    edges = asyncio.run(main())
    assert [e.sequence for e in edges] == [1, 2, 3, 4, 5]
    assert [e.host_ns for e in edges] == [s * SEC + 17 for s in range(1, 6)]
    assert all(e.source == "sim" for e in edges)


def test_sender_without_listener_counts_instead_of_failing(tmp_path: Path) -> None:
    sender = PpsSimSender(tmp_path / "nobody.sock")
    assert not sender.send(1, 0)
    assert sender.undelivered == 1
    sender.close()


def test_malformed_datagrams_are_skipped(tmp_path: Path) -> None:
    path = tmp_path / "pps.sock"

    async def main() -> PpsEdge:
        source = open_source(f"sim:{path}")
        raw = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        raw.sendto(b"short", os.fspath(path))
        raw.close()
        PpsSimSender(path).send(9, 42)
        edge = await anext(source)
        assert isinstance(source, SimPpsSource) and source.malformed == 1
        await source.close()
        return edge

    assert asyncio.run(main()) == PpsEdge(host_ns=42, sequence=9, source="sim")


def test_close_from_another_task_ends_iteration(tmp_path: Path) -> None:
    async def main() -> list[PpsEdge]:
        source = SimPpsSource(tmp_path / "pps.sock")
        got: list[PpsEdge] = []

        async def consume() -> None:
            async for edge in source:
                got.append(edge)

        task = asyncio.create_task(consume())
        await asyncio.sleep(0.02)
        await source.close()
        await asyncio.wait_for(task, 2)  # ends, no exception
        return got

    assert asyncio.run(main()) == []


def test_open_source_rejects_unknown_kinds() -> None:
    with pytest.raises(ValueError, match="unknown kind"):
        open_source("gpio:/dev/x")
    with pytest.raises(ValueError, match="KIND:PATH"):
        open_source("/dev/pps0")


def edge(seq: int, t_ns: int) -> PpsEdge:
    return PpsEdge(host_ns=t_ns, sequence=seq, source="sim")


def test_tracker_detects_missed_and_duplicate_edges() -> None:
    tracker = PpsTracker()
    statuses = [
        tracker.observe(e).status
        for e in [
            edge(1, 10 * SEC),
            edge(2, 11 * SEC + 3_000),
            edge(2, 11 * SEC + 3_000),  # re-fetched, nothing new
            edge(5, 14 * SEC),  # 3, 4 lost (sequence)
            edge(6, 17 * SEC),  # sequence +1 but 3 s: 2 lost (timing)
            edge(7, 17 * SEC + 20_000_000),  # 20 ms later: a bounce
            edge(8, 18 * SEC + 500_000_000),  # 1.5 s: off the 1 s grid
            edge(3, 19 * SEC + 500_000_000),  # counter restarted
            edge(4, 20 * SEC + 500_000_000),
        ]
    ]
    assert statuses == [
        EdgeStatus.FIRST,
        EdgeStatus.OK,
        EdgeStatus.DUPLICATE,
        EdgeStatus.MISSED,
        EdgeStatus.MISSED,
        EdgeStatus.DUPLICATE,
        EdgeStatus.BAD_INTERVAL,
        EdgeStatus.RESTART,
        EdgeStatus.OK,
    ]
    assert tracker.missed_total == 4
    assert tracker.counts["duplicate"] == 2


def test_tracker_handles_kernel_sequence_wrap() -> None:
    tracker = PpsTracker()
    tracker.observe(edge(2**32 - 1, 0))
    check = tracker.observe(edge(0, SEC))
    assert check.status is EdgeStatus.OK


def test_dcd_sequence_from_interrupt_counter() -> None:
    assert next_sequence(0, None, 7) == 1  # first assert
    assert next_sequence(1, 7, 9) == 2  # assert + clear in between
    assert next_sequence(2, 9, 15) == 5  # slept through two whole pulses
    assert next_sequence(5, None, None) == 6  # no counters: count what we see
    assert dcd_is_asserted(termios.TIOCM_CD, "high")
    assert not dcd_is_asserted(termios.TIOCM_CD, "low")
    assert dcd_is_asserted(0, "low")


def test_dcd_on_a_pty_surfaces_the_error() -> None:
    # ptys have no modem lines: the real ioctl fails, and the error reaches the consumer
    master, slave = os.openpty()

    async def main() -> None:
        source = DcdPpsSource(slave)
        with pytest.raises(OSError):
            await asyncio.wait_for(anext(source), 5)
        await source.close()

    try:
        asyncio.run(main())
    finally:
        os.close(master)
        os.close(slave)


def test_missed_and_duplicate_edges_over_the_socket(tmp_path: Path) -> None:
    path = tmp_path / "pps.sock"

    async def main() -> list[EdgeStatus]:
        tracker = PpsTracker()
        statuses: list[EdgeStatus] = []
        async with SimPpsSource(path) as source:
            with PpsSimSender(path) as sender:
                for seq in (1, 2, 2, 4, 5):  # a repeat, then edge 3 never sent
                    sender.send(seq, seq * SEC)
                async for edge in source:
                    statuses.append(tracker.observe(edge).status)
                    if len(statuses) == 5:
                        break
        assert tracker.missed_total == 1
        return statuses

    assert asyncio.run(main()) == [
        EdgeStatus.FIRST,
        EdgeStatus.OK,
        EdgeStatus.DUPLICATE,
        EdgeStatus.MISSED,
        EdgeStatus.OK,
    ]


def test_a_pulse_shorter_than_the_wake_up_is_still_an_assert() -> None:
    # the line is clear again when the thread wakes: the counter shows both edges went
    # by (a few-microsecond pulse); without the counter it was dropped, every second
    assert is_assert_wakeup(asserted=True, transitions=1)
    assert not is_assert_wakeup(asserted=False, transitions=1)  # the clear edge
    assert is_assert_wakeup(asserted=False, transitions=2)  # a whole, short pulse
    assert not is_assert_wakeup(asserted=False, transitions=None)  # no counter: the level
