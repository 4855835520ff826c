"""Records -> JSON-ready dicts for users: degrees and ISO 8601 UTC at the edge.

Generic over every dataclass record in :mod:`drivers.records` (and any
other frozen dataclass such as ``fusion.pose.Pose``), by field naming rules:

* ``"class"``: the record type's name;
* ``*_rad`` -> ``*_deg``; ``roll``/``pitch`` (rad) -> ``roll_deg``/``pitch_deg``;
  ``gyro_x/y/z`` (rad/s) -> ``gyro_x_dps`` ...;
* UTC nanosecond fields (``time_utc_ns``, ``utc_ns``, ``time_ns``,
  ``epoch_utc_ns``, ``realtime_ns``) are kept and joined by an ISO 8601 ``Z``
  string without the ``_ns`` suffix (``time_utc``, ``utc``, ``time``, ...);
* the :class:`~drivers.records.Stamp` is flattened (``arrival_ns``,
  ``time_ns``/``time``, ``quality`` by name, ``sigma_ns``);
* integer enums (``FixMode``: 1 none, 2 2-D, 3 3-D, as gpsd) as numbers,
  string enums as their value, other enums by name; bytes as hex;
  non-finite floats as ``null``.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any

from drivers.gpstime import utc_ns_to_iso
from drivers.records import Stamp, TimeQuality

_UTC_NS_FIELDS = frozenset({"time_utc_ns", "utc_ns", "time_ns", "epoch_utc_ns", "realtime_ns"})
_ANGLE_FIELDS = frozenset({"roll", "pitch", "yaw", "heading"})  # radians without a suffix
_RATE_FIELDS = frozenset({"gyro_x", "gyro_y", "gyro_z"})  # rad/s


def record_to_json(record: Any) -> dict[str, Any]:
    """One record (any dataclass) as a JSON-ready dict; see the module docstring."""
    out: dict[str, Any] = {"class": type(record).__name__}
    _fields_into(record, out)
    return out


def _fields_into(obj: Any, out: dict[str, Any]) -> None:
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, Stamp):
            _fields_into(value, out)
        else:
            _put(f.name, value, out)


def _put(name: str, value: Any, out: dict[str, Any]) -> None:
    if name in _UTC_NS_FIELDS:
        out[name] = value
        out[name.removesuffix("_ns")] = None if value is None else iso_utc(value)
    elif name == "quality" and isinstance(value, TimeQuality):
        out[name] = value.name
    elif name.endswith("_rad"):
        out[name.removesuffix("_rad") + "_deg"] = _degrees(value)
    elif name in _ANGLE_FIELDS:
        out[name + "_deg"] = _degrees(value)
    elif name in _RATE_FIELDS:
        out[name + "_dps"] = _degrees(value)
    else:
        out[name] = _value(value)


def iso_utc(utc_ns: int) -> str:
    """ISO 8601 ``Z``, milliseconds unless finer digits are non-zero (gpsd prints ms)."""
    digits = 3 if utc_ns % 1_000_000 == 0 else 9
    return utc_ns_to_iso(utc_ns, digits)


def _degrees(value: Any) -> float | None:
    if value is None:
        return None
    return _value(math.degrees(value))  # type: ignore[no-any-return]


def _value(value: Any) -> Any:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, enum.Enum):
        if isinstance(value, int):
            return int(value)
        if isinstance(value, str):
            return str(value.value)
        return value.name
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, bytes | bytearray):
        return bytes(value).hex()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        nested: dict[str, Any] = {}
        _fields_into(value, nested)
        return nested
    if isinstance(value, tuple | list):
        return [_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _value(v) for k, v in value.items()}
    return str(value)
