"""The simulated Jaco2: holds its home pose, tracks joint moves at its speed limits, reports its links."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from services.simulation.physics import Simulator
from shared.robots.jaco2 import JACO2_JOINTS, Jaco2Kinematics


@pytest.fixture(scope="module")
def jaco() -> Simulator:
    return Simulator("jaco2")


def test_jaco2_holds_its_home_pose_without_sagging(jaco: Simulator) -> None:
    """With no command at all the arm (gravity-compensated like Kinova's controller) stays at home."""
    start = jaco.reset()
    assert np.allclose(start.positions, jaco.spec.home)
    jaco.step(2.0)
    end = jaco.snapshot()
    assert np.max(np.abs(end.positions - jaco.spec.home)) < 1e-3
    assert end.base_position is None and not end.fallen and len(end.support_polygon_world) == 0


def test_jaco2_tracks_a_commanded_joint_move_within_5_mrad(jaco: Simulator) -> None:
    """A move of every joint by 0.2-0.4 rad, streamed at 100 Hz, ends within 5 mrad of the target
    and never moves a joint faster than its speed limit (36°/s joints 1-3, 48°/s joints 4-6)."""
    jaco.reset()
    target = jaco.spec.home + np.array([0.3, -0.2, 0.25, 0.4, -0.3, 0.35])
    peak = np.zeros(6)
    for _ in range(250):
        jaco.command(JACO2_JOINTS, target)
        jaco.step(0.01)
        peak = np.maximum(peak, np.abs(jaco.snapshot().velocities))
    end = jaco.snapshot()
    assert np.max(np.abs(end.positions - target)) < 0.005
    assert np.all(peak <= jaco.spec.vmax * 1.05)
    assert np.allclose(jaco.spec.vmax, np.deg2rad([36, 36, 36, 48, 48, 48]), rtol=1e-5)
    assert peak[0] >= 0.9 * jaco.spec.vmax[0]  # the long move of joint 1 did reach full speed


def test_jaco2_link_frames_agree_with_its_kinematics(jaco: Simulator) -> None:
    """The arm's key sites, and the end effector placed on the reported hand link frame, match
    Jaco2Kinematics at the measured joint angles."""
    jaco.reset()
    jaco.command(JACO2_JOINTS, jaco.spec.home + 0.1)
    jaco.step(0.5)
    snap = jaco.snapshot()
    points = Jaco2Kinematics().points_array(snap.positions)
    model, data = jaco.model, jaco.data
    for i, site in enumerate(("shoulder_yaw", "shoulder", "elbow", "wrist_1", "wrist_2", "wrist_3", "end_effector")):
        assert np.allclose(data.site_xpos[model.site(site).id], points[i], atol=1e-9)
    hand = snap.links["hand"]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, hand.quaternion)
    local = model.site("end_effector").pos
    assert np.allclose(hand.position + rot.reshape(3, 3) @ local, points[6], atol=1e-9)
