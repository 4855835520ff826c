"""Channel (topic) names of a recording.

Device channels are ``/<port>/<kind>`` where ``<port>`` is the device's name
in the configuration (``imu``, ``gps``, ``compass``); the rest are fixed.
"""

from __future__ import annotations

from drivers.records import (
    ClockStatus,
    CompassReading,
    DeviceReply,
    GpsFix,
    GpsTimeMark,
    ImuSample,
    MagneticField,
    SatelliteView,
)

RAW = "raw"  # /<port>/raw: every chunk exactly as read, with its monotonic arrival time
LOCATION = "location"  # /<port>/location: foxglove.LocationFix view of a GpsFix

# record type -> the <kind> of its decoded channel
RECORD_KINDS: dict[type, str] = {
    ImuSample: "imu",
    GpsFix: "fix",
    SatelliteView: "satellites",
    GpsTimeMark: "time_mark",
    ClockStatus: "receiver_clock",
    CompassReading: "heading",
    MagneticField: "magnetic_field",
    DeviceReply: "reply",
}

PPS = "/pps"
CLOCK = "/clock"  # the timebase's model host monotonic -> UTC
POSE = "/pose"  # fused pose, full fidelity (memsnav.Pose)
POSE_LOCATION = "/pose/location"  # foxglove.LocationFix
POSE_LOCAL = "/pose/local"  # foxglove.PoseInFrame in the local ENU frame
TF = "/tf"  # foxglove.FrameTransform local ENU -> vehicle
TRUTH = "/truth"
TRUTH_LOCATION = "/truth/location"
STATUS = "/status"  # JSON
LOG = "/log"  # foxglove.Log

FIXED = frozenset(
    {PPS, CLOCK, POSE, POSE_LOCATION, POSE_LOCAL, TF, TRUTH, TRUTH_LOCATION, STATUS, LOG}
)
RESERVED_PORTS = frozenset(t.split("/")[1] for t in FIXED)


def raw(port: str) -> str:
    return f"/{port}/{RAW}"


def record(port: str, record_type: type) -> str:
    return f"/{port}/{RECORD_KINDS[record_type]}"


def location(port: str) -> str:
    return f"/{port}/{LOCATION}"


def port_of(topic: str) -> str | None:
    """The device port a channel belongs to, or None for the fixed channels."""
    if topic in FIXED:
        return None
    parts = topic.split("/")
    return parts[1] if len(parts) == 3 and parts[0] == "" else None


def check_port(port: str) -> None:
    if not port or "/" in port or port in RESERVED_PORTS:
        raise ValueError(f"port name {port!r} cannot name a channel (reserved or has '/')")
