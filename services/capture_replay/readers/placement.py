"""Put a subject recorded in any lab frame in front of a level Kinect v2: facing it, feet on the floor."""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from shared.errors import RecordingError
from shared.skeleton import JOINT_INDEX

#: Camera-frame unit vectors the subject's forward, up and left axes are sent to: a subject facing
#: the sensor looks along -z; with y up, its left is then -x (x grows to the sensor's left).
_CAMERA_AXES = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]).T


class Placement(BaseModel):
    """Where the virtual sensor stands relative to the subject.

    The sensor is level (no tilt) at ``sensor_height_m`` above the floor, so the floor is the plane
    y = -sensor_height_m in camera coordinates; the subject's mean SpineBase position over the
    recording is put ``distance_m`` in front of the sensor on its optical axis (x = 0).
    """

    model_config = ConfigDict(frozen=True)

    distance_m: float = Field(2.5, ge=0.5, le=4.5, description="mean SpineBase distance from the sensor [m] (Kinect v2 range 0.5-4.5 m)")
    sensor_height_m: float = Field(0.9, ge=0.0, le=2.5, description="sensor height above the floor [m]")


def heading_axes(joints: np.ndarray, up: np.ndarray, source: str) -> np.ndarray:
    """(3, 3) columns forward, up, left of the subject in the source frame, from hips and shoulders.

    The subject's left is the mean over frames of (HipLeft - HipRight) + (ShoulderLeft - ShoulderRight),
    projected on the floor plane; the first frame alone is used when the mean cancels (a subject that
    turns round during the clip).
    """
    lr = (joints[:, JOINT_INDEX["HipLeft"]] - joints[:, JOINT_INDEX["HipRight"]]) + (
        joints[:, JOINT_INDEX["ShoulderLeft"]] - joints[:, JOINT_INDEX["ShoulderRight"]]
    )
    lr = lr - np.outer(lr @ up, up)
    norms = np.linalg.norm(lr, axis=1)
    if not (norms > 1e-6).any():
        raise RecordingError(source, "all frames", "cannot tell the subject's left from right: hips and shoulders coincide")
    unit = lr[norms > 1e-6] / norms[norms > 1e-6, None]
    left = unit.mean(axis=0)
    if np.linalg.norm(left) < 0.3:
        left = unit[0]
    left = left / np.linalg.norm(left)
    forward = np.cross(left, up)
    return np.stack([forward, up, np.cross(up, forward)], axis=1)


def place_facing_sensor(
    joints: np.ndarray, up: np.ndarray, floor_height: float, placement: Placement, source: str
) -> np.ndarray:
    """Rigidly move (T, 25, 3) joints [m] from a source frame into the Kinect camera frame.

    Args:
        joints: Kinect-ordered joint positions in the source (lab) frame [m].
        up: unit vertical of the source frame.
        floor_height: height of the floor along ``up`` in the source frame [m].
        placement: the sensor's pose relative to the subject.
        source: file name for error messages.

    Returns:
        (T, 25, 3) positions in the camera frame [m]: the subject faces the sensor (-z), its floor
        at y = -sensor_height_m, its mean SpineBase at x = 0, z = distance_m.
    """
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    rotation = _CAMERA_AXES @ heading_axes(joints, up, source).T
    cam = joints @ rotation.T
    cam[..., 1] += -placement.sensor_height_m - floor_height
    base = cam[:, JOINT_INDEX["SpineBase"]].mean(axis=0)
    cam[..., 0] -= base[0]
    cam[..., 2] += placement.distance_m - base[2]
    return cam


def dominant_axis(vector: np.ndarray) -> np.ndarray:
    """The signed coordinate axis (unit vector) closest to ``vector``."""
    axis = np.zeros(3)
    k = int(np.argmax(np.abs(vector)))
    axis[k] = np.sign(vector[k]) or 1.0
    return axis
