"""gpsd regression captures: ``#`` header lines (Name, Chipset, Date, ...), then raw bytes."""

from __future__ import annotations

import re

_DATE = re.compile(r"(\d{4})-(\d{2})-(\d{2})")


def split_capture(data: bytes) -> tuple[dict[str, str], bytes]:
    """The leading ``#`` lines as ``{key: value}`` (lower-case keys), and the bytes after them."""
    header: dict[str, str] = {}
    pos = 0
    while data.startswith(b"#", pos):
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end + 1
        line = data[pos:end].decode("utf-8", "replace").strip("#\r\n ")
        key, sep, value = line.partition(":")
        if sep and key.strip() and " " not in key.strip():
            header.setdefault(key.strip().lower(), value.strip())
        pos = end
    return header, data[pos:]


def capture_date(header: dict[str, str]) -> str | None:
    """``YYYY-MM-DD`` from a ``# Date:`` line, if it has one (the reference for 10-bit weeks)."""
    match = _DATE.search(header.get("date", ""))
    return "-".join(match.groups()) if match else None
