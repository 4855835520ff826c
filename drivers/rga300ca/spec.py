"""Crossbow RGA300CA / DMU-family wire layouts, as tables that read like the datasheet.

All words are big-endian ("MSB first").  Sources and what is unconfirmed:
``docs/devices/rga300ca.md`` and ``reference/protocols.md`` section 1.

(a) RGA300CA packet as decoded by VRPN's ``vrpn_Tracker_Crossbow`` (24 bytes,
    ``0xAA 0x55`` header, 16-bit checksum = sum of bytes 2..21).  This is the
    only RGA300CA-specific source; UNCONFIRMED against the RGA manual.
(b) DMU-family scaled-sensor packet (VG700M manual, DMU-6X driver): 18 bytes,
    ``0xFF`` header, checksum = sum of bytes 1..16 mod 256.

Field kinds say how a raw word becomes a physical value (see ``decoder.py``):
``angle`` (x 180 / D deg), ``rate`` (x 1.5 AR / D deg/s), ``accel``
(x 1.5 GR / D g), ``temperature`` (((x 5 / 4096) - 1.375) x 44.44 deg C),
``raw`` (kept as the integer).  D is the divisor option (2^15 or 2^15 - 1).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Literal

FieldKind = Literal["angle", "rate", "accel", "temperature", "raw"]
WireType = Literal["I16", "U16", "U32", "U8"]

_STRUCT_CODE: dict[str, str] = {"I16": "h", "U16": "H", "U32": "I", "U8": "B"}
_SIZE: dict[str, int] = {"I16": 2, "U16": 2, "U32": 4, "U8": 1}


@dataclass(frozen=True, slots=True)
class Field:
    offset: int  # byte offset in the packet, header included
    name: str  # ImuSample field it fills ("" for none)
    wire: WireType
    kind: FieldKind
    note: str = ""


@dataclass(frozen=True, slots=True)
class Layout:
    kind: str  # Frame.kind
    header: bytes
    length: int  # whole packet, header and checksum included
    fields: tuple[Field, ...]
    checksum_wire: WireType
    checksum_from: int  # checksum = sum(packet[checksum_from:length - checksum size]) mod 2^bits

    @property
    def checksum_size(self) -> int:
        return _SIZE[self.checksum_wire]

    @property
    def checksum_mask(self) -> int:
        return (1 << (8 * self.checksum_size)) - 1

    @property
    def body(self) -> struct.Struct:
        """The fields between header and checksum, in order."""
        return struct.Struct(">" + "".join(_STRUCT_CODE[f.wire] for f in self.fields))

    @property
    def checksum_struct(self) -> struct.Struct:
        return struct.Struct(">" + _STRUCT_CODE[self.checksum_wire])

    def validate(self) -> None:
        """The table is contiguous and adds up to ``length`` (checked at import)."""
        at = len(self.header)
        for f in self.fields:
            if f.offset != at:
                raise AssertionError(f"{self.kind}.{f.name}: offset {f.offset}, expected {at}")
            at += _SIZE[f.wire]
        if at + self.checksum_size != self.length:
            raise AssertionError(f"{self.kind}: fields end at {at}, length {self.length}")


# (a) 24-byte RGA300CA packet [VRPN vrpn_Tracker_Crossbow]
AA55 = Layout(
    kind="aa55",
    header=b"\xaa\x55",
    length=24,
    fields=(
        Field(2, "roll", "I16", "angle"),
        Field(4, "pitch", "I16", "angle"),
        Field(6, "gyro_z", "I16", "rate", "yaw rate"),
        Field(8, "accel_x", "I16", "accel"),
        Field(10, "accel_y", "I16", "accel"),
        Field(12, "accel_z", "I16", "accel"),
        Field(14, "timer_raw", "U16", "raw", "free-running timer"),
        Field(16, "temperature_c", "U16", "temperature", "temperature voltage counts"),
        Field(18, "part_number", "U16", "raw", "meaning UNCONFIRMED"),
        Field(20, "status", "U16", "raw", "meaning UNCONFIRMED"),
    ),
    checksum_wire="U16",
    checksum_from=2,
)

# (b) 18-byte DMU scaled-sensor packet [VG700M manual table, DMU-6X driver]
DMU_SCALED = Layout(
    kind="dmu-scaled",
    header=b"\xff",
    length=18,
    fields=(
        Field(1, "gyro_x", "I16", "rate", "roll rate"),
        Field(3, "gyro_y", "I16", "rate", "pitch rate"),
        Field(5, "gyro_z", "I16", "rate", "yaw rate"),
        Field(7, "accel_x", "I16", "accel"),
        Field(9, "accel_y", "I16", "accel"),
        Field(11, "accel_z", "I16", "accel"),
        Field(13, "temperature_c", "U16", "temperature", "temperature voltage counts"),
        Field(15, "timer_raw", "U16", "raw", "time"),
    ),
    checksum_wire="U8",
    checksum_from=1,
)

# Serial-number reply to ``S``: FF, U32 serial (big-endian), sum of the 4 bytes mod 256
SERIAL_REPLY = Layout(
    kind="serial",
    header=b"\xff",
    length=6,
    fields=(Field(1, "serial", "U32", "raw"),),
    checksum_wire="U8",
    checksum_from=1,
)

LAYOUTS = {layout.kind: layout for layout in (AA55, DMU_SCALED, SERIAL_REPLY)}
for _layout in LAYOUTS.values():
    _layout.validate()

# One-byte replies: what the unit sends back to a command [VG700M App. C, VRPN]
SINGLE_BYTE_REPLIES: dict[int, str] = {
    ord("H"): "ping",  # to R (reset to a known state / ping)
    ord("Z"): "bias-zeroed",  # to z<x>, after the averaging finishes
    ord("C"): "scaled-mode",  # to c
}

# Version reply to ``v``: ASCII up to '$' (VRPN, RGA300CA; UNCONFIRMED elsewhere).
# VRPN's reset reads 0xFF just before the text, so a leading 0xFF is accepted.
VERSION_TERMINATOR = ord("$")
VERSION_PREFIX = 0xFF

# Conversions [VG700M App. B; drivers use 2^15 where the manual says 2^15 - 1]
TEMPERATURE_COUNTS_PER_VOLT = 4096 / 5
TEMPERATURE_OFFSET_V = 1.375
TEMPERATURE_DEGC_PER_V = 44.44
FULL_SCALE_FACTOR = 1.5  # rate and accel words span 1.5 x the nominal range
TIMER_MODULUS = 1 << 16
