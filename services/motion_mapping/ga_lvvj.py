"""GA-LVVJ (seed 2 §3.2, eqs. 1-23): NAO arm and leg angles from Kinect link vectors, one frame or many.

Seed point numbers (Fig. 2) -> Kinect v2 names, read off the equations' use of them (0, 1, 2,
5, 11, 17, 21 are the torso; 5-6-7 the left arm; 17-18-19 the left leg; 17 -> 21 the hip line):

    0 SpineBase  1 SpineMid  2 SpineShoulder  3 Neck  4 Head
    5 ShoulderLeft  6 ElbowLeft  7 WristLeft  8 HandLeft  9 HandTipLeft  10 ThumbLeft
    11 ShoulderRight ... 16 ThumbRight   17 HipLeft  18 KneeLeft  19 AnkleLeft  20 FootLeft
    21 HipRight ... 24 FootRight

The left side follows the equations, each ``arccos`` + sign rule written as the equal ``atan2``
(better conditioned, and the same code then runs on Python floats and on numpy arrays):

* Left upper torso frame (eqs. 2-3): X = N125 = V25 x V12, Y = R_LUT = V12 x N125, Z = V12.
  With u = V56 in it: ShoulderRoll = asin(u_y) (eq. 7); ShoulderPitch = atan2(-u_z, u_x): the
  angle between N125 and u's projection on X-Z, negative when u points above the X-Y plane
  (eq. 6). Eq. 4 as printed dots V12 with R x V56, which measures that angle from -N125
  (pi - |pitch|); the text's definition is used.
* Left upper arm frame (eq. 9): X = N256 = V25 x V65, Y = R_LUA = V65 x N256, Z = V65. With
  l = V67 in it: ElbowYaw = atan2(-l_x, -l_y), and per eq. 13's third case ElbowYaw - 2 pi when
  it exceeds pi/2 (the cut sits at "forearm pointing back"). ElbowRoll = -(angle between V56
  and V67): eq. 14 gives the magnitude; NAO's LElbowRoll is negative when bent, the sign for
  which eqs. 10-13 hold.
* Left lower torso frame (eqs. 15-16): X = N0-1-17 = V0-17 x V01, Y = R_LLT, Z = V01. With t =
  V17-18: HipRoll = atan2(t_y, -t_z) (eqs. 17-19), HipPitch = asin(-t_x) (eq. 20). KneePitch =
  angle between V17-18 and V18-19 (eq. 23, >= 0).

Right side, derived by mirroring: NAO's right joints have the left's axes and mirrored ranges,
so for the sagittal reflection M = diag(1, -1, 1): M Ry(a) M = Ry(a), M Rz(a) M = Rz(-a),
M Rx(a) M = Rx(-a). A right pose is the mirror of the left pose with angles (pitch, roll, yaw,
roll_elbow) -> (pitch, -roll, -yaw, -roll_elbow), legs (roll, pitch, knee) -> (-roll, pitch,
knee). Mirroring the skeleton (any reflection: the formulas only use dots and crosses, so they
are invariant under rotations) leaves dots unchanged and turns a x b into -M(a x b); so the left
formulas on the right-side points with every cross product negated give the mirrored left
angles, and the sign flips above give NAO's right angles.

Angles beyond a joint's limit get the limit (§3.2, last paragraph).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

ARM_L = ("LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll")
ARM_R = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")
LEG_L = ("LHipRoll", "LHipPitch", "LKneePitch")
LEG_R = ("RHipRoll", "RHipPitch", "RKneePitch")
#: output order of every GA-LVVJ function
JOINTS: tuple[str, ...] = ARM_L + ARM_R + LEG_L + LEG_R
#: chain -> (slice of JOINTS, Kinect points the chain reads)
CHAINS: dict[str, tuple[slice, tuple[str, ...]]] = {
    "left_arm": (slice(0, 4), ("SpineMid", "SpineShoulder", "ShoulderLeft", "ElbowLeft", "WristLeft")),
    "right_arm": (slice(4, 8), ("SpineMid", "SpineShoulder", "ShoulderRight", "ElbowRight", "WristRight")),
    "left_leg": (slice(8, 11), ("SpineBase", "SpineMid", "HipLeft", "KneeLeft", "AnkleLeft")),
    "right_leg": (slice(11, 14), ("SpineBase", "SpineMid", "HipRight", "KneeRight", "AnkleRight")),
}
# Kinect indices (shared.skeleton.KINECT_JOINTS order)
_SB, _SM, _SS = 0, 1, 20
_SHL, _ELL, _WRL, _SHR, _ELR, _WRR = 4, 5, 6, 8, 9, 10
_HIL, _KNL, _ANL, _HIR, _KNR, _ANR = 12, 13, 14, 16, 17, 18
_TINY = 1e-150  # products of two floors stay above zero
_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi

_SCALAR = SimpleNamespace(atan2=math.atan2, sqrt=math.sqrt, hypot=math.hypot, maximum=max, copysign=math.copysign)
_ARRAY = SimpleNamespace(atan2=np.arctan2, sqrt=np.sqrt, hypot=np.hypot, maximum=np.maximum, copysign=np.copysign)


@dataclass(frozen=True)
class GaLvvjSettings:
    """Options of the mapping.

    Attributes:
        elbow_yaw_wrap: apply eq. 13's third case (ElbowYaw in (pi/2, pi] -> ElbowYaw - 2 pi).
        fold_hip: when the thigh points above the lower torso's X-Y plane (a high kick), use the
            equal pose (HipRoll -/+ pi, -pi - HipPitch), whose roll lies in [-pi/2, pi/2]: eqs.
            17-19 give |HipRoll| up to pi there, which the NAO's limit then clamps to a sideways
            leg; folded, the clamp keeps the thigh forward. Off = the seed's equations.
    """

    elbow_yaw_wrap: bool = True
    fold_hip: bool = False


def _arm(P, s_i, e_i, w_i, sgn, wrap, xp):
    """Left-arm equations on points ``P[i] = (x, y, z)``; ``sgn`` = -1 mirrors every cross product."""
    smx, smy, smz = P[_SM]
    ssx, ssy, ssz = P[_SS]
    sx, sy, sz = P[s_i]
    ex, ey, ez = P[e_i]
    wx, wy, wz = P[w_i]
    ax, ay, az = ssx - smx, ssy - smy, ssz - smz  # V12
    bx, by, bz = sx - ssx, sy - ssy, sz - ssz  # V25
    ux, uy, uz = ex - sx, ey - sy, ez - sz  # V56
    lx, ly, lz = wx - ex, wy - ey, wz - ez  # V67
    # N125 = V25 x V12 (eq. 2), R_LUT = V12 x N125 (eq. 3)
    nx, ny, nz = sgn * (by * az - bz * ay), sgn * (bz * ax - bx * az), sgn * (bx * ay - by * ax)
    rx, ry, rz = sgn * (ay * nz - az * ny), sgn * (az * nx - ax * nz), sgn * (ax * ny - ay * nx)
    a_n = xp.maximum(xp.sqrt(ax * ax + ay * ay + az * az), _TINY)
    n_n = xp.maximum(xp.sqrt(nx * nx + ny * ny + nz * nz), _TINY)
    cx = (ux * nx + uy * ny + uz * nz) / n_n
    cy = (ux * rx + uy * ry + uz * rz) / (n_n * a_n)
    cz = (ux * ax + uy * ay + uz * az) / a_n
    pitch = xp.atan2(-cz, cx)
    roll = xp.atan2(cy, xp.hypot(cx, cz))
    # N256 = V25 x V65 = -(V25 x V56) (eq. 1), R_LUA = V65 x N256 (eq. 9), Z = V65
    mx, my, mz = -sgn * (by * uz - bz * uy), -sgn * (bz * ux - bx * uz), -sgn * (bx * uy - by * ux)
    qx, qy, qz = -sgn * (uy * mz - uz * my), -sgn * (uz * mx - ux * mz), -sgn * (ux * my - uy * mx)
    u_n = xp.maximum(xp.sqrt(ux * ux + uy * uy + uz * uz), _TINY)
    m_n = xp.maximum(xp.sqrt(mx * mx + my * my + mz * mz), _TINY)
    dx = (lx * mx + ly * my + lz * mz) / m_n
    dy = (lx * qx + ly * qy + lz * qz) / (m_n * u_n)
    dz = -(lx * ux + ly * uy + lz * uz) / u_n
    yaw = xp.atan2(-dx, -dy)
    if wrap:
        yaw = yaw - _TWO_PI * (yaw > _HALF_PI)
    elbow = -xp.atan2(xp.hypot(dx, dy), -dz)
    return pitch, roll, yaw, elbow


def _leg(P, h_i, k_i, a_i, sgn, fold, xp):
    """Left-leg equations on points ``P[i] = (x, y, z)``; ``sgn`` = -1 mirrors every cross product."""
    bx0, by0, bz0 = P[_SB]
    mx0, my0, mz0 = P[_SM]
    hx, hy, hz = P[h_i]
    kx, ky, kz = P[k_i]
    ax_, ay_, az_ = P[a_i]
    vx, vy, vz = mx0 - bx0, my0 - by0, mz0 - bz0  # V01
    gx, gy, gz = hx - bx0, hy - by0, hz - bz0  # V0-17
    tx, ty, tz = kx - hx, ky - hy, kz - hz  # V17-18
    cx_, cy_, cz_ = ax_ - kx, ay_ - ky, az_ - kz  # V18-19
    # N0-1-17 = V0-17 x V01 (eq. 15), R_LLT = V01 x N (eq. 16)
    nx, ny, nz = sgn * (gy * vz - gz * vy), sgn * (gz * vx - gx * vz), sgn * (gx * vy - gy * vx)
    rx, ry, rz = sgn * (vy * nz - vz * ny), sgn * (vz * nx - vx * nz), sgn * (vx * ny - vy * nx)
    v_n = xp.maximum(xp.sqrt(vx * vx + vy * vy + vz * vz), _TINY)
    n_n = xp.maximum(xp.sqrt(nx * nx + ny * ny + nz * nz), _TINY)
    px = (tx * nx + ty * ny + tz * nz) / n_n
    py = (tx * rx + ty * ry + tz * rz) / (n_n * v_n)
    pz = (tx * vx + ty * vy + tz * vz) / v_n
    f = xp.copysign(1.0, -pz) if fold else 1.0
    roll = xp.atan2(f * py, -f * pz)
    pitch = xp.atan2(-px, f * xp.hypot(py, pz))
    wx, wy, wz = ty * cz_ - tz * cy_, tz * cx_ - tx * cz_, tx * cy_ - ty * cx_
    knee = xp.atan2(xp.sqrt(wx * wx + wy * wy + wz * wz), tx * cx_ + ty * cy_ + tz * cz_)
    return roll, pitch, knee


def _core(P, wrap, fold, xp, A=None):
    """All 14 angles; the arms from the points ``A`` when given (upper_frame.reframe_upper), else from ``P``."""
    A = P if A is None else A
    lp, lr, ly, le = _arm(A, _SHL, _ELL, _WRL, 1.0, wrap, xp)
    rp, rr, ry, re = _arm(A, _SHR, _ELR, _WRR, -1.0, wrap, xp)
    lhr, lhp, lk = _leg(P, _HIL, _KNL, _ANL, 1.0, fold, xp)
    rhr, rhp, rk = _leg(P, _HIR, _KNR, _ANR, -1.0, fold, xp)
    return (lp, lr, ly, le, rp, -rr, -ry, -re, lhr, lhp, lk, -rhr, rhp, rk)


def limits_array(limits: dict[str, tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) arrays in ``JOINTS`` order from a name -> (lo, hi) dict [rad].

    Raises:
        KeyError: naming the GA-LVVJ joints the dict lacks.
    """
    missing = [n for n in JOINTS if n not in limits]
    if missing:
        raise KeyError(f"joint limits lack {missing}; GA-LVVJ needs limits for {list(JOINTS)}")
    return np.array([limits[n][0] for n in JOINTS]), np.array([limits[n][1] for n in JOINTS])


def ga_lvvj_frame(
    positions, limits: tuple[np.ndarray, np.ndarray] | None = None, settings: GaLvvjSettings = GaLvvjSettings(),
    arm_positions=None,
) -> list[float]:
    """GA-LVVJ angles of one frame (streaming path on Python floats).

    Args:
        positions: (25, 3) Kinect camera-frame points [m] (array or nested list).
        limits: (lo, hi) in ``JOINTS`` order [rad] (see ``limits_array``); None = unclamped.
        arm_positions: (25, 3) points the arms are read from instead (upper_frame.reframe_upper).
    Returns:
        14 angles [rad] in ``JOINTS`` order.
    """
    P = positions.tolist() if isinstance(positions, np.ndarray) else positions
    A = arm_positions.tolist() if isinstance(arm_positions, np.ndarray) else arm_positions
    out = _core(P, settings.elbow_yaw_wrap, settings.fold_hip, _SCALAR, A)
    if limits is None:
        return list(out)
    lo, hi = limits
    return [lo_ if v < lo_ else hi_ if v > hi_ else v for v, lo_, hi_ in zip(out, lo.tolist(), hi.tolist())]


def ga_lvvj(
    positions: np.ndarray, limits: tuple[np.ndarray, np.ndarray] | None = None, settings: GaLvvjSettings = GaLvvjSettings(),
    arm_positions: np.ndarray | None = None,
) -> np.ndarray:
    """GA-LVVJ angles of any number of frames at once (vectorised path, same equations).

    Args:
        positions: (..., 25, 3) Kinect camera-frame points [m].
        limits: (lo, hi) in ``JOINTS`` order [rad]; None = unclamped.
        arm_positions: points of the same shape the arms are read from instead (upper_frame.reframe_upper).
    Returns:
        (..., 14) angles [rad] in ``JOINTS`` order.
    Raises:
        ValueError: when ``positions`` is not (..., 25, 3).
    """
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim < 2 or positions.shape[-2:] != (25, 3):
        raise ValueError(f"positions must be (..., 25, 3) Kinect points, got {positions.shape}")
    lead = positions.shape[:-2]
    P = np.ascontiguousarray(np.moveaxis(positions.reshape(-1, 25, 3), 0, -1))  # (25, 3, N)
    A = None
    if arm_positions is not None:
        arm_positions = np.asarray(arm_positions, dtype=np.float64)
        if arm_positions.shape != positions.shape:
            raise ValueError(f"arm_positions must have the shape of positions {positions.shape}, got {arm_positions.shape}")
        A = np.ascontiguousarray(np.moveaxis(arm_positions.reshape(-1, 25, 3), 0, -1))
    out = np.stack(_core(P, settings.elbow_yaw_wrap, settings.fold_hip, _ARRAY, A), axis=-1)
    if limits is not None:
        np.clip(out, limits[0], limits[1], out=out)
    return out.reshape(*lead, len(JOINTS))
