"""NAO H25 model access: joint names, limits, stand pose and key-point kinematics (models/nao)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from shared.errors import ModelError

MODEL_DIR: Path = Path(__file__).resolve().parents[2] / "models" / "nao"
"""Folder holding nao.xml, scene.xml and README.md."""

NAO_JOINTS: tuple[str, ...] = (
    "HeadYaw", "HeadPitch",
    "LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll", "LWristYaw", "LHand",
    "LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll",
    "RHipYawPitch", "RHipRoll", "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll",
    "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll", "RWristYaw", "RHand",
)
"""The 26 NAOqi "Body" joints in NAOqi order. RHipYawPitch is the coupled twin of
LHipYawPitch (one motor): it has no actuator and always equals LHipYawPitch."""

ACTUATED_JOINTS: tuple[str, ...] = tuple(j for j in NAO_JOINTS if j != "RHipYawPitch")
"""The 25 actuated joints, in the model's actuator order (actuator name = joint name)."""

KEY_POINTS: tuple[str, ...] = (
    "torso", "neck", "head",
    "l_shoulder", "l_elbow", "l_wrist", "l_hand",
    "r_shoulder", "r_elbow", "r_wrist", "r_hand",
    "l_hip", "l_knee", "l_ankle", "l_foot",
    "r_hip", "r_knee", "r_ankle", "r_foot",
)
"""Site names of the key points. Each sits on its joint's anchor (shoulder = ShoulderPitch,
elbow = ElbowYaw, wrist = WristYaw, hand = Hand joint, i.e. the vendor's hand offset; hip =
HipYawPitch, knee = KneePitch, ankle = AnklePitch); torso is the torso frame origin, neck the
HeadYaw anchor, head a point 52.6 mm above it on the head's centre of mass height, foot the sole
point 45.11 mm below the ankle."""

FSR_SITES: tuple[str, ...] = (
    "LFsrFL", "LFsrFR", "LFsrRL", "LFsrRR", "RFsrFL", "RFsrFR", "RFsrRL", "RFsrRR",
)
"""The eight foot force sensor sites (vendor names and positions); each has a touch sensor."""


def load_model(scene: bool = True) -> mujoco.MjModel:
    """Compile the NAO model.

    Args:
        scene: True for scene.xml (floor, lights, cameras, keyframe "stand"); False for the bare
            robot (nao.xml).

    Returns:
        The compiled model.
    """
    return mujoco.MjModel.from_xml_path(str(MODEL_DIR / ("scene.xml" if scene else "nao.xml")))


@lru_cache(maxsize=2)
def _reference_model(scene: bool) -> mujoco.MjModel:
    """A compiled model kept for read-only look-ups (limits, keyframe); never handed out."""
    return load_model(scene=scene)


def joint_limits(model: mujoco.MjModel | None = None) -> dict[str, tuple[float, float]]:
    """Position limits [rad] of the 26 joints, read from the model, in NAO_JOINTS order.

    LHand/RHand are in the vendor's hand unit (0 closed .. 1 open), not radians.
    """
    model = _reference_model(False) if model is None else model
    return {name: tuple(float(x) for x in model.joint(name).range) for name in NAO_JOINTS}


def velocity_limits(model: mujoco.MjModel | None = None) -> dict[str, float]:
    """Vendor maximum joint speeds [rad/s], stored in the model as custom numerics vmax_<joint>."""
    model = _reference_model(False) if model is None else model
    limits = {}
    for name in NAO_JOINTS:
        key = f"vmax_{name}"
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, key) < 0:
            raise ModelError(f"model has no custom numeric {key!r}; expected one per NAO joint")
        limits[name] = float(model.numeric(key).data[0])
    return limits


def stand_pose(model: mujoco.MjModel | None = None) -> dict[str, float]:
    """Joint angles [rad] of the scene's "stand" keyframe, in NAO_JOINTS order."""
    model = _reference_model(True) if model is None else model
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stand") < 0:
        raise ModelError("model has no keyframe 'stand'; load the scene (load_model(scene=True))")
    qpos = model.key("stand").qpos
    return {name: float(qpos[model.joint(name).qposadr[0]]) for name in NAO_JOINTS}


def joint_vector(q: Mapping[str, float] | Sequence[float] | np.ndarray) -> np.ndarray:
    """Joint angles as a length-26 array in NAO_JOINTS order, with RHipYawPitch = LHipYawPitch.

    Args:
        q: a mapping joint name -> angle [rad] (joints it omits are 0, the vendor zero pose) or a
            sequence of 26 angles in NAO_JOINTS order.

    Returns:
        Finite float array of shape (26,). As on the real robot, LHipYawPitch wins over a
        conflicting RHipYawPitch.

    Raises:
        ModelError: unknown joint name, wrong length or a non-finite value.
    """
    if isinstance(q, Mapping):
        unknown = sorted(set(q) - set(NAO_JOINTS))
        if unknown:
            raise ModelError(f"unknown NAO joint(s) {unknown}; NAO joints are: {', '.join(NAO_JOINTS)}")
        vec = np.array([float(q.get(name, 0.0)) for name in NAO_JOINTS])
    else:
        vec = np.asarray(q, dtype=float).reshape(-1)
        if vec.shape != (len(NAO_JOINTS),):
            raise ModelError(
                f"expected {len(NAO_JOINTS)} joint angles in NAO_JOINTS order, got shape {vec.shape}"
            )
        vec = vec.copy()
    if not np.all(np.isfinite(vec)):
        bad = [NAO_JOINTS[i] for i in np.flatnonzero(~np.isfinite(vec))]
        raise ModelError(f"non-finite joint angle(s) for {bad}")
    vec[NAO_JOINTS.index("RHipYawPitch")] = vec[NAO_JOINTS.index("LHipYawPitch")]
    return vec


@dataclass(frozen=True)
class NaoPose:
    """World positions [m] of the key points and of the whole-body centre of mass."""

    key_points: dict[str, np.ndarray]
    com_world: np.ndarray


class NaoKinematics:
    """Forward kinematics of the NAO: joint angles (and base pose) -> key points and CoM.

    Pure geometry (mj_kinematics + mj_comPos): no dynamics, no contacts, angles are not clamped.
    Holds its own MjData, so one instance is not thread-safe; make one per thread.
    """

    def __init__(self, model: mujoco.MjModel | None = None) -> None:
        self.model = load_model(scene=False) if model is None else model
        self.data = mujoco.MjData(self.model)
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in NAO_JOINTS])
        self._site = {n: self.model.site(n).id for n in KEY_POINTS}
        root = self.model.body("torso").id
        joint = self.model.body_jntadr[root]
        if self.model.body_jntnum[root] != 1 or self.model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE:
            raise ModelError("NAO model's torso must carry exactly one free joint")
        self._root_qadr = int(self.model.jnt_qposadr[joint])
        self._torso = root

    def compute(
        self,
        q: Mapping[str, float] | Sequence[float] | np.ndarray,
        base_pos: Sequence[float] | None = None,
        base_quat: Sequence[float] | None = None,
    ) -> NaoPose:
        """Key points and CoM in the world for joint angles q and a torso pose.

        Args:
            q: joint angles, see joint_vector.
            base_pos: torso origin in the world [m]; default the origin.
            base_quat: torso orientation (w, x, y, z); default identity. Normalised here.

        Returns:
            NaoPose with one xyz per KEY_POINTS name and the whole-body CoM.

        Raises:
            ModelError: bad joint angles or a non-finite / zero base pose.
        """
        vec = joint_vector(q)
        pos = np.asarray((0.0, 0.0, 0.0) if base_pos is None else base_pos, dtype=float).reshape(-1)
        quat = np.asarray((1.0, 0.0, 0.0, 0.0) if base_quat is None else base_quat, dtype=float).reshape(-1)
        if pos.shape != (3,) or quat.shape != (4,) or not np.all(np.isfinite(np.concatenate([pos, quat]))):
            raise ModelError(
                "base_pos must be 3 finite numbers [m] and base_quat 4 finite numbers (w, x, y, z)"
            )
        norm = np.linalg.norm(quat)
        if norm < 1e-9:
            raise ModelError("base_quat has zero norm; expected a unit quaternion (w, x, y, z)")
        d = self.data
        d.qpos[self._root_qadr:self._root_qadr + 3] = pos
        d.qpos[self._root_qadr + 3:self._root_qadr + 7] = quat / norm
        d.qpos[self._qadr] = vec
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        points = {n: d.site_xpos[i].copy() for n, i in self._site.items()}
        return NaoPose(key_points=points, com_world=d.subtree_com[self._torso].copy())
