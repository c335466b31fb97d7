"""NAO forward kinematics as a Kinect-like skeleton: the 25 Kinect v2 points placed on the NAO's links.

Why hand-written: the similarity (seed 2 §6) compares *link vectors*, so the robot needs the same
25 points a person has. They are read from MuJoCo's joint anchors and axes (``data.xanchor``,
``data.xaxis``) by NAOqi joint name only, so any NAO model with vendor joint names works
(the project's ``shared.robots.nao`` by default).

How the points sit on the robot (robot frames: X forward, Y left, Z up):

* Shoulder, hip, knee, ankle, neck: the joint anchors (ShoulderPitch, HipYawPitch, KneePitch,
  AnklePitch, HeadYaw). SpineBase / SpineShoulder: midpoints of the hip / shoulder anchors;
  SpineMid: midway between them (all three on the torso's Z axis).
* Elbow: the shoulder plus the upper arm's length along the ElbowYaw axis. NAO's elbow anchor
  is 15 mm beside that axis (ElbowOffsetY); a person's upper arm has no such offset, and
  GA-LVVJ reads the upper-arm *direction* as the ElbowYaw axis, so the skeleton's elbow sits on
  the axis. Wrist = elbow + (WristYaw anchor - ElbowYaw anchor): the forearm vector is the robot's.
* Hand: the hand length along the WristYaw axis; HandTip 3 cm further; Thumb 3 cm from the hand
  along the wrist frame's Z (the ElbowRoll axis turned by WristYaw): wrist yaw 0 = thumb along Z.
* Head: 6 cm from the neck along the head's Z axis (HeadPitch applied, HeadYaw is not visible).
* Foot: 7 cm forward (AnkleRoll axis) and 4.5 cm down from the ankle.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from shared.errors import ModelError
from shared.robots import nao
from shared.skeleton import JOINT_INDEX, N_JOINTS

_ANCHOR_JOINTS = (
    "HeadYaw", "HeadPitch", "LShoulderPitch", "RShoulderPitch", "LElbowYaw", "RElbowYaw", "LElbowRoll",
    "RElbowRoll", "LWristYaw", "RWristYaw", "LHipYawPitch", "RHipYawPitch", "LKneePitch", "RKneePitch",
    "LAnklePitch", "RAnklePitch", "LAnkleRoll", "RAnkleRoll",
)
_UPPER_ARM_M = 0.105  # NAO UpperArmLength, used only when the model's anchors cannot give it
_HAND_M = 0.05775  # NAO HandOffsetX


def load_nao_model() -> mujoco.MjModel:
    """The project's NAO model without the scene (``shared.robots.nao``)."""
    return nao.load_model(scene=False)


def nao_joint_limits(model: mujoco.MjModel | None = None) -> dict[str, tuple[float, float]]:
    """Joint limits [rad] by NAOqi name, from the project's NAO model."""
    return {k: (float(v[0]), float(v[1])) for k, v in nao.joint_limits().items()}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _turn(axis: np.ndarray, v: np.ndarray, angle: float) -> np.ndarray:
    """``v`` (perpendicular to unit ``axis``) turned by ``angle`` about ``axis``."""
    return np.cos(angle) * v + np.sin(angle) * np.cross(axis, v)


@dataclass
class NaoSkeleton:
    """Poses a NAO model by joint name and reads the 25 Kinect points off its links (world frame)."""

    model: mujoco.MjModel

    def __post_init__(self) -> None:
        self.data = mujoco.MjData(self.model)
        names = {self.model.joint(j).name: j for j in range(self.model.njnt)}
        missing = [n for n in _ANCHOR_JOINTS if n not in names]
        if missing:
            raise ModelError(f"NAO model lacks joints {missing}; expected NAOqi joint names {list(_ANCHOR_JOINTS)}")
        self._jid = names
        self._qadr = {n: int(self.model.jnt_qposadr[j]) for n, j in names.items()}

    @classmethod
    def default(cls) -> "NaoSkeleton":
        return cls(load_nao_model())

    def pose(self, angles: dict[str, float], base_wxyz=None) -> np.ndarray:
        """(25, 3) Kinect-ordered points [m] for the NAO at ``angles`` [rad] (others at the model's qpos0).

        Args:
            base_wxyz: torso orientation in the world (w, x, y, z), e.g. from the simulator's state,
                for models with a free base; None = upright.
        Raises:
            ModelError: when a name is not a joint of the model, or a base pose is given without a free base.
        """
        d = self.data
        d.qpos[:] = self.model.qpos0
        if base_wxyz is not None:
            free = [j for j in range(self.model.njnt) if self.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
            if not free:
                raise ModelError("base_wxyz given but the NAO model has no free joint to carry it")
            adr = int(self.model.jnt_qposadr[free[0]])
            q = np.asarray(base_wxyz, dtype=float)
            d.qpos[adr + 3:adr + 7] = q / np.linalg.norm(q)
        for name, value in angles.items():
            if name not in self._qadr:
                raise ModelError(f"unknown NAO joint {name!r}; model joints are: {', '.join(self._qadr)}")
            d.qpos[self._qadr[name]] = value
        mujoco.mj_kinematics(self.model, d)
        anchor = {n: d.xanchor[self._jid[n]].copy() for n in _ANCHOR_JOINTS}
        axis = {n: d.xaxis[self._jid[n]].copy() for n in _ANCHOR_JOINTS}
        if "LHand" in self._jid:
            hand_len = [float(np.dot(d.xanchor[self._jid[s + "Hand"]] - anchor[s + "WristYaw"], _unit(axis[s + "WristYaw"])))
                        for s in "LR"]
        else:
            hand_len = [_HAND_M, _HAND_M]
        p = np.zeros((N_JOINTS, 3))
        put = lambda name, v: p.__setitem__(JOINT_INDEX[name], v)  # noqa: E731
        spine_base = 0.5 * (anchor["LHipYawPitch"] + anchor["RHipYawPitch"])
        spine_shoulder = 0.5 * (anchor["LShoulderPitch"] + anchor["RShoulderPitch"])
        put("SpineBase", spine_base)
        put("SpineShoulder", spine_shoulder)
        put("SpineMid", 0.5 * (spine_base + spine_shoulder))
        neck = anchor["HeadYaw"]
        up = _unit(axis["HeadYaw"])
        put("Neck", neck)
        pitch_axis = _unit(axis["HeadPitch"])
        head_z = _turn(pitch_axis, up, d.qpos[self._qadr["HeadPitch"]])
        put("Head", neck + 0.06 * head_z)
        for s, side in (("L", "Left"), ("R", "Right")):
            shoulder = anchor[s + "ShoulderPitch"]
            upper = _unit(axis[s + "ElbowYaw"])
            length = float(np.dot(anchor[s + "ElbowYaw"] - shoulder, upper)) or _UPPER_ARM_M
            elbow = shoulder + length * upper
            wrist = elbow + anchor[s + "WristYaw"] - anchor[s + "ElbowYaw"]
            fore = _unit(axis[s + "WristYaw"])
            hand = wrist + hand_len["LR".index(s)] * fore
            roll_axis = _unit(axis[s + "ElbowRoll"])
            thumb_dir = _turn(fore, roll_axis, d.qpos[self._qadr[s + "WristYaw"]])
            put("Shoulder" + side, shoulder)
            put("Elbow" + side, elbow)
            put("Wrist" + side, wrist)
            put("Hand" + side, hand)
            put("HandTip" + side, hand + 0.03 * fore)
            put("Thumb" + side, hand + 0.03 * thumb_dir)
            ankle = anchor[s + "AnklePitch"]
            foot_x = _unit(axis[s + "AnkleRoll"])
            foot_z = np.cross(foot_x, _unit(axis[s + "AnklePitch"]))
            put("Hip" + side, anchor[s + "HipYawPitch"])
            put("Knee" + side, anchor[s + "KneePitch"])
            put("Ankle" + side, ankle)
            put("Foot" + side, ankle + 0.07 * foot_x - 0.045 * foot_z)
        return p


#: robot frame (X forward, Y left, Z up) -> Kinect camera frame of a person facing the sensor
#: (x to the sensor's left = the person's right, y up, z away from the sensor = the person's back).
ROBOT_TO_CAMERA = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])


def to_camera(points_robot: np.ndarray, yaw: float = 0.0, offset=(0.0, 0.0, 2.0)) -> np.ndarray:
    """Robot-frame points as a Kinect would see them: turned by ``yaw`` [rad] about the vertical, at ``offset`` [m]."""
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return points_robot @ (ROBOT_TO_CAMERA @ turn).T + np.asarray(offset)
