"""Foxglove well-known messages built from records, so the Foxglove app shows them as is.

Foxglove's 3-D panel is z-up, so the local pose is given in an east-north-up
frame ``local_enu`` (origin = the filter's origin fix) with the vehicle as
``base_link``; the filter itself works in north-east-down.
"""

from __future__ import annotations

import math
import operator
import struct

from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.Log_pb2 import Log

from drivers.records import GpsFix, TruthState
from fusion.pose import Integrity, Pose

LOCAL_FRAME = "local_enu"
VEHICLE_FRAME = "base_link"

# Python logging level numbers -> foxglove.Log.Level
_LOG_LEVELS = ((50, Log.FATAL), (40, Log.ERROR), (30, Log.WARNING), (20, Log.INFO), (10, Log.DEBUG))


def _enu_yaw_quaternion(heading_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the body yaw in ENU: heading is clockwise from north, ENU yaw
    counter-clockwise from east."""
    yaw = math.pi / 2 - heading_rad
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


# -- the messages serialized directly ---------------------------------------------------
#
# The writer makes three views per pose and one per truth state or fix; building a
# protobuf object for each cost more than encoding the few fields by hand.  These
# functions return exactly the ``SerializeToString()`` of the protobuf objects that
# tests/recorder/views_reference.py builds (protobuf writes fields in field-number
# order, leaves out implicit-presence fields that hold +0.0, 0 or "", keeps -0.0 and
# NaN), and compute the values in the same order, so a bad value fails with the same
# error; tests/recorder/test_views.py checks both against the objects.

_DOUBLE = struct.Struct("<d")
_COVARIANCE = struct.Struct("<9d")
_ZERO_DOUBLE = bytes(8)
_UINT64_MASK = (1 << 64) - 1
_INT64_MIN, _INT64_MAX = -(1 << 63), (1 << 63) - 1


def _varint(value: int) -> bytes:
    """Protobuf varint; negatives as their 64-bit two's complement (int64 fields)."""
    if 0 <= value < 0x80:
        return bytes((value,))
    value &= _UINT64_MASK
    groups = []
    while value > 0x7F:
        groups.append(value & 0x7F | 0x80)
        value >>= 7
    groups.append(value)
    return bytes(groups)


def _delimited(tag: bytes, body: bytes) -> bytes:
    return tag + _varint(len(body)) + body


def _double(tag: bytes, value: float) -> bytes:
    """An implicit-presence double field: absent when it is +0.0."""
    packed = _DOUBLE.pack(value)
    return b"" if packed == _ZERO_DOUBLE else tag + packed


def _timestamp(time_ns: int) -> bytes:
    """The body of the google.protobuf.Timestamp (seconds, nanos) = divmod(time_ns, 1e9)."""
    seconds, nanos = divmod(operator.index(time_ns), 1_000_000_000)
    if not _INT64_MIN <= seconds <= _INT64_MAX:
        raise ValueError(f"Value out of range: {seconds}")  # protobuf's error
    body = b"\x08" + _varint(seconds) if seconds else b""
    return body + b"\x10" + _varint(nanos) if nanos else body


# LocationFix: latitude 1, longitude 2, altitude 3, position_covariance 4 (packed),
# position_covariance_type 5, timestamp 6, frame_id 7, heading 10
_COVARIANCE_HEAD = b"\x22\x48"  # 9 doubles, 72 bytes
_NO_COVARIANCE = _COVARIANCE_HEAD + _COVARIANCE.pack(*[0.0] * 9)
_DIAGONAL_KNOWN = b"\x28" + _varint(LocationFix.DIAGONAL_KNOWN)


def _location_bytes(
    latitude: float,
    longitude: float,
    altitude: float,
    *,
    covariance: bytes,
    timestamp: bytes,
    frame_field: bytes,
    heading: float | None,
    integrity: bytes = b"",
) -> bytes:
    return b"".join(
        (
            _double(b"\x09", latitude),
            _double(b"\x11", longitude),
            _double(b"\x19", altitude),
            covariance,
            _delimited(b"\x32", timestamp),
            frame_field,
            integrity,
            b"" if heading is None else b"\x51" + _DOUBLE.pack(heading),
        )
    )


def _covariance(sigma_e_m: float | None, sigma_n_m: float | None) -> bytes:
    """position_covariance (ENU, row-major, the vertical unknown: 0) and its type."""
    if sigma_e_m is None or sigma_n_m is None:
        return _NO_COVARIANCE
    values = _COVARIANCE.pack(sigma_e_m**2, 0, 0, 0, sigma_n_m**2, 0, 0, 0, 0)
    return _COVARIANCE_HEAD + values + _DIAGONAL_KNOWN


def gps_location_bytes(fix: GpsFix, time_ns: int, frame_id: str) -> bytes | None:
    """A GPS fix as a serialized LocationFix in ``frame_id``, or None when it has no position."""
    if fix.lat_rad is None or fix.lon_rad is None:
        return None
    latitude, longitude = math.degrees(fix.lat_rad), math.degrees(fix.lon_rad)
    frame_field = _delimited(b"\x3a", frame_id.encode()) if frame_id else b""
    timestamp = _timestamp(time_ns)
    return _location_bytes(
        latitude,
        longitude,
        fix.alt_m if fix.alt_m is not None else 0.0,
        covariance=_covariance(fix.sigma_e_m, fix.sigma_n_m),
        timestamp=timestamp,
        frame_field=frame_field,
        heading=None,
    )


_TRUTH_FRAME_FIELD = _delimited(b"\x3a", b"truth")


def truth_location_bytes(truth: TruthState) -> bytes:
    """A truth state as a serialized LocationFix in the frame ``truth``."""
    latitude, longitude = math.degrees(truth.lat_rad), math.degrees(truth.lon_rad)
    return _location_bytes(
        latitude,
        longitude,
        truth.alt_m if truth.alt_m is not None else 0.0,
        covariance=_NO_COVARIANCE,
        timestamp=_timestamp(truth.time_ns),
        frame_field=_TRUTH_FRAME_FIELD,
        heading=truth.heading_rad,
    )


_VEHICLE_FRAME_FIELD = _delimited(b"\x3a", VEHICLE_FRAME.encode())
_LOCAL_FRAME_FIELD = _delimited(b"\x12", LOCAL_FRAME.encode())  # field 2 of both below
_CHILD_FRAME_FIELD = _delimited(b"\x1a", VEHICLE_FRAME.encode())


# a pose's integrity on the Map panel: a colour (field 8) unless ok, and the state as the
# metadata pair "integrity" (field 9) that the panel's tooltip lists
INTEGRITY_COLORS: dict[Integrity, tuple[float, float, float, float]] = {
    Integrity.COASTING: (1.0, 0.8, 0.0, 1.0),
    Integrity.DEGRADED: (1.0, 0.5, 0.0, 1.0),
    Integrity.RESET: (0.0, 0.5, 1.0, 1.0),
    Integrity.INVALID: (1.0, 0.0, 0.0, 1.0),
}


def _integrity_fields(integrity: Integrity) -> bytes:
    rgba = INTEGRITY_COLORS.get(integrity)
    color = b"" if rgba is None else _delimited(b"\x42", b"".join(
        _double(tag, v) for tag, v in zip((b"\x09", b"\x11", b"\x19", b"\x21"), rgba, strict=True)
    ))  # fmt: skip
    pair = _delimited(b"\x0a", b"integrity") + _delimited(b"\x12", integrity.value.encode())
    return color + _delimited(b"\x4a", pair)


_INTEGRITY_FIELDS = {integrity: _integrity_fields(integrity) for integrity in Integrity}


def pose_location_bytes(pose: Pose) -> bytes:
    """A pose as a serialized LocationFix of the vehicle, with its heading."""
    latitude, longitude = math.degrees(pose.lat_rad), math.degrees(pose.lon_rad)
    timestamp = _timestamp(pose.time_ns)
    return _location_bytes(
        latitude,
        longitude,
        0.0,
        covariance=_covariance(pose.sigma_east_m, pose.sigma_north_m),
        timestamp=timestamp,
        frame_field=_VEHICLE_FRAME_FIELD,
        heading=pose.heading_rad,
        integrity=_INTEGRITY_FIELDS[pose.integrity],
    )


def pose_frame_bytes(pose: Pose) -> tuple[bytes, bytes]:
    """A pose as a serialized PoseInFrame (in ``local_enu``) and FrameTransform
    (``local_enu`` -> ``base_link``); they share their timestamp, position and orientation."""
    # PoseInFrame: timestamp 1, frame_id 2, pose 3 (position 1, orientation 2);
    # FrameTransform: timestamp 1, parent 2, child 3, translation 4, rotation 5;
    # Vector3: x 1, y 2, z 3 (0: absent); Quaternion: x 1, y 2 (0: absent), z 3, w 4
    timestamp = _timestamp(pose.time_ns)
    position = _double(b"\x09", pose.east_m) + _double(b"\x11", pose.north_m)
    _, _, qz, qw = _enu_yaw_quaternion(pose.heading_rad)
    orientation = _double(b"\x19", qz) + _double(b"\x21", qw)
    stamped = _delimited(b"\x0a", timestamp) + _LOCAL_FRAME_FIELD
    body = _delimited(b"\x0a", position) + _delimited(b"\x12", orientation)
    in_frame = stamped + _delimited(b"\x1a", body)
    transform = (
        stamped
        + _CHILD_FRAME_FIELD
        + _delimited(b"\x22", position)
        + _delimited(b"\x2a", orientation)
    )
    return in_frame, transform


def log_message(level: int, name: str, message: str, time_ns: int) -> Log:
    """``level`` is a Python logging level number (logging.INFO, ...)."""
    fox_level = next((fl for lv, fl in _LOG_LEVELS if level >= lv), Log.UNKNOWN)
    msg = Log(level=fox_level, name=name, message=message)
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(time_ns, 1_000_000_000)
    return msg


def log_level_number(fox_level: int) -> int:
    """foxglove.Log.Level -> Python logging level number (0 for UNKNOWN)."""
    return next((lv for lv, fl in _LOG_LEVELS if fl == fox_level), 0)
