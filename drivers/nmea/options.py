"""The NMEA device options (a ``[devices.<name>]`` table's protocol keys)."""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping
from dataclasses import dataclass

from drivers.tables import from_table

# RMC dates are moved by 1024-week rollovers to the one nearest this date (the
# release date of this software; set the recording date for old captures).
DEFAULT_REFERENCE_DATE = "2026-01-01"


@dataclass(frozen=True, slots=True)
class NmeaOptions:
    # framer: longer sentences without a line end are dropped (NMEA says 82
    # including CR LF; real receivers exceed it a little)
    max_sentence_bytes: int = 120
    # decoder: YYYY-MM-DD that RMC dates (two-digit year, 10-bit week bug) are resolved near
    reference_date: str = DEFAULT_REFERENCE_DATE
    # encoder: how the simulated receiver writes its sentences
    talker: str = "GP"
    minute_decimals: int = 4  # ddmm.mmmm
    time_decimals: int = 2  # hhmmss.ss
    fix_sentences: tuple[str, ...] = ("GGA", "GSA", "RMC")  # one fix -> these, in order

    def __post_init__(self) -> None:
        if len(self.talker) != 2 or not self.talker.isalpha():
            raise ValueError("talker: two letters, e.g. 'GP'")
        if not 0 <= self.minute_decimals <= 8 or not 0 <= self.time_decimals <= 3:
            raise ValueError("minute_decimals 0..8, time_decimals 0..3")
        if self.max_sentence_bytes < 16:
            raise ValueError("max_sentence_bytes: at least 16")
        try:
            dt.date.fromisoformat(self.reference_date)
        except ValueError:
            raise ValueError(f"reference_date: {self.reference_date!r} is not YYYY-MM-DD") from None


def nmea_options(table: Mapping[str, object] | None, where: str = "nmea") -> NmeaOptions:
    return from_table(NmeaOptions, table, where)
