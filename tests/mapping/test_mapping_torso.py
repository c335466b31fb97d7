"""The person's torso tilt the mapper sends (roll, pitch relative to gravity, yaw free)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.evaluation.nao_links import NaoSkeleton, to_camera
from services.motion_mapping.mapper import MotionMapper
from services.motion_mapping.torso import torso_tilt
from shared import codec
from shared.errors import DecodeError
from shared.messages import JointTargets
from shared.robots.nao import NAO_JOINTS, joint_limits, stand_pose
from shared.skeleton import JOINT_INDEX


def _wxyz(roll: float, pitch: float, yaw: float) -> np.ndarray:
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
    return np.array([w, x, y, z])


@pytest.mark.parametrize("roll, pitch, yaw", [(0.0, 0.0, 0.0), (0.0, 0.4, 0.0), (-0.25, 0.0, 1.0),
                                              (0.15, -0.5, -2.0), (0.3, 0.3, 0.7)])
def test_the_tilt_of_a_nao_skeleton_seen_by_a_level_kinect_is_its_torso_roll_and_pitch(roll, pitch, yaw) -> None:
    """A NAO posed with torso orientation Rz(yaw) Ry(pitch) Rx(roll), as the evaluation sees it (camera
    frame, y up, any heading): the tilt is (roll, pitch), whatever the yaw and the camera heading."""
    skel = NaoSkeleton.default()
    points = to_camera(skel.pose(stand_pose(), base_wxyz=_wxyz(roll, pitch, yaw)), yaw=0.6)
    got = torso_tilt(points)
    assert got == pytest.approx((roll, pitch), abs=1e-9)


def test_forward_pitch_is_positive_and_right_roll_is_positive() -> None:
    """Signs in words: a torso leaning toward its front (SpineMid ahead of SpineBase) has pitch > 0;
    leaning to its right side, roll > 0."""
    skel = NaoSkeleton.default()
    fwd = to_camera(skel.pose(stand_pose(), base_wxyz=_wxyz(0.0, 0.3, 0.0)))
    upright = to_camera(skel.pose(stand_pose()))
    ahead = (fwd[JOINT_INDEX["SpineMid"]] - fwd[JOINT_INDEX["SpineBase"]]) @ \
        np.cross(upright[JOINT_INDEX["HipLeft"]] - upright[JOINT_INDEX["HipRight"]], [0.0, 1.0, 0.0])
    assert ahead > 0 and torso_tilt(fwd)[1] > 0
    right = to_camera(skel.pose(stand_pose(), base_wxyz=_wxyz(0.3, 0.0, 0.0)))
    side = (right[JOINT_INDEX["SpineMid"]] - right[JOINT_INDEX["SpineBase"]]) @ \
        (upright[JOINT_INDEX["HipRight"]] - upright[JOINT_INDEX["HipLeft"]])
    assert side > 0 and torso_tilt(right)[0] > 0


def test_degenerate_points_give_no_tilt() -> None:
    points = np.zeros((25, 3))
    assert torso_tilt(points) is None


def test_the_mapper_reports_the_tilt_and_keeps_the_last_one_while_the_points_are_not_tracked() -> None:
    skel = NaoSkeleton.default()
    mapper = MotionMapper(joint_limits())
    lean = to_camera(skel.pose(stand_pose(), base_wxyz=_wxyz(0.1, 0.35, 0.0)))
    out = mapper.step(lean, 0.0)
    assert out.torso_tilt == pytest.approx((0.1, 0.35), abs=1e-9)
    upright = to_camera(skel.pose(stand_pose()))
    upright[JOINT_INDEX["SpineMid"]] = np.nan
    out = mapper.step(upright, 1 / 30)
    assert out.torso_tilt == pytest.approx((0.1, 0.35), abs=1e-9), "SpineMid lost: the last tilt is kept"
    assert math.isfinite(out.angles["LHipPitch"])


def test_joint_targets_carry_the_tilt_and_version_1_messages_without_it_still_decode() -> None:
    msg = JointTargets.build(frame_index=4, names=NAO_JOINTS[:2], positions=(0.1, 0.2), torso_tilt=(0.05, -0.3))
    assert msg.header.version == 2
    back = codec.decode(codec.encode(msg), JointTargets)
    assert back.torso_tilt == pytest.approx((0.05, -0.3))
    old = codec.unpack(codec.encode(JointTargets.build(frame_index=4, names=NAO_JOINTS[:2], positions=(0.1, 0.2))))
    old["header"]["version"] = 1
    old.pop("torso_tilt", None)
    assert codec.validate(old, JointTargets).torso_tilt is None
    old["header"]["version"] = 3
    with pytest.raises(DecodeError, match="versions 1 to 2"):
        codec.validate(old, JointTargets)
    with pytest.raises(ValueError, match="torso_tilt"):
        JointTargets.build(frame_index=0, names=NAO_JOINTS[:1], positions=(0.0,), torso_tilt=(float("nan"), 0.0))
