"""What the process pools of simulate and evaluate share."""

from __future__ import annotations

import multiprocessing
import multiprocessing.context
import signal


def ignore_interrupts() -> None:
    """A pool worker's start: Ctrl-C is the parent's to handle (leaving the pool's block
    terminates the workers); each worker printing its own traceback of the interrupt
    only cluttered the terminal."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def pool_context() -> multiprocessing.context.BaseContext:
    """fork: workers start at once and inherit the imported modules; spawn elsewhere."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")
