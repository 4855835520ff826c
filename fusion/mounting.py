"""Sensor mounting: the rotation from a sensor's axes into the body frame (forward-right-down)."""

from __future__ import annotations

import math

Rotation = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def rotation_rpy(roll: float, pitch: float, yaw: float) -> Rotation:
    """Direction cosines C (rows) with ``v_body = C v_sensor`` for a Z-Y-X (yaw, then
    pitch, then roll) rotation of the sensor relative to the body; angles in rad."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )


def rotation_rpy_deg(angles_deg: tuple[float, ...]) -> Rotation:
    roll, pitch, yaw = (math.radians(a) for a in angles_deg)
    return rotation_rpy(roll, pitch, yaw)
