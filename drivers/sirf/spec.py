"""SiRF binary (SiRF Star II) framing and message layouts, as tables.

Frame: ``A0 A2`` | payload length N (U16 BE) | payload (payload[0] = MID) |
checksum = sum(payload) & 0x7FFF (U16 BE) | ``B0 B3``.

Layouts list each field as (name, struct type, scale): the decoded value is
``raw * scale`` (``None``: the raw integer).  Types are big-endian struct
codes: B U1, H U2, I U4, b/h/i signed.  Sources: gpsd driver_sirf.c,
MamMark's SiRF headers, RTKLIB; see docs/devices/gps.md for what is
unconfirmed.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

START = b"\xa0\xa2"
END = b"\xb0\xb3"
HEADER_LEN = 4  # start + length
TRAILER_LEN = 4  # checksum + end
MAX_PAYLOAD = 2047  # RTKLIB's cap; no capture has more than 1023
CHECKSUM_MASK = 0x7FFF


@dataclass(frozen=True)
class Layout:
    mid: int
    name: str
    fields: tuple[tuple[str, str, float | None], ...]

    @property
    def struct(self) -> struct.Struct:
        return struct.Struct(">" + "".join(t for _, t, _ in self.fields))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _, _ in self.fields)


# MID 2, Measure Navigation Data Out, 41 bytes
MID2 = Layout(2, "navigation", (
    ("mid", "B", None),
    ("x_m", "i", None), ("y_m", "i", None), ("z_m", "i", None),  # ECEF
    ("vx_mps", "h", 1 / 8), ("vy_mps", "h", 1 / 8), ("vz_mps", "h", 1 / 8),
    ("mode1", "B", None),  # bits 0-2 position mode, bit 7 DGPS
    ("hdop", "B", 1 / 5),
    ("mode2", "B", None),
    ("week10", "H", None),  # GPS week mod 1024
    ("tow_s", "I", 1 / 100),
    ("svs", "B", None),
    *((f"ch{i}_prn", "B", None) for i in range(1, 13)),
))  # fmt: skip

# MID 4, Measured Tracker Data Out, 188 bytes: header + 12 channels of 15 bytes
MID4_HEADER = Layout(4, "tracker", (
    ("mid", "B", None),
    ("week10", "H", None),
    ("tow_s", "I", 1 / 100),
    ("channels", "B", None),
))  # fmt: skip
MID4_CHANNEL = Layout(4, "tracker channel", (
    ("prn", "B", None),
    ("azimuth_deg", "B", 1.5),
    ("elevation_deg", "B", 0.5),
    ("state", "H", None),  # bit 0 taken as "used in solution" (gpsd)
    ("cn0", "10s", None),  # 10 x U1 dB-Hz, one per 100 ms
))  # fmt: skip
MID4_CHANNELS = 12

# MID 7, Clock Status Data, 20 bytes
MID7 = Layout(7, "clock status", (
    ("mid", "B", None),
    ("week", "H", None),  # "extended" week; resolved against the reference date anyway
    ("tow_s", "I", 1 / 100),
    ("svs", "B", None),
    ("drift_hz", "I", None),
    ("bias_ns", "I", None),
    ("estimated_gps_time_ms", "I", None),
))  # fmt: skip

# MID 41, Geodetic Navigation Data, 91 bytes
MID41 = Layout(41, "geodetic", (
    ("mid", "B", None),
    ("nav_valid", "H", None),  # 0 = valid
    ("nav_type", "H", None),  # bits 0-2 as MID 2 mode1
    ("week", "H", None),  # "extended", but 10-bit on firmware 2.3.1
    ("tow_s", "I", 1 / 1000),
    ("utc_year", "H", None), ("utc_month", "B", None), ("utc_day", "B", None),
    ("utc_hour", "B", None), ("utc_minute", "B", None),
    ("utc_second_ms", "H", None),  # zero on firmware <= 2.3.1
    ("sat_mask", "I", None),
    ("lat_deg", "i", 1e-7), ("lon_deg", "i", 1e-7),
    ("alt_ellipsoid_m", "i", 1 / 100), ("alt_msl_m", "i", 1 / 100),
    ("datum", "B", None),
    ("speed_mps", "H", 1 / 100),
    ("course_deg", "H", 1 / 100),
    ("magvar", "h", None),  # not implemented by SiRF
    ("climb_mps", "h", 1 / 100),
    ("heading_rate_dps", "h", 1 / 100),
    ("ehpe_m", "I", 1 / 100), ("evpe_m", "I", 1 / 100), ("ete_m", "I", 1 / 100),
    ("ehve_mps", "H", 1 / 100),
    ("clock_bias", "i", None), ("clock_bias_err", "I", None),  # units unconfirmed
    ("clock_drift", "i", None), ("clock_drift_err", "I", None),
    ("distance_m", "I", None), ("distance_err_m", "H", None),
    ("heading_err", "H", None),
    ("svs", "B", None),
    ("hdop", "B", 1 / 5),
    ("mode_info", "B", None),
))  # fmt: skip

# MID 52, 1PPS Time, 19 bytes (must be enabled with MID 166)
MID52 = Layout(52, "1pps time", (
    ("mid", "B", None),
    ("hour", "B", None), ("minute", "B", None), ("second", "B", None),
    ("day", "B", None), ("month", "B", None), ("year", "H", None),
    ("utc_offset_int", "h", None),  # GPS - UTC, s
    ("utc_offset_frac", "I", None),  # ns per MamMark; unconfirmed, unused
    ("status", "B", None),  # bit0 time valid, bit1 UTC (not GPS) time, bit2 UTC offset valid
    ("reserved", "I", None),
))  # fmt: skip
MID52_ALL_VALID = 0x07

# MID 98, u-blox "Extended Measured Navigation Data" (SiRF-I with u-blox firmware), 39 bytes
MID98 = Layout(98, "u-blox extended navigation", (
    ("mid", "B", None),
    ("lat_rad", "i", 1e-8), ("lon_rad", "i", 1e-8),
    ("alt_m", "i", 1e-3),  # WGS84 ellipsoid
    ("speed_mps", "i", 1e-3), ("climb_mps", "i", 1e-3),
    ("track_rad", "i", 1e-8),
    ("nav_type", "B", None),  # bits 0-2 as MID 2 mode1; 0x40: the UTC fields are valid
    ("utc_year", "H", None), ("utc_month", "B", None), ("utc_day", "B", None),
    ("utc_hour", "B", None), ("utc_minute", "B", None),
    ("utc_second_ms", "H", None),
    ("gdop", "B", 1 / 5), ("pdop", "B", 1 / 5), ("hdop", "B", 1 / 5),
    ("vdop", "B", 1 / 5), ("tdop", "B", 1 / 5),
))  # fmt: skip
MID98_UTC_VALID = 0x40

LAYOUTS = {layout.mid: layout for layout in (MID2, MID7, MID41, MID52, MID98)}

# Position mode (MID 2 mode1 / MID 41 nav_type, bits 0-2)
POSMODE_NONE = 0
POSMODE_3D = (4, 6)  # > 3-SV KF solution, 3-D
POSMODE_2D = (1, 2, 3, 5)  # 1/2/3-SV KF, 2-D
POSMODE_DR = 7


def checksum(payload: bytes) -> int:
    return sum(payload) & CHECKSUM_MASK


def frame(payload: bytes) -> bytes:
    """Wrap a payload (MID first) in start, length, checksum and end."""
    n = len(payload)
    return START + n.to_bytes(2, "big") + payload + checksum(payload).to_bytes(2, "big") + END
