"""Commands to a SiRF receiver in NMEA mode (SiRF NMEA Reference, ``$PSRF1xx``).

All checksums are computed; ``$PSRF100,0,9600,8,1,0*0C`` (switch to SiRF
binary at 9600) matches the Linux usb-serial documentation.
"""

from __future__ import annotations

from drivers.nmea.spec import sentence

PROTOCOL_SIRF, PROTOCOL_NMEA = 0, 1
PARITY = {"none": 0, "odd": 1, "even": 2}
# $PSRF103 message numbers (SiRF NMEA Reference, Table "Query/Rate Control")
RATE_MESSAGES = {"GGA": 0, "GLL": 1, "GSA": 2, "GSV": 3, "RMC": 4, "VTG": 5, "MSS": 6, "ZDA": 8}
RATE_MODE_SET, RATE_MODE_QUERY = 0, 1


def set_serial_port(
    protocol: int, baud: int, data_bits: int = 8, stop_bits: int = 1, parity: str = "none"
) -> bytes:
    """``$PSRF100``: switch protocol (0 SiRF binary, 1 NMEA) and serial settings.

    SiRF binary is only valid at 8 data bits, 1 stop bit, no parity.
    """
    if protocol not in (PROTOCOL_SIRF, PROTOCOL_NMEA):
        raise ValueError("protocol: 0 (SiRF binary) or 1 (NMEA)")
    if protocol == PROTOCOL_SIRF and (data_bits, stop_bits, parity) != (8, 1, "none"):
        raise ValueError("SiRF binary needs 8N1")
    fields = [str(protocol), str(baud), str(data_bits), str(stop_bits), str(PARITY[parity])]
    return sentence("PSRF100", fields)


def switch_to_sirf(baud: int = 4800) -> bytes:
    """NMEA -> SiRF binary at ``baud``, e.g. ``$PSRF100,0,4800,8,1,0*0F``."""
    return set_serial_port(PROTOCOL_SIRF, baud)


def set_rate(message: str, period_s: int, checksum: bool = True) -> bytes:
    """``$PSRF103``: send ``message`` every ``period_s`` seconds (0 = off)."""
    if not 0 <= period_s <= 255:
        raise ValueError("period_s: 0..255")
    fields = [
        f"{RATE_MESSAGES[message]:02d}",
        f"{RATE_MODE_SET:02d}",
        f"{period_s:02d}",
        "01" if checksum else "00",
    ]
    return sentence("PSRF103", fields)


def query(message: str) -> bytes:
    """``$PSRF103`` query mode: send ``message`` once now."""
    fields = [f"{RATE_MESSAGES[message]:02d}", f"{RATE_MODE_QUERY:02d}", "00", "01"]
    return sentence("PSRF103", fields)
