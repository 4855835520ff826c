"""Commands to a SiRF Star II in binary mode (framed payloads, MID first)."""

from __future__ import annotations

from drivers.sirf.spec import frame

# MID 129 "Switch to NMEA": (rate, checksum) pairs in payload order, then the baud.
# Slot names after VTG and the checksum byte of disabled slots are as gpsd sends them
# (unconfirmed against a SiRF manual).
NMEA_SLOTS = ("GGA", "GLL", "GSA", "GSV", "RMC", "VTG", "MSS", "EPE", "ZDA", "unused")
_DISABLED_CHECKSUM = {"GLL": 0, "VTG": 0}  # gpsd writes 0 there, 1 elsewhere
DEFAULT_NMEA_RATES = {"GGA": 1, "GSA": 1, "GSV": 5, "RMC": 1}  # SiRF Star II NMEA defaults


def switch_to_nmea(baud: int = 4800, rates: dict[str, int] | None = None, mode: int = 2) -> bytes:
    """MID 129: leave binary for NMEA at ``baud``; ``rates`` = sentence -> period in s.

    ``mode`` 2 is what gpsd sends (meaning unconfirmed).  With the defaults this
    gives gpsd's bytes ``A0 A2 00 18 81 02 01 01 00 00 01 01 05 01 ... 12 C0 01 65 B0 B3``.
    """
    rates = DEFAULT_NMEA_RATES if rates is None else rates
    unknown = set(rates) - set(NMEA_SLOTS[:-1])
    if unknown:
        raise ValueError(f"MID 129: no slot for {', '.join(sorted(unknown))}")
    body = bytearray([0x81, mode])
    for name in NMEA_SLOTS:
        rate = rates.get(name, 0)
        body += bytes([rate, 1 if rate else _DISABLED_CHECKSUM.get(name, 1)])
    body += baud.to_bytes(2, "big")
    return frame(bytes(body))


def set_message_rate(mid: int, period_s: int) -> bytes:
    """MID 166 mode 0: output ``mid`` every ``period_s`` s (0 = off)."""
    return frame(bytes([0xA6, 0x00, mid, period_s, 0, 0, 0, 0]))


def enable_pps_time(period_s: int = 1) -> bytes:
    """MID 166 for MID 52 (1PPS Time): ``A0 A2 00 08 A6 00 34 01 00 00 00 00 00 DB B0 B3``."""
    return set_message_rate(52, period_s)


def poll_version() -> bytes:
    """MID 132: the receiver answers with MID 6 (software version string)."""
    return frame(bytes([0x84, 0x00]))


def set_binary_baud(baud: int) -> bytes:
    """MID 134: binary at ``baud``, 8N1."""
    return frame(bytes([0x86]) + baud.to_bytes(4, "big") + bytes([8, 1, 0, 0]))
