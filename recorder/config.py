"""The ``[recorder]`` table: where and how MCAP recordings are written.

Built with ``drivers.tables.from_table(RecorderConfig, table, "recorder")``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from drivers.tables import FieldError

# a file-name part that stays in its directory and matches no other tool's files as a glob
PREFIX = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


@dataclass(frozen=True, slots=True)
class RecorderConfig:
    enabled: bool = True
    directory: str = "recordings"
    # Used when the directory cannot be written (error, full disk); None = stop recording.
    fallback_directory: str | None = None
    prefix: str = "memsnav"  # file names: <prefix>-<UTC start>-<sequence>.mcap
    # Open chunks are closed and written this often: a killed process loses at most
    # this much (plus the queue latency), so keep it well under 1 s.
    flush_interval_s: float = 0.5
    fsync: bool = True  # also fsync on each flush, so a power cut loses as little
    rotate_size_mb: float = 256.0  # start a new file past this size (0 = never)
    rotate_duration_s: float = 3600.0  # ... or after this long (0 = never)
    min_free_mb: float = 200.0  # stop (or fall back) before the disk has less free
    free_space_check_s: float = 5.0
    queue_size: int = 20000  # messages waiting for the writer thread; beyond: dropped, counted
    chunk_size_kb: int = 1024
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    recover_on_start: bool = True  # rebuild unfinished files found in the directory

    def __post_init__(self) -> None:
        if not PREFIX.fullmatch(self.prefix):
            raise FieldError("prefix", "letters, digits, _ . - (a file name part, no / .. * ?)")
        if self.free_space_check_s <= 0:
            raise FieldError("free_space_check_s", "must be > 0")
        if self.flush_interval_s <= 0:
            raise ValueError("flush_interval_s must be > 0")
        if self.queue_size < 1:
            raise ValueError("queue_size must be >= 1")
        if self.chunk_size_kb < 1:
            raise ValueError("chunk_size_kb must be >= 1")
        if min(self.rotate_size_mb, self.rotate_duration_s, self.min_free_mb) < 0:
            raise ValueError("rotate_size_mb, rotate_duration_s and min_free_mb must be >= 0")
