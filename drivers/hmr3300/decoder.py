"""HMR3300 frames -> CompassReading (rad), MagneticField (counts), DeviceReply.

Magnetic heading as the device reports it: declination is NOT applied here
(calibration/fusion do that).  A value outside its range (heading 0..360,
pitch/roll within +-90 deg) is marked None, never passed on as a number.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from drivers.base import Frame
from drivers.hmr3300 import spec
from drivers.hmr3300.options import Hmr3300Options
from drivers.records import CompassReading, DeviceReply, MagneticField, Record, Stamp


class Hmr3300Decoder:
    def __init__(self, options: Hmr3300Options) -> None:
        order = options.field_order
        self._index = tuple(order.index(name) for name in spec.FIELDS)

    def decode(self, frame: Frame) -> Iterable[Record]:
        stamp = Stamp(frame.arrival_ns)
        if frame.kind == "heading":
            m = spec.HEADING_LINE.search(frame.data)
            if m is None:
                return ()
            values = [float(g) for g in m.groups()]
            ih, ip, ir = self._index
            return (
                CompassReading(stamp, _heading(values[ih]), _tilt(values[ip]), _tilt(values[ir])),
            )
        if frame.kind == "magnetic":
            m = spec.MAGNETIC_LINE.search(frame.data)
            if m is None:
                return ()
            x, y, z = (int(g) for g in m.groups())
            return (MagneticField(stamp, x, y, z),)
        if frame.kind in ("invalid-command", "banner"):
            return (DeviceReply(stamp, "hmr3300", frame.kind, frame.data.decode("ascii")),)
        return ()


def _heading(deg: float) -> float | None:
    lo, hi = spec.HEADING_RANGE_DEG
    if not lo <= deg <= hi:
        return None
    return math.radians(deg % 360.0)


def _tilt(deg: float) -> float | None:
    if abs(deg) > spec.TILT_LIMIT_DEG:
        return None
    return math.radians(deg)
