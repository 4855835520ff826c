"""What the process pools of simulate and evaluate share."""

from __future__ import annotations

import signal


def ignore_interrupts() -> None:
    """A pool worker's start: Ctrl-C is the parent's to handle (leaving the pool's block
    terminates the workers); each worker printing its own traceback of the interrupt
    only cluttered the terminal."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
