"""Progress bars of the long commands: on a terminal (stderr) only, quiet otherwise.

A command that can take more than a few seconds shows one; piped or redirected (a
script, CI, a log file) it prints nothing, so its output stays what ``--json`` or the
summary says.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Iterator
from typing import Any

from tqdm import tqdm


def on_terminal() -> bool:
    return sys.stderr.isatty()


def bar(
    description: str,
    total: float | None = None,
    unit: str = "it",
    *,
    quiet: bool = False,
    bar_format: str | None = None,
) -> tqdm[Any]:
    """A bar on stderr, disabled off a terminal or when ``quiet``; ``update(n)`` it."""
    return tqdm(
        total=total,
        desc=description,
        unit=unit,
        file=sys.stderr,
        disable=quiet or not on_terminal(),
        leave=False,
        dynamic_ncols=True,
        bar_format=bar_format,
    )


@contextlib.contextmanager
def ticking(description: str, *, quiet: bool = False) -> Iterator[None]:
    """Elapsed time on a terminal while a block runs whose work has no count to show
    (an import, one simulated drive): redrawn twice a second by a thread."""
    with bar(description, quiet=quiet, bar_format="{desc} ... {elapsed}") as shown:
        if shown.disable:
            yield
            return
        done = threading.Event()

        def tick() -> None:
            while not done.wait(0.5):
                shown.refresh()

        ticker = threading.Thread(target=tick, name="progress", daemon=True)
        ticker.start()
        try:
            yield
        finally:
            done.set()
            ticker.join()


def say(line: str) -> None:
    """Print ``line`` on stdout above any progress bar (not through it)."""
    tqdm.write(line, file=sys.stdout)
    sys.stdout.flush()
