"""WBF and LLF similarity (seed 2 §6, eqs. 37-41) of a robot pose and a person's skeleton over 10 links.

Both poses are 25 Kinect-ordered points (the robot's from ``nao_links.NaoSkeleton``, turned into
the person's convention with ``nao_links.to_camera`` or any frame whose ``up`` is the same).

* Links (a point -> b point): upper arms (Shoulder->Elbow), lower arms (Elbow->Wrist), thighs
  (Hip->Knee), tibias (Knee->Ankle), torso (SpineBase->SpineShoulder), head (Neck->Head).
* WBF (eqs. 38-39): each link in its own body's base frame, which stands on the ground: Z =
  ``up``, Y = the hip line (HipRight -> HipLeft) made horizontal, X = Y x Z (forward). Putting
  both base frames on each other is the seed's "rotated and translated to coincide".
* LLF (eqs. 40-41): each link in its mother link's frame, built the GA-LVVJ way from the same
  points on both bodies: upper arm in the side's upper-torso frame (N125, R_LUT, V12), lower arm
  in the upper-arm frame (N256, R_LUA, V65), thigh in the lower-torso frame (N0-1-17, R_LLT,
  V01), tibia in the thigh frame (knee axis N0-1-17 x V17-18, V18-17), head in the upper-torso
  frame of both shoulders, torso in the base frame (its mother is the ground).
  Right-side frames use mirrored cross products, the same on both bodies.
* Mapping only (the mapped targets, no robot): ``align_lower_torso`` first gives the robot the
  person's lower-torso orientation, since joint angles alone do not fix it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shared.skeleton import JOINT_INDEX as J

LINKS: tuple[str, ...] = (
    "upper_arm_left", "upper_arm_right", "lower_arm_left", "lower_arm_right", "thigh_left", "thigh_right",
    "tibia_left", "tibia_right", "torso", "head",
)
_LINK_POINTS = (
    ("ShoulderLeft", "ElbowLeft"), ("ShoulderRight", "ElbowRight"), ("ElbowLeft", "WristLeft"),
    ("ElbowRight", "WristRight"), ("HipLeft", "KneeLeft"), ("HipRight", "KneeRight"), ("KneeLeft", "AnkleLeft"),
    ("KneeRight", "AnkleRight"), ("SpineBase", "SpineShoulder"), ("Neck", "Head"),
)
_A = np.array([J[a] for a, _ in _LINK_POINTS])
_B = np.array([J[b] for _, b in _LINK_POINTS])


class Similarity(NamedTuple):
    """Per-link correlation coefficients (cos of the angle, eqs. 38, 40) and the indexes (eqs. 39, 41).

    Attributes:
        wbf_links, llf_links: (..., 10) r_w, r_l in ``LINKS`` order.
        wbf, llf: (...) R_W, R_L, the means over the 10 links.
    """

    wbf_links: np.ndarray
    llf_links: np.ndarray
    wbf: np.ndarray
    llf: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _frame(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rows X, Y, Z from an X direction and a Z direction perpendicular to it."""
    xu, zu = _unit(x), _unit(z)
    return np.stack([xu, np.cross(zu, xu), zu], axis=-2)


def base_frames(points: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(..., 3, 3) ground-standing base frame (rows X fwd, Y left, Z up) of a (..., 25, 3) skeleton."""
    up = np.broadcast_to(np.asarray(up, dtype=float), points.shape[:-2] + (3,))
    hips = points[..., J["HipLeft"], :] - points[..., J["HipRight"], :]
    y = hips - np.sum(hips * up, axis=-1, keepdims=True) * up
    return _frame(np.cross(y, up), up)


def _sub(p: np.ndarray, a: str, b: str) -> np.ndarray:
    return p[..., J[b], :] - p[..., J[a], :]


def mother_frames(points: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(..., 10, 3, 3) the frame of each link's mother link (``LINKS`` order), rows X, Y, Z."""
    p = points
    v12 = _sub(p, "SpineMid", "SpineShoulder")
    v01 = _sub(p, "SpineBase", "SpineMid")
    arm, fore, thigh, tibia = [], [], [], []
    for side, sgn in (("Left", 1.0), ("Right", -1.0)):
        v25 = _sub(p, "SpineShoulder", "Shoulder" + side)
        v56 = _sub(p, "Shoulder" + side, "Elbow" + side)
        n125 = sgn * np.cross(v25, v12)
        arm.append(_frame(n125, v12))
        n256 = -sgn * np.cross(v25, v56)
        fore.append(_frame(n256, -v56))
        n_lt = sgn * np.cross(_sub(p, "SpineBase", "Hip" + side), v01)
        thigh.append(_frame(n_lt, v01))
        t = _sub(p, "Hip" + side, "Knee" + side)
        knee_axis = sgn * np.cross(n_lt, t)
        tibia.append(_frame(sgn * np.cross(knee_axis, -t), -t))
    shoulders = _sub(p, "ShoulderRight", "ShoulderLeft")
    head = _frame(np.cross(shoulders, v12), v12)
    frames = arm + fore + thigh + tibia + [base_frames(p, up), head]
    return np.stack(frames, axis=-3)


def lower_torso_frames(points: np.ndarray) -> np.ndarray:
    """(..., 3, 3) the lower torso's frame (rows X forward, Y left, Z = SpineBase -> SpineMid) of a
    (..., 25, 3) skeleton: NAO's torso frame, and GA-LVVJ's lower-torso frame with both hips."""
    v01 = _sub(points, "SpineBase", "SpineMid")
    hips = _sub(points, "HipRight", "HipLeft")
    return _frame(np.cross(hips, v01), v01)


def align_lower_torso(robot: np.ndarray, human: np.ndarray) -> np.ndarray:
    """``robot`` points turned about its SpineBase and moved onto the human's so that the two lower
    torsos coincide (``lower_torso_frames``).

    Why: the mapped joint angles alone leave the robot's torso orientation open; the balancer and
    the ground decide it. Posing them with an upright torso charged every lean of the person's
    pelvis to the mapping (the kick clip's "mapping only" WBF 0.69 upright, 0.89 aligned: the
    person leans up to 85 degrees). Aligned, the mapping-only indexes judge the joint angles;
    the robot's own figures (its measured torso orientation) are unchanged, seed 2 §6.
    """
    robot, human = np.asarray(robot, dtype=float), np.asarray(human, dtype=float)
    turn = np.swapaxes(lower_torso_frames(human), -1, -2) @ lower_torso_frames(robot)
    base_r = robot[..., J["SpineBase"]:J["SpineBase"] + 1, :]
    base_h = human[..., J["SpineBase"]:J["SpineBase"] + 1, :]
    return np.einsum("...ij,...kj->...ki", turn, robot - base_r) + base_h


def link_vectors(points: np.ndarray) -> np.ndarray:
    """(..., 10, 3) the link vectors in ``LINKS`` order [m]."""
    return points[..., _B, :] - points[..., _A, :]


def _cos(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.clip(np.sum(_unit(a) * _unit(b), axis=-1), -1.0, 1.0)


def similarity(human: np.ndarray, robot: np.ndarray, up=(0.0, 1.0, 0.0)) -> Similarity:
    """WBF and LLF of ``robot`` against ``human``, both (..., 25, 3) points with the same ``up``.

    Raises:
        ValueError: when the shapes differ or are not (..., 25, 3).
    """
    human, robot = np.asarray(human, dtype=float), np.asarray(robot, dtype=float)
    if human.shape != robot.shape or human.shape[-2:] != (25, 3):
        raise ValueError(f"human and robot must both be (..., 25, 3) points; got {human.shape} and {robot.shape}")
    vh, vr = link_vectors(human), link_vectors(robot)
    wh = np.einsum("...ij,...kj->...ki", base_frames(human, up), vh)
    wr = np.einsum("...ij,...kj->...ki", base_frames(robot, up), vr)
    lh = np.einsum("...kij,...kj->...ki", mother_frames(human, up), vh)
    lr = np.einsum("...kij,...kj->...ki", mother_frames(robot, up), vr)
    rw, rl = _cos(wh, wr), _cos(lh, lr)
    return Similarity(rw, rl, rw.mean(axis=-1), rl.mean(axis=-1))
