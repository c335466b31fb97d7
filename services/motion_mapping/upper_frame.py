"""The frame the arms and the head are read in: the person's upper torso, lower torso, or between.

GA-LVVJ (seed 2 eqs. 2-14) reads each arm in the side's upper-torso frame (V12, V25) and the head
in the frame of both shoulders, so the angles reproduce the arms *relative to the chest*. The NAO
has no spine: one rigid torso carries its hips and shoulders, and the balancer turns it to the
person's lower-torso (pelvis) tilt (torso.py). When the person's chest twists or bends against the
pelvis (the angle between the two frames: median 34 degrees in the dance_a clip, 36 in kick, 20 in
punch, 3.6 in walk), arms mapped relative to the chest point
elsewhere than the person's as seen from the ground, which the whole-body-focused similarity (WBF,
seed 2 §6.1: links in the ground-standing hip frame) counts against the robot, while the
local-link one (LLF, §6.2: each link in its mother link's frame) is what GA-LVVJ maximises.

``reframe_upper`` gives the mapper a virtual skeleton whose upper-torso points (SpineMid and both
shoulders, turned about SpineShoulder) are rigid with a frame ``blend`` of the way from the lower
torso's frame to the upper torso's, the arms' link vectors unchanged (elbows, wrists, hands moved
with their shoulders). GA-LVVJ on it reads the arms and the head in that frame: ``blend`` 1 is the
seed's mapping (the points unchanged), 0 reads them in the lower torso's frame, so on a NAO whose
torso follows the person's pelvis the arms point where the person's do. The legs are read from
the real points in any case (eqs. 15-23 already use the lower torso).

Frames (columns X forward, Y left, Z up the spine): upper torso X = (ShoulderRight -> ShoulderLeft) x
V12, Z = V12 (head_hands.torso_axes); lower torso X = (HipRight -> HipLeft) x V01, Z = V01 (the
evaluation's and torso.py's lower-torso frame). The blend is the rotation from the lower to the
upper frame scaled along its own axis (Rodrigues, a geodesic: 0.5 is the half-way rotation).
No library is used for this: scipy's Rotation costs more than the mapping itself per frame. The
numpy version (``reframe_upper``) works on a whole recording; the streaming path has the same
equations on Python floats (``reframe_upper_frame``), since numpy's per-call overhead on 3x3
matrices made a frame's mapping cost ~620 us instead of the seed's ~220 us.
"""

from __future__ import annotations

import math

import numpy as np

from services.motion_mapping.head_hands import torso_axes
from shared.skeleton import JOINT_INDEX as J

_SB, _SM, _SS = J["SpineBase"], J["SpineMid"], J["SpineShoulder"]
_HL, _HR, _SL, _SR = J["HipLeft"], J["HipRight"], J["ShoulderLeft"], J["ShoulderRight"]
#: points turned with the upper torso about SpineShoulder
_TURNED = (_SM, _SL, _SR)
#: points carried along with each shoulder (their link vectors are kept)
_ARM_POINTS = {
    _SL: tuple(J[n + "Left"] for n in ("Elbow", "Wrist", "Hand", "HandTip", "Thumb")),
    _SR: tuple(J[n + "Right"] for n in ("Elbow", "Wrist", "Hand", "HandTip", "Thumb")),
}


def _unit(v: np.ndarray) -> np.ndarray:
    """v / |v|; a (near) zero vector gives zeros, and a frame built from it a zero determinant."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-9, v / np.maximum(n, 1e-300), 0.0)


def _frame(left: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation whose columns are X = left x Z, Y = Z x X, Z (unit)."""
    z = _unit(z)
    x = _unit(np.cross(left, z))
    return np.stack([x, np.cross(z, x), z], axis=-1)


def upper_torso_frame(points: np.ndarray) -> np.ndarray:
    """(..., 3, 3) columns X, Y, Z of the upper torso of (..., 25, 3) points (head_hands.torso_axes)."""
    return np.stack(torso_axes(points), axis=-1)


def lower_torso_frame(points: np.ndarray) -> np.ndarray:
    """(..., 3, 3) columns X, Y, Z of the lower torso of (..., 25, 3) points."""
    return _frame(points[..., _HL, :] - points[..., _HR, :], points[..., _SM, :] - points[..., _SB, :])


def _power(r: np.ndarray, t: float) -> np.ndarray:
    """(..., 3, 3) the rotation r turned by t of its angle about its own axis (r ** t)."""
    cos = np.clip(0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    angle = np.arccos(cos)
    skew = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], axis=-1)
    sin = np.sin(angle)
    # the axis from the skew part; at angle ~ 0 any axis will do (the rotation is ~ identity). At ~ pi
    # the skew part vanishes too and the axis is lost: a chest turned half round against the pelvis
    # is not a human pose (the four clips stay within 44 degrees)
    axis = np.where((sin > 1e-9)[..., None], skew / np.maximum(2.0 * sin, 1e-300)[..., None], np.array([0.0, 0.0, 1.0]))
    axis = _unit(axis)
    a = t * angle
    k = np.zeros(axis.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -axis[..., 2], axis[..., 1], -axis[..., 0]
    k[..., 1, 0], k[..., 2, 0], k[..., 2, 1] = axis[..., 2], -axis[..., 1], axis[..., 0]
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + np.sin(a)[..., None, None] * k + (1.0 - np.cos(a))[..., None, None] * (k @ k)


def reframe_upper(points: np.ndarray, blend: float) -> np.ndarray:
    """(..., 25, 3) points whose upper torso is rigid with the frame ``blend`` of the way from the
    lower torso's frame (0) to the upper torso's (1); arm link vectors and everything else unchanged.

    Raises:
        ValueError: when ``blend`` is outside [0, 1] or the points are not (..., 25, 3).
    """
    points = np.asarray(points, dtype=float)
    if not 0.0 <= blend <= 1.0:
        raise ValueError(f"blend must lie in [0, 1], got {blend}")
    if points.ndim < 2 or points.shape[-2:] != (25, 3):
        raise ValueError(f"points must be (..., 25, 3) Kinect points, got {points.shape}")
    if blend == 1.0:
        return points
    upper, lower = upper_torso_frame(points), lower_torso_frame(points)
    # a degenerate torso (points on top of each other, a hip line along the spine) has no frame:
    # its arms come out NaN, which the mapper holds like any chain with a missing point
    ok = np.isfinite(upper).all(axis=(-2, -1)) & np.isfinite(lower).all(axis=(-2, -1))
    ok &= (np.abs(np.linalg.det(upper)) > 0.5) & (np.abs(np.linalg.det(lower)) > 0.5)
    relative = np.swapaxes(lower, -1, -2) @ upper  # the upper torso in the lower torso's frame
    target = lower @ _power(relative, blend)
    turn = target @ np.swapaxes(upper, -1, -2)  # world rotation taking the upper frame onto the target
    out = points.copy()
    pivot = points[..., _SS:_SS + 1, :]
    idx = list(_TURNED)
    out[..., idx, :] = np.einsum("...ij,...kj->...ki", turn, points[..., idx, :] - pivot) + pivot
    for shoulder, carried in _ARM_POINTS.items():
        shift = out[..., shoulder:shoulder + 1, :] - points[..., shoulder:shoulder + 1, :]
        out[..., list(carried), :] = points[..., list(carried), :] + shift
    moved = list(_TURNED) + [i for c in _ARM_POINTS.values() for i in c]
    out[..., moved, :] = np.where(ok[..., None, None], out[..., moved, :], np.nan)
    return out


# -- the streaming path: one frame on Python floats (numpy's per-call cost on 3x3 matrices is ~10x the arithmetic)
def _sub3(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _cross3(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit3(v):
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n) if n > 1e-9 else None


def _frame3(left, z):
    """Columns X, Y, Z as three tuples, or None when degenerate."""
    z = _unit3(z)
    x = _unit3(_cross3(left, z)) if z is not None else None
    return None if x is None else (x, _cross3(z, x), z)


def _matvec(cols, v):
    """sum_j v_j cols[j]: the matrix with these columns times v."""
    return tuple(cols[0][i] * v[0] + cols[1][i] * v[1] + cols[2][i] * v[2] for i in range(3))


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def reframe_upper_frame(P, blend: float):
    """``reframe_upper`` of one frame: ``P`` a (25, 3) nested list; returns a new nested list (NaN
    in the moved points when a torso frame is degenerate). Same equations, Python floats."""
    if blend == 1.0:
        return P
    upper = _frame3(_sub3(P[_SL], P[_SR]), _sub3(P[_SS], P[_SM]))
    lower = _frame3(_sub3(P[_HL], P[_HR]), _sub3(P[_SM], P[_SB]))
    out = [list(p) for p in P]
    moved = list(_TURNED) + [i for c in _ARM_POINTS.values() for i in c]
    if upper is None or lower is None:
        for i in moved:
            out[i] = [math.nan, math.nan, math.nan]
        return out
    # relative = lower^T upper: entry (i, j) = lower_i . upper_j
    r = [[_dot3(lower[i], upper[j]) for j in range(3)] for i in range(3)]
    cos = max(-1.0, min(1.0, 0.5 * (r[0][0] + r[1][1] + r[2][2] - 1.0)))
    angle = math.acos(cos)
    axis = (r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1])
    axis = _unit3(axis) if math.sin(angle) > 1e-9 else None
    if axis is None:
        axis = (0.0, 0.0, 1.0)
    a = blend * angle
    s, c1 = math.sin(a), 1.0 - math.cos(a)
    # target frame columns: lower @ Rodrigues(axis, a), i.e. each lower-frame axis image in the world
    w = _matvec(lower, axis)  # the axis in the world
    ex = []
    for k in range(3):
        e = lower[k]  # lower @ e_k turned about w by a
        d = _dot3(w, e)
        cr = _cross3(w, e)
        ex.append(tuple(e[i] * (1.0 - c1) + s * cr[i] + c1 * d * w[i] for i in range(3)))
    # turn = target @ upper^T: v -> target @ (upper^T v)
    pivot = P[_SS]
    for i in _TURNED:
        rel = _sub3(P[i], pivot)
        comps = (_dot3(upper[0], rel), _dot3(upper[1], rel), _dot3(upper[2], rel))
        v = _matvec(ex, comps)
        out[i] = [pivot[0] + v[0], pivot[1] + v[1], pivot[2] + v[2]]
    for shoulder, carried in _ARM_POINTS.items():
        shift = _sub3(out[shoulder], P[shoulder])
        for i in carried:
            out[i] = [P[i][0] + shift[0], P[i][1] + shift[1], P[i][2] + shift[2]]
    return out
