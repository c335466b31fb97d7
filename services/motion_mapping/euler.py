"""Euler-angle mapping of seed 1 (§4.2, eqs. 3-6, Table 1): the second, selectable mapper.

Seed 1 reads each joint angle as the direction of the child point seen from the parent point,
projected on one coordinate plane of the body (its Fig. 2: X forward, Y left, Z up): for the left
shoulder P and elbow Q, Z = Pz - Qz (drop), X = Qx - Px, Θ1 = atan(X / Z) (pitch, eqs. 3-4);
Y = Qy - Py, Θ2 = atan(Y / Z) (roll, eqs. 5-6), "and so on for all the relevant joints". Here
the body frame is the hip-line base frame (so the person need not face the sensor) and atan2
keeps the quadrant. Conversion to NAO: ShoulderPitch = pi/2 - Θ1 (NAO: 0 = arm forward),
ShoulderRoll = Θ2; the thigh the same way (HipPitch = -Θ1, HipRoll = Θ2); ElbowRoll and
KneePitch are the angle between the two links (negative for NAO's left elbow); ElbowYaw is the
forearm's direction about the upper arm, from the body's -Y (medial) direction. Right side:
Y -> -Y, then NAO's mirrored signs (roll, yaw, elbow roll).

Out of Table 1's range a value is neglected, not clamped: it is not sent, the last sent value
stays, and the joint is reported.
"""

from __future__ import annotations

import math

import numpy as np

from shared.skeleton import JOINT_INDEX as J

#: seed 1 Table 1 [deg]
TABLE1_DEG: dict[str, tuple[float, float]] = {
    "LShoulderPitch": (-119.5, 119.5), "LShoulderRoll": (-18.0, 76.0), "LElbowRoll": (-88.5, -2.0),
    "LElbowYaw": (-119.5, 119.5), "LHipPitch": (-88.00, 27.73), "LHipRoll": (-21.74, 45.29),
    "LKneePitch": (-5.29, 121.04), "LAnklePitch": (-68.15, 52.86), "LAnkleRoll": (-22.79, 44.06),
    "RShoulderPitch": (-119.5, 119.5), "RShoulderRoll": (-76.0, 18.0), "RElbowRoll": (2.0, 88.5),
    "RElbowYaw": (-119.5, 119.5), "RHipPitch": (-88.00, 27.73), "RHipRoll": (-45.29, 21.74),
    "RKneePitch": (-5.90, 121.47), "RAnklePitch": (-67.97, 53.40), "RAnkleRoll": (-44.06, 22.80),
}
TABLE1_RAD: dict[str, tuple[float, float]] = {k: (math.radians(a), math.radians(b)) for k, (a, b) in TABLE1_DEG.items()}
#: output order of ``euler_angles``
JOINTS: tuple[str, ...] = tuple(
    f"{s}{j}" for s in "LR" for j in ("ShoulderPitch", "ShoulderRoll", "ElbowYaw", "ElbowRoll", "HipRoll", "HipPitch", "KneePitch")
)


def _u(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def _angle(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), _dot(a, b))


def euler_angles(points: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(..., 14) raw Euler-mapped NAO angles [rad] in ``JOINTS`` order (nothing neglected yet)."""
    p = np.asarray(points, dtype=float)
    up = np.broadcast_to(_u(np.asarray(up, dtype=float)), p.shape[:-2] + (3,))
    hips = p[..., J["HipLeft"], :] - p[..., J["HipRight"], :]
    ey = _u(hips - _dot(hips, up)[..., None] * up)
    ex = np.cross(ey, up)
    out = []
    for side, sgn in (("Left", 1.0), ("Right", -1.0)):
        def local(a, b):
            v = p[..., J[b], :] - p[..., J[a], :]
            return _dot(v, ex), sgn * _dot(v, ey), _dot(v, up), v

        x, y, z, u = local("Shoulder" + side, "Elbow" + side)
        theta1, theta2 = np.arctan2(x, -z), np.arctan2(y, -z)  # eqs. 3-6 (Z = Pz - Qz = -z)
        fx, fy, fz, lv = local("Elbow" + side, "Wrist" + side)
        elbow = _angle(u, lv)
        un = _u(np.stack([x, y, z], axis=-1))
        f = np.stack([fx, fy, fz], axis=-1)
        ref = _u(np.array([0.0, -1.0, 0.0]) + un[..., 1:2] * un)  # body -Y made perpendicular to the arm
        yaw = np.arctan2(_dot(np.cross(ref, f), un), _dot(ref, f))
        hx, hy, hz, t = local("Hip" + side, "Knee" + side)
        kx, ky, kz, s = local("Knee" + side, "Ankle" + side)
        knee = _angle(t, s)
        hip_pitch, hip_roll = -np.arctan2(hx, -hz), np.arctan2(hy, -hz)
        m = 1.0 if sgn > 0 else -1.0
        out += [math.pi / 2 - theta1, m * theta2, m * yaw, -m * elbow, m * hip_roll, hip_pitch, knee]
    return np.stack(out, axis=-1)


def in_table1(angles: np.ndarray) -> np.ndarray:
    """(..., 14) bool: each ``JOINTS`` value inside seed 1 Table 1's range."""
    lo = np.array([TABLE1_RAD[n][0] for n in JOINTS])
    hi = np.array([TABLE1_RAD[n][1] for n in JOINTS])
    return (angles >= lo) & (angles <= hi)


def neglect_out_of_range(angles: np.ndarray, initial: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Seed 1's rule over (T, 14) frames: an out-of-range value is not sent; the last sent value holds.

    Returns:
        (sent (T, 14) [rad], neglected (T, 14) bool).
    """
    ok = in_table1(angles)
    t = np.arange(angles.shape[0])[:, None]
    idx = np.maximum.accumulate(np.where(ok, t, -1), axis=0)
    cols = np.arange(angles.shape[1])[None, :]
    sent = np.where(idx >= 0, angles[np.maximum(idx, 0), cols], initial[None, :])
    return sent, ~ok
