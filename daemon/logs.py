"""Logging for the daemon: stderr (the journal under systemd) plus an optional file.

The file is reopened on SIGHUP (:meth:`LogSetup.reopen`), so logrotate can
move it away and the daemon writes on into a fresh one.  A file that cannot be
opened then (its directory removed, a full or read-only disk) never raises into
the caller: the journal says so in one line, the file's records are counted as
lost, and the open is tried again every :data:`RETRY_S` until it works.
"""

from __future__ import annotations

import contextlib
import logging
import sys
import time
from collections.abc import Callable
from typing import TextIO

FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
RETRY_S = 5.0  # a log file that cannot be opened is tried again this often


class ReopeningFileHandler(logging.Handler):
    """Appends records to ``path``; :meth:`reopen` after logrotate moved it."""

    def __init__(
        self,
        path: str,
        say: Callable[[str], None],
        retry_s: float = RETRY_S,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__()
        self.path = path
        self._say = say  # one line to the journal on each change of state
        self._retry_s = retry_s
        self._monotonic = monotonic
        self._stream: TextIO | None = self._open()  # at start an error raises (run refuses)
        self._was_open = True
        self._next_try = 0.0
        self.failed_opens = 0
        self.lost_records = 0

    def _open(self) -> TextIO:
        return open(self.path, "a", encoding="utf-8")

    def _try_open(self) -> None:
        try:
            self._stream = self._open()
        except OSError as exc:
            self.failed_opens += 1
            self._next_try = self._monotonic() + self._retry_s
            if self.failed_opens == 1 or self._was_open:
                self._say(
                    f"log file {self.path} cannot be opened ({exc.strerror or exc}): "
                    f"the journal only, trying again every {self._retry_s:g} s"
                )
            self._was_open = False
            return
        if not self._was_open:
            self._say(f"log file {self.path} open again ({self.lost_records} records lost)")
        self._was_open = True

    def emit(self, record: logging.LogRecord) -> None:
        if self._stream is None and self._monotonic() >= self._next_try:
            self._try_open()
        stream = self._stream
        if stream is None:
            self.lost_records += 1
            return
        try:
            stream.write(self.format(record) + "\n")
            stream.flush()
        except OSError:  # a full disk: the record is lost, counted; the file is tried again
            self.lost_records += 1
            self._drop_stream()
            self._next_try = self._monotonic() + self._retry_s
        except Exception:
            self.handleError(record)

    def reopen(self) -> None:
        self.acquire()  # emit() runs under the same lock, from any thread
        try:
            self._drop_stream()
            self._try_open()
        finally:
            self.release()

    def _drop_stream(self) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            # its last buffered bytes may not be writable: nothing to do about them now
            with contextlib.suppress(OSError):
                stream.close()

    def close(self) -> None:
        self.acquire()
        try:
            self._drop_stream()
        finally:
            self.release()
        super().close()


class LogSetup:
    def __init__(self, level: str = "info", log_file: str | None = None) -> None:
        self.root = logging.getLogger("memsnav")
        self._stderr = logging.StreamHandler(sys.stderr)
        self._stderr.setFormatter(logging.Formatter(FORMAT))
        self.log_file = log_file
        self._file: ReopeningFileHandler | None = None
        if log_file:  # first: a file that cannot be opened leaves no handler behind
            self._file = ReopeningFileHandler(log_file, self._journal)
            self._file.setFormatter(logging.Formatter(FORMAT))
        self.root.setLevel(level.upper())
        self.root.propagate = False
        self.root.addHandler(self._stderr)
        if self._file is not None:
            self.root.addHandler(self._file)
        self.reopens = 0

    def _journal(self, message: str) -> None:
        """A warning to stderr only (the file handler is what it is about)."""
        record = self.root.makeRecord(
            "memsnav.logs", logging.WARNING, __file__, 0, message, (), None
        )
        self._stderr.handle(record)

    @property
    def failed_opens(self) -> int:
        return 0 if self._file is None else self._file.failed_opens

    @property
    def lost_records(self) -> int:
        return 0 if self._file is None else self._file.lost_records

    def reopen(self) -> None:
        """Close and reopen the log file (after logrotate moved it); never raises."""
        if self._file is None:
            return
        self._file.reopen()
        self.reopens += 1

    def close(self) -> None:
        for handler in (self._stderr, self._file):
            if handler is not None:
                self.root.removeHandler(handler)
                handler.close()
