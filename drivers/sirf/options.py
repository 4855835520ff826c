"""The SiRF binary device options."""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from drivers.gpstime import utc_datetime_to_ns

# The 10-bit GPS week is resolved to the epoch nearest the reference date (it must be
# within ~9.8 years of the data); the default is the one NMEA dates use.
from drivers.nmea.options import DEFAULT_REFERENCE_DATE
from drivers.sirf.spec import MAX_PAYLOAD
from drivers.tables import from_table


@dataclass(frozen=True, slots=True)
class SirfOptions:
    max_payload: int = MAX_PAYLOAD  # longer lengths are taken as a false start
    reference_date: str = DEFAULT_REFERENCE_DATE  # YYYY-MM-DD, for the 10-bit week
    # GPS - UTC in s; None: the receiver's (MID 52 with a valid offset), else the built-in table
    leap_seconds: int | None = None
    # which message becomes the GpsFix: MID 2 (ECEF, what gpsd uses; works on all
    # firmware) or MID 41 (geodetic, finer speed/course, UTC only from firmware 2.3.2)
    fix_from: Literal["mid2", "mid41"] = "mid2"

    def __post_init__(self) -> None:
        reference_ns(self.reference_date)
        if not 1 <= self.max_payload <= 0xFFFF:
            raise ValueError("max_payload: 1..65535")

    @property
    def reference_utc_ns(self) -> int:
        return reference_ns(self.reference_date)


def reference_ns(date: str) -> int:
    try:
        day = dt.date.fromisoformat(date)
    except ValueError:
        raise ValueError(f"reference_date: {date!r} is not YYYY-MM-DD") from None
    return utc_datetime_to_ns(dt.datetime(day.year, day.month, day.day))


def sirf_options(table: Mapping[str, object] | None, where: str = "sirf") -> SirfOptions:
    return from_table(SirfOptions, table, where)
