"""The command line's one error style and exit-code rule (README "Exit codes").

Every subcommand reports a problem as one line on stderr, ``memsnav NAME: what``, naming
the file concerned, and ends with:

- ``DONE`` (0): the work is done;
- ``FAILED`` (1): it ran and failed (nothing usable came out, a write failed midway);
- ``BAD_INPUT`` (2): bad usage or bad input (an option, an input file that is missing,
  empty, a directory or not of the expected kind, an output path that is refused),
  found before anything was written;
- ``INTERRUPTED`` (130): Ctrl-C, as a shell reports it.
"""

from __future__ import annotations

import codecs
import os
import sys
from pathlib import Path

DONE = 0
FAILED = 1
BAD_INPUT = 2
INTERRUPTED = 130


def report(command: str, message: object, code: int = BAD_INPUT) -> int:
    """Print the one line ``memsnav COMMAND: message`` on stderr and return ``code``."""
    text = " ".join(str(message).split("\n"))  # one line, whatever the message held
    print(f"memsnav {command}: {text}", file=sys.stderr)
    return code


class InputFileError(ValueError):
    """An input file a command cannot use; the message is one line naming it."""


def check_input_file(path: str | Path, *, empty_ok: bool = False) -> Path:
    """``path`` as a Path when it is a readable, non-empty regular file (or a device
    or pipe to read from), else InputFileError saying what it is instead."""
    given = Path(path)
    if not given.exists():
        raise InputFileError(f"{path}: no such file")
    if given.is_dir():
        raise InputFileError(f"{path} is a directory: name a file")
    if not os.access(given, os.R_OK):
        raise InputFileError(f"{path}: not readable (permission denied)")
    if not empty_ok and given.is_file() and given.stat().st_size == 0:
        raise InputFileError(f"{path} is empty")
    return given


def check_text_file(path: str | Path) -> Path:
    """``check_input_file`` for a text input (CSV, TOML, .pos): a binary file is refused
    here, by name, rather than failing later as an undecodable byte somewhere."""
    given = check_input_file(path)
    with open(given, "rb") as f:
        head = f.read(4096)
    try:
        if b"\0" in head:
            raise UnicodeDecodeError("utf-8", head, head.index(b"\0"), len(head), "NUL byte")
        codecs.getincrementaldecoder("utf-8")().decode(head, final=False)
    except UnicodeDecodeError as exc:
        raise InputFileError(
            f"{path} is not a UTF-8 text file (byte {exc.start}: {exc.reason})"
        ) from None
    return given
