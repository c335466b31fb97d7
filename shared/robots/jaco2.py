"""Kinova Jaco2 j2n6s300: joint names, limits, home pose, model loading and the arm's key points."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from shared.errors import ModelError

MODEL_DIR = Path(__file__).resolve().parents[2] / "models" / "jaco2"
JACO2_JOINTS: tuple[str, ...] = tuple(f"joint_{i}" for i in range(1, 7))
JACO2_FINGERS: tuple[str, ...] = ("finger_1", "finger_2", "finger_3")
# Sites at the joint anchors X1..X6 (seed 0 eq. 10) and the end effector (Kinova's tool frame).
JACO2_SITES: tuple[str, ...] = (
    "shoulder_yaw", "shoulder", "elbow", "wrist_1", "wrist_2", "wrist_3", "end_effector",
)
CONTINUOUS_JOINTS: tuple[str, ...] = ("joint_1", "joint_4", "joint_5", "joint_6")


class JointLimits(NamedTuple):
    """Position limits [rad]; continuous joints have -inf/+inf."""

    lower: np.ndarray
    upper: np.ndarray


class ArmPoints(NamedTuple):
    """Positions [m] in the base frame {B}: the joint anchors X1..X6 and the end effector."""

    x1: np.ndarray
    x2: np.ndarray
    x3: np.ndarray
    x4: np.ndarray
    x5: np.ndarray
    x6: np.ndarray
    end_effector: np.ndarray


def load_model(scene: bool = True) -> mujoco.MjModel:
    """Compile the Jaco2 alone (`scene=False`) or on its table with the target (`scene=True`)."""
    path = MODEL_DIR / ("scene.xml" if scene else "jaco2.xml")
    if not path.is_file():
        raise ModelError(f"Jaco2 model file {path} is missing; expected models/jaco2/{path.name}")
    return mujoco.MjModel.from_xml_path(str(path))


def _numeric(model: mujoco.MjModel, name: str, size: int) -> np.ndarray:
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if index < 0:
        raise ModelError(f"the Jaco2 model has no custom numeric '{name}'")
    adr, n = model.numeric_adr[index], model.numeric_size[index]
    if n != size:
        raise ModelError(f"custom numeric '{name}' has {n} values; expected {size}")
    return np.array(model.numeric_data[adr : adr + n], dtype=float)


def velocity_limits(model: mujoco.MjModel | None = None) -> np.ndarray:
    """Joint speed limits [rad/s] of joints 1..6 (36 deg/s for 1-3, 48 deg/s for 4-6)."""
    return _numeric(model if model is not None else load_model(scene=False), "jaco2_velocity_limits", 6)


def home_pose(model: mujoco.MjModel | None = None) -> np.ndarray:
    """Kinova's home position [rad] of joints 1..6 in the classic convention."""
    return _numeric(model if model is not None else load_model(scene=False), "jaco2_home", 6)


def joint_limits(model: mujoco.MjModel | None = None) -> JointLimits:
    """Position limits of joints 1..6 [rad] as the model states them (inf for continuous joints)."""
    model = model if model is not None else load_model(scene=False)
    lower = np.full(6, -np.inf)
    upper = np.full(6, np.inf)
    for i, name in enumerate(JACO2_JOINTS):
        joint = model.joint(name)
        if joint.limited[0]:
            lower[i], upper[i] = joint.range
    return JointLimits(lower, upper)


class Jaco2Kinematics:
    """Forward kinematics of the arm's key points with `mj_kinematics` (no dynamics)."""

    def __init__(self, model: mujoco.MjModel | None = None) -> None:
        self.model = model if model is not None else load_model(scene=False)
        self.data = mujoco.MjData(self.model)
        self.qpos_adr = np.array([self.model.joint(n).qposadr[0] for n in JACO2_JOINTS])
        self.site_ids = np.array([self.model.site(n).id for n in JACO2_SITES])

    def points_array(self, q: np.ndarray) -> np.ndarray:
        """Positions [m] of JACO2_SITES, shape (7, 3), for joint angles `q` [rad] (6,)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ModelError(f"expected 6 finite Jaco2 joint angles [rad]; got {q!r}")
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site_ids].copy()

    def points(self, q: np.ndarray) -> ArmPoints:
        """The joint anchors X1..X6 and the end effector [m] for joint angles `q` [rad]."""
        return ArmPoints(*self.points_array(q))
