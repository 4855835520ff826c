"""Configuration of an RGA300CA-class unit (the device's options table).

Every fact the public sources do not settle is an option here with the
documented default (``docs/devices/rga300ca.md`` says how to check each on
the bench).  Built strictly with :func:`drivers.tables.from_table`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from drivers.tables import ConfigError, from_table

WHERE = "rga300ca"


@dataclass(frozen=True, slots=True)
class Rga300caOptions:
    # which packet the unit sends: VRPN's 24-byte 0xAA55 packet, or the DMU 0xFF scaled packet
    variant: Literal["aa55", "dmu-scaled"] = "aa55"
    # AR and GR from the unit's calibration sheet / part number (VRPN defaults)
    rate_range_dps: float = 100.0
    g_range: float = 2.0
    # 32768 = 2^15 as VRPN and every driver seen; the VG700M manual writes 2^15 - 1 = 32767
    divisor: int = 32768
    gravity_mps2: float = 9.80665  # g used to turn the g-scaled words into m/s^2
    # 16-bit timer: one AHRS400 driver counts it down at 0.79 us/tick (UNCONFIRMED for the RGA)
    timer_direction: Literal["down", "up"] = "down"
    timer_tick_ns: float = 790.0
    # add the whole timer wraps that host arrival times imply (lost packets, polling slower
    # than one wrap = 65536 ticks); needs the right tick, so off until it is confirmed
    timer_wraps_from_arrival: bool = False
    # a chunk arriving after this much silence (nothing half-received) starts at a frame
    # boundary, so command replies are believed even after garbage; 0 turns it off
    idle_gap_ms: float = 20.0
    # longest version string accepted before a '$' (longer runs are not a version reply)
    version_max_length: int = 80

    def __post_init__(self) -> None:
        if self.divisor not in (32767, 32768):
            raise ConfigError(f"{WHERE}.divisor: must be 32768 (2^15) or 32767 (2^15 - 1)")
        for name in ("rate_range_dps", "g_range", "gravity_mps2", "timer_tick_ns"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{WHERE}.{name}: must be positive")
        if self.idle_gap_ms < 0:
            raise ConfigError(f"{WHERE}.idle_gap_ms: must be >= 0")
        if not 1 <= self.version_max_length <= 1024:
            raise ConfigError(f"{WHERE}.version_max_length: must be within 1..1024")


def load_options(options: Mapping[str, object] | Rga300caOptions | None) -> Rga300caOptions:
    if isinstance(options, Rga300caOptions):
        return options
    return from_table(Rga300caOptions, options, WHERE)
