"""Seed 1's Euler mapping (§4.2, eqs. 3-6) and its rule that out-of-range movements are not sent."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.evaluation.nao_links import NaoSkeleton, nao_joint_limits, to_camera
from services.motion_mapping.euler import JOINTS, TABLE1_DEG, euler_angles, in_table1, neglect_out_of_range


@pytest.fixture(scope="module")
def nao():
    return NaoSkeleton.default()


def test_euler_pitch_is_exact_for_an_arm_in_the_sagittal_plane_and_roll_for_one_in_the_frontal_plane(nao):
    """Roll 0: Euler ShoulderPitch = NAO's; pitch pi/2 (arm hanging in the frontal plane): Euler roll = NAO's."""
    limits = nao_joint_limits(nao.model)
    rng = np.random.default_rng(31)
    for _ in range(30):
        lp, rp = rng.uniform(-1.5, 1.5, 2)
        lr, rr = rng.uniform(0.0, limits["LShoulderRoll"][1]), rng.uniform(limits["RShoulderRoll"][0], 0.0)
        a = euler_angles(to_camera(nao.pose({"LShoulderPitch": lp, "RShoulderPitch": rp}), yaw=rng.uniform(-3, 3)))
        assert a[JOINTS.index("LShoulderPitch")] == pytest.approx(lp, abs=1e-9)
        assert a[JOINTS.index("RShoulderPitch")] == pytest.approx(rp, abs=1e-9)
        b = euler_angles(to_camera(nao.pose({"LShoulderPitch": math.pi / 2, "LShoulderRoll": lr,
                                             "RShoulderPitch": math.pi / 2, "RShoulderRoll": rr})))
        assert b[JOINTS.index("LShoulderRoll")] == pytest.approx(lr, abs=1e-9)
        assert b[JOINTS.index("RShoulderRoll")] == pytest.approx(rr, abs=1e-9)


def test_euler_elbow_and_knee_are_the_angle_between_the_links(nao):
    """ElbowRoll -0.7 / 0.9 and KneePitch 0.5 / 1.1 that posed the NAO come back (NAO signs)."""
    q = {"LElbowRoll": -0.7, "RElbowRoll": 0.9, "LKneePitch": 0.5, "RKneePitch": 1.1, "LElbowYaw": -0.5}
    a = euler_angles(to_camera(nao.pose(q)))
    for n, v in q.items():
        if "Yaw" not in n:
            assert a[JOINTS.index(n)] == pytest.approx(v, abs=1e-9), n


def test_table1_is_seed1s_ranges_in_radians():
    """Table 1: LShoulderRoll -18..76 deg, RElbowRoll 2..88.5 deg, RKneePitch -5.90..121.47 deg."""
    assert TABLE1_DEG["LShoulderRoll"] == (-18.0, 76.0)
    assert TABLE1_DEG["RElbowRoll"] == (2.0, 88.5)
    assert TABLE1_DEG["RKneePitch"] == (-5.90, 121.47)
    inside = np.zeros(len(JOINTS))
    inside[JOINTS.index("LElbowRoll")] = math.radians(-30)
    inside[JOINTS.index("RElbowRoll")] = math.radians(30)
    assert in_table1(inside).all()
    inside[JOINTS.index("LShoulderRoll")] = math.radians(80)
    assert not in_table1(inside)[JOINTS.index("LShoulderRoll")]


def test_out_of_range_values_are_neglected_not_clamped():
    """LShoulderRoll 0.5, 1.5 (> 76 deg), 1.6, 0.7 rad is sent as 0.5, 0.5, 0.5, 0.7: held, never the limit."""
    col = JOINTS.index("LShoulderRoll")
    angles = np.zeros((4, len(JOINTS)))
    angles[:, JOINTS.index("LElbowRoll")] = -0.5
    angles[:, JOINTS.index("RElbowRoll")] = 0.5
    angles[:, col] = [0.5, 1.5, 1.6, 0.7]
    sent, neglected = neglect_out_of_range(angles, initial=np.zeros(len(JOINTS)))
    assert sent[:, col].tolist() == [0.5, 0.5, 0.5, 0.7]
    assert neglected[:, col].tolist() == [False, True, True, False]
    assert not neglected[:, [i for i in range(len(JOINTS)) if i != col]].any()


def test_a_first_frame_out_of_range_sends_the_initial_value():
    """Nothing sent yet: the joint stays at the initial value given."""
    angles = np.zeros((2, len(JOINTS)))
    angles[:, JOINTS.index("LElbowRoll")] = [0.3, -0.4]  # LElbowRoll must be negative
    initial = np.full(len(JOINTS), -0.1)
    sent, _ = neglect_out_of_range(angles, initial)
    assert sent[:, JOINTS.index("LElbowRoll")].tolist() == [-0.1, -0.4]


def test_euler_elbow_yaw_is_exact_with_the_arm_hanging_down(nao):
    """Upper arms hanging (pitch pi/2, roll 0): Euler ElbowYaw = the NAO's (reference = the body's medial axis)."""
    for yaw in (-1.9, -1.0, 0.0, 0.7, 1.4):
        q = {"LShoulderPitch": math.pi / 2, "RShoulderPitch": math.pi / 2, "LElbowYaw": yaw, "RElbowYaw": -yaw,
             "LElbowRoll": -0.8, "RElbowRoll": 0.8}
        a = euler_angles(to_camera(nao.pose(q), yaw=0.7))
        assert a[JOINTS.index("LElbowYaw")] == pytest.approx(yaw, abs=1e-9)
        assert a[JOINTS.index("RElbowYaw")] == pytest.approx(-yaw, abs=1e-9)
