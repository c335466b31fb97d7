"""DeepMimic's humanoid3d: its kinematic tree read from pybullet_data's humanoid.urdf, and forward kinematics.

Hand-written FK (a dozen fixed offsets and quaternions) because loading the URDF into a physics
engine to read link frames would tie a pure reader to pybullet's simulator.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from shared.errors import ModelError

#: pybullet's deep_mimic environment loads humanoid.urdf with globalScaling=0.25; the motion clips'
#: root positions are in that scaled (metre) unit (DeepMimic's humanoid3d.txt offsets = URDF x 0.25).
URDF_SCALE = 0.25

#: The joints a motion frame drives, in frame order after [duration, root pos 3, root quat 4]:
#: name, parent, number of values (4: quaternion w x y z, 1: hinge angle about the joint's z [rad]).
FRAME_JOINTS: tuple[tuple[str, str, int], ...] = (
    ("chest", "root", 4),
    ("neck", "chest", 4),
    ("right_hip", "root", 4),
    ("right_knee", "right_hip", 1),
    ("right_ankle", "right_knee", 4),
    ("right_shoulder", "chest", 4),
    ("right_elbow", "right_shoulder", 1),
    ("left_hip", "root", 4),
    ("left_knee", "left_hip", 1),
    ("left_ankle", "left_knee", 4),
    ("left_shoulder", "chest", 4),
    ("left_elbow", "left_shoulder", 1),
)
#: Fixed joints FK also places (no frame values).
FIXED_JOINTS: tuple[tuple[str, str], ...] = (("right_wrist", "right_elbow"), ("left_wrist", "left_elbow"))
FRAME_WIDTH = 1 + 3 + 4 + sum(n for _, _, n in FRAME_JOINTS)  # 44


def default_urdf() -> Path:
    """pybullet_data's humanoid/humanoid.urdf (the DeepMimic humanoid3d character)."""
    import pybullet_data  # data files only; pybullet's simulator is not loaded

    return Path(pybullet_data.getDataPath()) / "humanoid" / "humanoid.urdf"


class Humanoid(NamedTuple):
    """The humanoid's geometry [m], scaled as pybullet's deep_mimic environment scales it.

    Attributes:
        offsets: joint name -> (3,) position of the joint in its parent joint's frame.
        head_centre: (3,) centre of the head sphere in the neck frame; head_radius its radius.
        foot_box_centre, foot_box_half: (3,) the foot box in the ankle frame (centre, half sizes).
        hand_radius: radius of the hand sphere centred on the wrist.
    """

    offsets: dict[str, np.ndarray]
    head_centre: np.ndarray
    head_radius: float
    foot_box_centre: np.ndarray
    foot_box_half: np.ndarray
    hand_radius: float


def _floats(text: str | None, n: int, what: str) -> np.ndarray:
    values = np.array([float(v) for v in (text or "").split()])
    if values.shape != (n,):
        raise ModelError(f"humanoid.urdf: {what} must hold {n} numbers, got {text!r}")
    return values


def load_humanoid(urdf: Path | None = None, scale: float = URDF_SCALE) -> Humanoid:
    """Parse the joint offsets and the head, hand and foot shapes from humanoid.urdf."""
    path = urdf or default_urdf()
    root = ET.fromstring(path.read_bytes().replace(b"\x00", b""))
    offsets: dict[str, np.ndarray] = {}
    for joint in root.iter("joint"):
        origin = joint.find("origin")
        offsets[joint.get("name", "")] = scale * _floats(origin.get("xyz") if origin is not None else None, 3, "joint origin")
    needed = [name for name, _, _ in FRAME_JOINTS] + [name for name, _ in FIXED_JOINTS]
    missing = [name for name in needed if name not in offsets]
    if missing:
        raise ModelError(f"{path}: joints {missing} missing; the DeepMimic humanoid has {needed}")

    def shape(link_name: str, tag: str) -> tuple[np.ndarray, ET.Element]:
        for link in root.iter("link"):
            if link.get("name") == link_name:
                collision = link.find("collision")
                geom = None if collision is None else collision.find(f"geometry/{tag}")
                if geom is not None:
                    return scale * _floats(collision.find("origin").get("xyz"), 3, f"{link_name} origin"), geom
        raise ModelError(f"{path}: link {link_name!r} has no collision {tag}")

    head_centre, head = shape("neck", "sphere")
    foot_centre, foot = shape("right_ankle", "box")
    _, hand = shape("right_wrist", "sphere")
    return Humanoid(
        offsets=offsets,
        head_centre=head_centre,
        head_radius=scale * float(head.get("radius")),
        foot_box_centre=foot_centre,
        foot_box_half=0.5 * scale * _floats(foot.get("size"), 3, "foot box size"),
        hand_radius=scale * float(hand.get("radius")),
    )


class Pose(NamedTuple):
    """World frames of every joint over T frames: positions (T, 3) and rotations (T, 3, 3) by joint name."""

    positions: dict[str, np.ndarray]
    rotations: dict[str, np.ndarray]


def forward_kinematics(
    model: Humanoid, root_pos: np.ndarray, root_quat_xyzw: np.ndarray, local: dict[str, np.ndarray]
) -> Pose:
    """World joint frames in DeepMimic's world (y up, ground y = 0).

    Args:
        model: the humanoid.
        root_pos: (T, 3) root position [m].
        root_quat_xyzw: (T, 4) root orientation.
        local: joint name -> (T, 4) xyzw quaternion (spherical) or (T,) angle [rad] (hinge about z).
    """
    positions = {"root": np.asarray(root_pos, dtype=np.float64)}
    rotations = {"root": Rotation.from_quat(root_quat_xyzw).as_matrix()}
    for name, parent, width in FRAME_JOINTS:
        value = local[name]
        if width == 4:
            rot = Rotation.from_quat(value).as_matrix()
        else:
            rot = Rotation.from_rotvec(np.outer(value, [0.0, 0.0, 1.0])).as_matrix()
        positions[name] = positions[parent] + rotations[parent] @ model.offsets[name]
        rotations[name] = rotations[parent] @ rot
    for name, parent in FIXED_JOINTS:
        positions[name] = positions[parent] + rotations[parent] @ model.offsets[name]
        rotations[name] = rotations[parent]
    return Pose(positions, rotations)


def point_in(pose: Pose, joint: str, local_point: np.ndarray) -> np.ndarray:
    """(T, 3) world position of a point fixed in a joint's frame."""
    return pose.positions[joint] + pose.rotations[joint] @ np.asarray(local_point, dtype=np.float64)
