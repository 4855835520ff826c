"""Logging for the daemon: stderr (the journal under systemd) plus an optional file.

The file is reopened on SIGHUP (:meth:`LogSetup.reopen`), so logrotate can
move it away and the daemon writes on into a fresh one.
"""

from __future__ import annotations

import logging
import sys

FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


class LogSetup:
    def __init__(self, level: str = "info", log_file: str | None = None) -> None:
        self.root = logging.getLogger("memsnav")
        self.root.setLevel(level.upper())
        self.root.propagate = False
        self._stderr = logging.StreamHandler(sys.stderr)
        self._stderr.setFormatter(logging.Formatter(FORMAT))
        self.root.addHandler(self._stderr)
        self.log_file = log_file
        self._file: logging.FileHandler | None = None
        self.reopens = 0
        if log_file:
            self._open_file()

    def _open_file(self) -> None:
        assert self.log_file is not None
        handler = logging.FileHandler(self.log_file, encoding="utf-8")
        handler.setFormatter(logging.Formatter(FORMAT))
        self.root.addHandler(handler)
        self._file = handler

    def reopen(self) -> None:
        """Close and reopen the log file (after logrotate moved it)."""
        if self._file is None:
            return
        self.root.removeHandler(self._file)
        self._file.close()
        self._open_file()
        self.reopens += 1

    def close(self) -> None:
        for handler in (self._stderr, self._file):
            if handler is not None:
                self.root.removeHandler(handler)
                handler.close()
