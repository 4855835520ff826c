"""Honeywell HMR3300 ASCII output, as the datasheet states it (p. 6, Operational Commands).

======================  =========================================  =====  ======================
mode                    sentence                                   rate   example
======================  =========================================  =====  ======================
``*H`` heading          ``Heading, Pitch, Roll<cr><lf>`` (deg,     8 Hz   ``123.4, 18.6, -0.5``
(factory default)       0.1 resolution)
``*M`` magnetometer     ``MagX, MagY, MagZ<cr><lf>`` (signed       8 Hz   ``1256, -234, -1894``
                        counts, user offsets applied)
invalid command         ``#I<cr><lf>``
power-up                one line: model number and firmware               format UNCONFIRMED
                        revision
======================  =========================================  =====  ======================

The heading-mode field order is H, P, R per the datasheet and the HMRlib
parser; the iLab driver reads H, R, P, so the order is an option.
Heading lines are told from magnetometer lines by the decimal point (0.1 deg
resolution vs integer counts).  There is no start marker and no checksum:
a line is believed when its tail matches one of these patterns exactly.
"""

from __future__ import annotations

import re

# A number must not continue to the left (so "x12.5, ..." yields "12.5, ...").
_NOT_A_NUMBER_BEFORE = rb"(?<![0-9.+-])"
_DECIMAL = rb"([-+]?[0-9]+\.[0-9]+)"
_INTEGER = rb"([-+]?[0-9]+)"
_SEP = rb" *, *"

HEADING_LINE = re.compile(
    _NOT_A_NUMBER_BEFORE + _DECIMAL + _SEP + _DECIMAL + _SEP + _DECIMAL + rb" *\Z"
)
MAGNETIC_LINE = re.compile(
    _NOT_A_NUMBER_BEFORE + _INTEGER + _SEP + _INTEGER + _SEP + _INTEGER + rb" *\Z"
)
INVALID_COMMAND = b"#I"
BANNER_MARK = b"HMR"  # the power-up line names the model (HMR3200 / HMR3300)

LINE_END = b"\r\n"
MAX_LINE = 128  # longer runs without a line feed are cut from the front
RATE_HZ = 8

FIELDS = ("heading", "pitch", "roll")
HEADING_RANGE_DEG = (0.0, 360.0)
TILT_LIMIT_DEG = 90.0  # beyond this a pitch/roll value is not an angle (spec: +-60 tilt range)
