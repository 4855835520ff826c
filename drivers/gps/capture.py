"""gpsd regression captures: ``#`` header lines (Name, Chipset, Date, ...), then raw bytes."""

from __future__ import annotations

import datetime as dt
import re

_DATE = re.compile(r"(\d{4})-(\d{1,2})-(\d{1,2})")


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
    """``YYYY-MM-DD`` from a ``# Date:`` line, if it has one (the reference for 10-bit weeks).

    The header is a note, not data: a date written without zero padding
    (``2019-3-14``) is read; one that is no calendar date (``2025-07-32``) is
    ignored, and :func:`capture_date_problem` says why.
    """
    parsed = _parse_date(header.get("date", ""))
    return parsed.isoformat() if parsed is not None else None


def capture_date_problem(header: dict[str, str]) -> str | None:
    """Why a ``# Date:`` line was not used as the reference date, or None (no line, or used)."""
    text = header.get("date")
    if text is None or _parse_date(text) is not None:
        return None
    return f"the capture's '# Date: {text}' is not a date (YYYY-MM-DD); ignored"


def _parse_date(text: str) -> dt.date | None:
    match = _DATE.search(text)
    if match is None:
        return None
    year, month, day = (int(g) for g in match.groups())
    try:
        return dt.date(year, month, day)
    except ValueError:
        return None
