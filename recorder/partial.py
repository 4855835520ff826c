"""Files that appear only when complete, for the tools that write whole files.

A tool writing ``drive.mcap`` (simulate, import, replay, recover) writes
``drive.mcap.partial`` and renames it when it is finished (as do ``memsnav model`` and
``calibrate`` with the sensor-model files the daemon loads): a run that fails or
is interrupted leaves whatever ``drive.mcap`` held before, never half a file under
that name (the daemon's own recordings are different: their files are written as
they go, and recovered after a power loss).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO


@dataclass(slots=True)
class PartialFile:
    file: IO[bytes]
    keep: bool = True  # False: the finished file is thrown away, the path left as it was


@contextlib.contextmanager
def written_when_finished(path: Path) -> Iterator[PartialFile]:
    """A file that appears at ``path`` only when complete: written as ``path.partial``,
    renamed when the block ends (unless it set ``keep = False``), removed when the block
    raises.  A failed or interrupted tool run so leaves whatever ``path`` held."""
    partial = path.with_name(path.name + ".partial")
    out = PartialFile(open(partial, "wb"))  # noqa: SIM115 (closed below, before the rename)
    try:
        yield out
        out.file.close()
        if out.keep:
            os.replace(partial, path)
    finally:
        # closing flushes the buffer, which fails on a full disk: the partial file goes
        # all the same
        with contextlib.suppress(OSError):
            out.file.close()
        partial.unlink(missing_ok=True)


def write_text_when_finished(path: Path, text: str) -> None:
    """``path.write_text(text)`` that leaves the old file whole until the new one is: a
    sensor-model file the daemon loads at start must never be found cut short."""
    with written_when_finished(path) as out:
        out.file.write(text.encode("utf-8"))
        out.file.flush()
        os.fsync(out.file.fileno())


def refuse_writing_over_an_input(output: str | Path, inputs: Iterable[str | Path]) -> None:
    """ValueError when ``output`` is one of the ``inputs`` (the same file, by any path):
    the command would destroy what it reads, or has just read.  Every command that reads
    files and writes one calls this before it starts."""
    out = Path(output)
    if not out.exists():
        return
    for given in inputs:
        path = Path(given)
        if path.exists() and out.samefile(path):
            raise ValueError(f"{output} is an input: writing it would destroy that input")
