"""A linear, fault-tolerant pass over an MCAP file: finished, truncated or damaged.

``make_reader`` fails at once on a file without its footer (a killed writer);
this walks the records from the start instead, decompresses each chunk on its
own (a chunk whose CRC or compression is bad is skipped and counted), and
stops quietly at the first record that cannot be read (the truncated tail).
Afterwards ``truncated`` / ``error`` say how it ended.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader, breakup_chunk

MAGIC = b"\x89MCAP0\r\n"


def is_finished(path: str | Path) -> bool:
    """True when the file ends with the closing magic (the writer called finish())."""
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            if f.tell() < 2 * len(MAGIC):
                return False
            f.seek(-len(MAGIC), 2)
            return f.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


@dataclass
class McapScan:
    """Iterate ``messages()`` once; schemas, channels, attachments, metadata fill in as found."""

    stream: IO[bytes]
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    attachments: list[Attachment] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    chunks: int = 0
    skipped_chunks: int = 0
    data_end: bool = False  # the data section was closed (DataEnd seen)
    footer: bool = False
    error: str | None = None  # why the scan stopped early, if it did

    @property
    def truncated(self) -> bool:
        return self.error is not None or not self.footer

    def messages(self) -> Iterator[Message]:
        """Messages in file order, each with its channel registered before it."""
        reader = StreamReader(self.stream, emit_chunks=True, validate_crcs=True)
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception:
                        self.skipped_chunks += 1
                        continue
                    self.chunks += 1
                    for r in inner:
                        if isinstance(r, Message):
                            yield r
                        else:
                            self._note(r)
                elif isinstance(record, Message):
                    yield record
                elif isinstance(record, DataEnd):
                    self.data_end = True
                elif isinstance(record, Footer):
                    self.footer = True
                elif not self.data_end:  # the summary repeats schemas and channels
                    self._note(record)
        except Exception as exc:  # truncation shows up as EndOfFile, struct.error, ...
            self.error = f"{type(exc).__name__}: {exc}"

    def _note(self, record: object) -> None:
        if isinstance(record, Header):
            self.header = record
        elif isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
        elif isinstance(record, Attachment):
            self.attachments.append(record)
        elif isinstance(record, Metadata):
            self.metadata.append(record)
