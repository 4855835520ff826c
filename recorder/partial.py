"""Files that appear only when complete, for the tools that write whole files.

A tool writing ``drive.mcap`` (simulate, import, replay, recover) writes
``drive.mcap.partial`` and renames it when it is finished (as do ``memsnav model`` and
``calibrate`` with the sensor-model files the daemon loads): a run that fails or
is interrupted leaves whatever ``drive.mcap`` held before, never half a file under
that name (the daemon's own recordings are different: their files are written as
they go, and recovered after a power loss).

Every path a tool writes goes through ``check_output_path`` (or ``check_output_dir`` for
a folder of outputs) before any work, and ``written_when_finished`` checks again at the
rename: an output never replaces a device node, a symbolic link or a directory, never
lands in a missing or read-only directory, and never replaces one of the tool's inputs.
"""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO


class OutputPathError(ValueError):
    """An output path no tool may write; the message is one line naming the path."""


def _kind(mode: int) -> str | None:
    """What a non-regular file is, in words (None: a regular file)."""
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device node"
    if stat.S_ISFIFO(mode):
        return "a named pipe"
    return "a socket" if stat.S_ISSOCK(mode) else "not a regular file"


def _lstat(path: Path) -> os.stat_result | None:
    try:
        return os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:  # ENOTDIR (a file named as a folder), EACCES, ELOOP ...
        raise OutputPathError(f"{path}: {exc.strerror or exc}") from None


def _check_directory_of(path: Path) -> None:
    """The folder ``path`` goes into exists, is a folder, and takes new files."""
    parent = path.parent
    if not parent.is_dir():
        what = "does not exist" if not parent.exists() else "is not a directory"
        raise OutputPathError(f"{path}: the directory {parent} {what}")
    # access(2) answers EROFS for a read-only mount even to root (who passes mode bits)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{path}: the directory {parent} is not writable")


def check_output_path(output: str | Path, inputs: Iterable[str | Path] = ()) -> Path:
    """``output`` as a Path when a tool may write a file there, else OutputPathError.

    Absent or a regular file that is none of ``inputs`` (by any path, hard links
    too), in an existing writable directory.  A device node, a symbolic link (even to a
    regular file: the link would be replaced, or its target written through it), a
    directory, a pipe or a socket are refused.  Every tool that writes a file calls this
    before it starts work."""
    out = Path(output)
    st = _lstat(out)
    if st is not None:
        kind = _kind(st.st_mode)
        if kind is not None:
            raise OutputPathError(f"{output} is {kind}: not replaced (name a regular file)")
        for given in inputs:
            path = Path(given)
            if path.exists() and out.samefile(path):
                raise OutputPathError(f"{output} is an input: writing it would destroy that input")
    _check_directory_of(out)
    return out


def check_output_dir(output: str | Path) -> Path:
    """``output`` as a Path when a tool may write its files into that folder (created
    later if absent), else OutputPathError: an existing file, device node or symbolic
    link, a missing or read-only parent, or a folder that does not take new files."""
    out = Path(output)
    st = _lstat(out)
    if st is None:
        _check_directory_of(out)
        return out
    if not stat.S_ISDIR(st.st_mode):
        kind = _kind(st.st_mode) or "a file"
        raise OutputPathError(f"{output} is {kind}: an output folder is needed")
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputPathError(f"{output}: the directory is not writable")
    return out


@dataclass(slots=True)
class PartialFile:
    file: IO[bytes]
    keep: bool = True  # False: the finished file is thrown away, the path left as it was


@contextlib.contextmanager
def written_when_finished(path: Path) -> Iterator[PartialFile]:
    """A file that appears at ``path`` only when complete: written as ``path.partial``,
    renamed when the block ends (unless it set ``keep = False``), removed when the block
    raises.  A failed or interrupted tool run so leaves whatever ``path`` held.

    Neither ``path`` nor its ``.partial`` is ever opened when it is not a regular file
    (OutputPathError): no device node is written, no symbolic link followed (O_NOFOLLOW),
    and the rename happens only onto nothing or a regular file."""
    check_output_path(path)
    partial = path.with_name(path.name + ".partial")
    st = _lstat(partial)
    if st is not None and _kind(st.st_mode) is not None:
        raise OutputPathError(f"{partial} is {_kind(st.st_mode)}: not replaced")
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        fd = os.open(partial, flags, 0o666)
    except OSError as exc:  # ELOOP: a link appeared since; EACCES, EROFS, ENOSPC ...
        raise OutputPathError(f"{partial}: {exc.strerror or exc}") from None
    out = PartialFile(os.fdopen(fd, "wb"))
    try:
        yield out
        out.file.close()
        if out.keep:
            now = _lstat(path)  # it may have changed while the tool ran
            if now is not None and _kind(now.st_mode) is not None:
                raise OutputPathError(f"{path} is {_kind(now.st_mode)}: not replaced")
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
    """``check_output_path`` under its older name (replay and recover call it so)."""
    check_output_path(output, inputs)
