"""CompassReading / MagneticField / DeviceReply -> the line the HMR3300 prints.

Angles at the device's 0.1 deg resolution (heading wrapped to 0.0..359.9),
fields in the configured order, separated as configured (default ``", "``),
ended by CR LF.  Every field is required: the device has no "invalid" token.
"""

from __future__ import annotations

import math

from drivers.hmr3300 import spec
from drivers.hmr3300.options import Hmr3300Options
from drivers.records import CompassReading, DeviceReply, MagneticField, Record


def _deg(value: float | None, name: str) -> float:
    if value is None:
        raise ValueError(f"hmr3300: cannot encode a reading without {name}")
    return math.degrees(value)


def _tenths(deg: float) -> str:
    text = f"{deg:.1f}"
    return "0.0" if text == "-0.0" else text


class Hmr3300Encoder:
    def __init__(self, options: Hmr3300Options) -> None:
        self._order = options.field_order
        self._sep = options.separator

    def encode(self, record: Record) -> bytes:
        if isinstance(record, CompassReading):
            heading = round(_deg(record.heading_rad, "heading") % 360.0, 1) % 360.0
            values = {
                "heading": heading,
                "pitch": _deg(record.pitch_rad, "pitch"),
                "roll": _deg(record.roll_rad, "roll"),
            }
            text = self._sep.join(_tenths(values[name]) for name in self._order)
            return text.encode("ascii") + spec.LINE_END
        if isinstance(record, MagneticField):
            text = self._sep.join(str(v) for v in (record.x, record.y, record.z))
            return text.encode("ascii") + spec.LINE_END
        if isinstance(record, DeviceReply):
            if record.kind == "invalid-command":
                return spec.INVALID_COMMAND + spec.LINE_END
            if record.kind == "banner":
                line = record.text.encode("ascii")
                if not line.startswith(spec.BANNER_MARK) or b"\n" in line or b"\r" in line:
                    raise ValueError("hmr3300 banner must be one line starting with 'HMR'")
                return line + spec.LINE_END
            raise ValueError(f"hmr3300 has no reply of kind {record.kind!r}")
        raise TypeError(f"hmr3300 cannot encode {type(record).__name__}")
