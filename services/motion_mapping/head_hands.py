"""Head, wrist-yaw and hand mapping (seed 2 §3.3-3.4; seed 1 §4.6 wrist yaw), one frame or many.

* Head: the Neck -> Head vector in the upper-torso frame (X = (ShoulderRight -> ShoulderLeft)
  x V12, forward; Z = V12, up) gives HeadPitch = atan2(h_x, h_z) (NAO: > 0 looks down). Two
  points cannot show a turn about the neck, so HeadYaw is 0 from points; with a face orientation
  (Kinect face quaternion w, x, y, z in the camera frame, identity = facing the sensor, looking
  along -z) the face's gaze f in the torso frame gives HeadYaw = atan2(f_y, f_x) and HeadPitch =
  atan2(-f_z, |f_xy|).
* Wrist yaw: the thumb (Hand -> Thumb) about the forearm in the forearm frame X = V67, Z = the
  ElbowRoll axis (V67 x V56 for the left: NAO's LElbowRoll < 0), Y = Z x X: LWristYaw =
  atan2(-t_y, t_z), 0 with the thumb along Z. The right side mirrors as in ``ga_lvvj``.
* Hands: Kinect OPEN -> 1 (NAO LHand/RHand open), CLOSED -> 0, anything else keeps the last value.
"""

from __future__ import annotations

import math

import numpy as np

from shared.skeleton import HandState
from shared.skeleton import JOINT_INDEX as J

HAND_OPEN, HAND_CLOSED = 1.0, 0.0
_SM, _SS, _NECK, _HEAD = J["SpineMid"], J["SpineShoulder"], J["Neck"], J["Head"]
_SHL, _ELL, _WRL, _HAL, _THL = (J[n + "Left"] for n in ("Shoulder", "Elbow", "Wrist", "Hand", "Thumb"))
_SHR, _ELR, _WRR, _HAR, _THR = (J[n + "Right"] for n in ("Shoulder", "Elbow", "Wrist", "Hand", "Thumb"))


def _u(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross without its axis bookkeeping (several times faster on one frame)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def torso_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit X (forward), Y (left), Z (up) of the upper torso of (..., 25, 3) points."""
    z = _u(points[..., J["SpineShoulder"], :] - points[..., J["SpineMid"], :])
    across = points[..., J["ShoulderLeft"], :] - points[..., J["ShoulderRight"], :]
    x = _u(_cross(across, z))
    return x, _cross(z, x), z


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, xyz = q[..., :1], q[..., 1:]
    t = 2.0 * _cross(xyz, v)
    return v + w * t + _cross(xyz, t)


def head_angles(points: np.ndarray, face_wxyz: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(HeadYaw, HeadPitch) [rad] of (..., 25, 3) points, from the face orientation when given (..., 4)."""
    x, y, z = torso_axes(points)
    if face_wxyz is not None:
        q = _u(np.asarray(face_wxyz, dtype=float))
        f = _quat_rotate(q, np.broadcast_to(np.array([0.0, 0.0, -1.0]), q.shape[:-1] + (3,)))
        fx, fy, fz = _dot(f, x), _dot(f, y), _dot(f, z)
        return np.arctan2(fy, fx), np.arctan2(-fz, np.hypot(fx, fy))
    h = points[..., J["Head"], :] - points[..., J["Neck"], :]
    return np.zeros(points.shape[:-2]), np.arctan2(_dot(h, x), _dot(h, z))


def wrist_yaw(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(LWristYaw, RWristYaw) [rad] from the hand and thumb points of (..., 25, 3) points."""
    out = []
    for side, sgn in (("Left", 1.0), ("Right", -1.0)):
        u = points[..., J["Elbow" + side], :] - points[..., J["Shoulder" + side], :]
        lx = _u(points[..., J["Wrist" + side], :] - points[..., J["Elbow" + side], :])
        zz = _u(sgn * _cross(lx, u))
        yy = sgn * _cross(zz, lx)
        t = points[..., J["Thumb" + side], :] - points[..., J["Hand" + side], :]
        out.append(sgn * np.arctan2(-_dot(t, yy), _dot(t, zz)))
    return out[0], out[1]


def _c(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _d(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _s(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _n(a):
    k = 1.0 / max(math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), 1e-150)
    return (a[0] * k, a[1] * k, a[2] * k)


def head_pitch_wrist_yaw_frame(P) -> tuple[float, float, float]:
    """(HeadPitch, LWristYaw, RWristYaw) [rad] of one frame on Python floats (the streaming path).

    ``P`` is a (25, 3) nested list; the same equations as ``head_angles`` and ``wrist_yaw``.
    """
    z = _n(_s(P[_SS], P[_SM]))
    x = _n(_c(_s(P[_SHL], P[_SHR]), z))
    h = _s(P[_HEAD], P[_NECK])
    out = [math.atan2(_d(h, x), _d(h, z))]
    for s_i, e_i, w_i, h_i, t_i, sgn in ((_SHL, _ELL, _WRL, _HAL, _THL, 1.0), (_SHR, _ELR, _WRR, _HAR, _THR, -1.0)):
        u = _s(P[e_i], P[s_i])
        lx = _n(_s(P[w_i], P[e_i]))
        zz = _n(_c(lx, u))
        zz = (sgn * zz[0], sgn * zz[1], sgn * zz[2])
        yy = _c(zz, lx)
        t = _s(P[t_i], P[h_i])
        out.append(sgn * math.atan2(-sgn * _d(t, yy), _d(t, zz)))
    return out[0], out[1], out[2]


def hand_value(state: int, previous: float) -> float:
    """NAO hand target from a Kinect HandState: open -> 1, closed -> 0, otherwise ``previous``."""
    if state == HandState.OPEN:
        return HAND_OPEN
    if state == HandState.CLOSED:
        return HAND_CLOSED
    return previous


def hand_values(states: np.ndarray, initial: float = HAND_OPEN) -> np.ndarray:
    """(T,) NAO hand targets for (T,) HandStates: open/closed set, other states hold the last value."""
    states = np.asarray(states)
    value = np.where(states == HandState.OPEN, HAND_OPEN, np.where(states == HandState.CLOSED, HAND_CLOSED, np.nan))
    known = ~np.isnan(value)
    idx = np.maximum.accumulate(np.where(known, np.arange(len(states)), -1))
    return np.where(idx >= 0, value[np.maximum(idx, 0)], initial)
