"""The Foxglove views as protobuf objects: the plain implementation that
:mod:`recorder.views` replaced with direct serialization, kept as the oracle of
its ``*_bytes`` functions (their output is these objects' ``SerializeToString()``)."""

from __future__ import annotations

import math

from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

from drivers.records import GpsFix, TruthState
from fusion.pose import Pose
from recorder.views import INTEGRITY_COLORS, LOCAL_FRAME, VEHICLE_FRAME, _enu_yaw_quaternion


def _set_time(msg: LocationFix | PoseInFrame | FrameTransform, time_ns: int) -> None:
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(time_ns, 1_000_000_000)


def _location(
    time_ns: int,
    frame_id: str,
    *,
    lat_rad: float,
    lon_rad: float,
    alt_m: float | None,
    sigma_e_m: float | None,
    sigma_n_m: float | None,
) -> LocationFix:
    msg = LocationFix(
        frame_id=frame_id,
        latitude=math.degrees(lat_rad),
        longitude=math.degrees(lon_rad),
        altitude=alt_m if alt_m is not None else 0.0,
    )
    _set_time(msg, time_ns)
    if sigma_e_m is not None and sigma_n_m is not None:
        # ENU, row-major; the vertical is not known to us: leave it 0.
        msg.position_covariance.extend([sigma_e_m**2, 0, 0, 0, sigma_n_m**2, 0, 0, 0, 0])
        msg.position_covariance_type = LocationFix.DIAGONAL_KNOWN
    else:
        msg.position_covariance.extend([0.0] * 9)
    return msg


def gps_location(fix: GpsFix, time_ns: int, frame_id: str) -> LocationFix | None:
    """A GPS fix as a LocationFix, or None when it has no position."""
    if fix.lat_rad is None or fix.lon_rad is None:
        return None
    return _location(
        time_ns,
        frame_id,
        lat_rad=fix.lat_rad,
        lon_rad=fix.lon_rad,
        alt_m=fix.alt_m,
        sigma_e_m=fix.sigma_e_m,
        sigma_n_m=fix.sigma_n_m,
    )


def pose_location(pose: Pose) -> LocationFix:
    msg = _location(
        pose.time_ns,
        VEHICLE_FRAME,
        lat_rad=pose.lat_rad,
        lon_rad=pose.lon_rad,
        alt_m=None,
        sigma_e_m=pose.sigma_east_m,
        sigma_n_m=pose.sigma_north_m,
    )
    msg.heading = pose.heading_rad
    rgba = INTEGRITY_COLORS.get(pose.integrity)
    if rgba is not None:
        msg.color.r, msg.color.g, msg.color.b, msg.color.a = rgba
    msg.metadata.add(key="integrity", value=pose.integrity.value)
    return msg


def truth_location(truth: TruthState) -> LocationFix:
    msg = _location(
        truth.time_ns,
        "truth",
        lat_rad=truth.lat_rad,
        lon_rad=truth.lon_rad,
        alt_m=truth.alt_m,
        sigma_e_m=None,
        sigma_n_m=None,
    )
    if truth.heading_rad is not None:
        msg.heading = truth.heading_rad
    return msg


def pose_in_frame(pose: Pose) -> PoseInFrame:
    msg = PoseInFrame(frame_id=LOCAL_FRAME)
    _set_time(msg, pose.time_ns)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = pose.east_m, pose.north_m, 0.0
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = _enu_yaw_quaternion(pose.heading_rad)
    return msg


def frame_transform(pose: Pose) -> FrameTransform:
    msg = FrameTransform(parent_frame_id=LOCAL_FRAME, child_frame_id=VEHICLE_FRAME)
    _set_time(msg, pose.time_ns)
    msg.translation.x, msg.translation.y, msg.translation.z = pose.east_m, pose.north_m, 0.0
    q = msg.rotation
    q.x, q.y, q.z, q.w = _enu_yaw_quaternion(pose.heading_rad)
    return msg
