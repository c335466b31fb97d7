"""WBF / LLF similarity (seed 2 eqs. 37-41) checked on NAO poses: identity, falls with error, invariances."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.evaluation.nao_links import NaoSkeleton, nao_joint_limits, to_camera
from services.evaluation.similarity import LINKS, similarity
from services.motion_mapping.ga_lvvj import JOINTS, ga_lvvj_frame, limits_array

POSE_JOINTS = JOINTS + ("HeadPitch",)


@pytest.fixture(scope="module")
def nao():
    return NaoSkeleton.default()


@pytest.fixture(scope="module")
def limits(nao):
    return nao_joint_limits(nao.model)


def random_pose(rng, limits, shrink=0.8):
    q = {}
    for n in POSE_JOINTS:
        lo, hi = limits[n]
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * shrink
        q[n] = rng.uniform(mid - half, mid + half)
    q["LElbowYaw"] = min(q["LElbowYaw"], 1.5)
    q["RElbowYaw"] = max(q["RElbowYaw"], -1.5)
    q["LKneePitch"], q["RKneePitch"] = max(q["LKneePitch"], 0.1), max(q["RKneePitch"], 0.1)
    return q


def test_wbf_and_llf_are_one_for_a_skeleton_of_the_robots_own_pose(nao, limits):
    """Person = the robot's pose seen by a Kinect (turned, moved): every link's r_w and r_l is 1."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = random_pose(rng, limits)
        human = to_camera(nao.pose(q), yaw=rng.uniform(-3, 3), offset=(0.3, 0.7, 2.2))
        s = similarity(human, to_camera(nao.pose(q)))
        assert np.allclose(s.wbf_links, 1.0, atol=1e-9) and np.allclose(s.llf_links, 1.0, atol=1e-9)


def test_mapping_then_posing_the_robot_gives_similarity_one(nao, limits):
    """Skeleton -> GA-LVVJ + head pitch -> NAO FK -> similarity with the skeleton is 1 (round trip)."""
    from services.motion_mapping.head_hands import head_angles

    rng = np.random.default_rng(2)
    lohi = limits_array(limits)
    for _ in range(20):
        q = random_pose(rng, limits)
        human = to_camera(nao.pose(q), yaw=rng.uniform(-3, 3))
        mapped = dict(zip(JOINTS, ga_lvvj_frame(human, lohi)))
        mapped["HeadPitch"] = float(head_angles(human)[1])
        s = similarity(human, to_camera(nao.pose(mapped)))
        assert s.wbf == pytest.approx(1.0, abs=1e-9) and s.llf == pytest.approx(1.0, abs=1e-9)


def test_both_indexes_fall_as_the_pose_is_perturbed(nao, limits):
    """Mean WBF and LLF over 40 poses fall strictly as the joint noise grows 0.05 -> 0.8 rad."""
    rng = np.random.default_rng(3)
    poses = [random_pose(rng, limits, shrink=0.6) for _ in range(40)]
    means = []
    for sigma in (0.05, 0.1, 0.2, 0.4, 0.8):
        w, l_ = [], []
        for q in poses:
            noisy = {n: v + rng.normal(0, sigma) for n, v in q.items()}
            s = similarity(to_camera(nao.pose(q)), to_camera(nao.pose(noisy)))
            w.append(s.wbf)
            l_.append(s.llf)
        means.append((np.mean(w), np.mean(l_)))
    means = np.array(means)
    assert (np.diff(means, axis=0) < 0).all(), means
    assert (means < 1).all()


def test_a_shoulder_pitch_change_moves_the_arm_in_wbf_but_not_the_forearm_in_llf(nao, limits):
    """Changing only LShoulderPitch by d (roll 0): upper arm r_w = r_l = cos d; forearm r_l = 1, r_w < 1."""
    rng = np.random.default_rng(4)
    q = random_pose(rng, limits)
    q["LShoulderRoll"], q["LShoulderPitch"] = 0.0, 0.3
    d = 0.4
    moved = dict(q, LShoulderPitch=0.3 + d)
    s = similarity(to_camera(nao.pose(q)), to_camera(nao.pose(moved)))
    ua, la = LINKS.index("upper_arm_left"), LINKS.index("lower_arm_left")
    assert s.wbf_links[ua] == pytest.approx(math.cos(d), abs=1e-9)
    assert s.llf_links[ua] == pytest.approx(math.cos(d), abs=1e-9)
    assert s.llf_links[la] == pytest.approx(1.0, abs=1e-9)
    assert s.wbf_links[la] < 1 - 1e-3
    others = [i for i in range(10) if i not in (ua, la)]
    assert np.allclose(s.wbf_links[others], 1.0, atol=1e-9)


def test_llf_ignores_any_rotation_of_the_person_and_wbf_any_turn_about_the_vertical(nao, limits):
    """A tilted person keeps the LLF of every link but the torso (its mother is the ground) and changes
    the WBF; a person turned about the vertical and moved keeps both."""
    rng = np.random.default_rng(5)
    q, q2 = random_pose(rng, limits), random_pose(rng, limits)
    human = to_camera(nao.pose(q))
    robot = to_camera(nao.pose(q2))
    ref = similarity(human, robot)
    c, s_ = math.cos(0.5), math.sin(0.5)
    tilt = np.array([[1, 0, 0], [0, c, -s_], [0, s_, c]])  # about the camera x axis
    turn = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])  # about the vertical
    tilted = similarity(human @ tilt.T, robot)
    turned = similarity(human @ turn.T + 1.0, robot)
    torso = LINKS.index("torso")
    limbs = [i for i in range(10) if i != torso]
    assert np.allclose(tilted.llf_links[limbs], ref.llf_links[limbs], atol=1e-9)
    assert tilted.llf_links[torso] < ref.llf_links[torso] - 1e-3
    assert not np.allclose(tilted.wbf_links, ref.wbf_links, atol=1e-3)
    assert np.allclose(turned.wbf_links, ref.wbf_links, atol=1e-9)
    assert np.allclose(turned.llf_links, ref.llf_links, atol=1e-9)


def test_similarity_rejects_mismatched_shapes():
    """Human (2, 25, 3) against robot (3, 25, 3) is refused with both shapes in the message."""
    with pytest.raises(ValueError, match=r"\(2, 25, 3\).*\(3, 25, 3\)"):
        similarity(np.zeros((2, 25, 3)), np.zeros((3, 25, 3)))


def test_a_tilted_robot_base_lowers_wbf_but_not_llf(nao, limits):
    """The same joint angles on a torso pitched 0.3 rad: WBF < 1 (ground view), LLF = 1 except the torso."""
    rng = np.random.default_rng(6)
    q = random_pose(rng, limits)
    human = to_camera(nao.pose(q))
    tilted = to_camera(nao.pose(q, base_wxyz=(math.cos(0.15), 0.0, math.sin(0.15), 0.0)))
    s = similarity(human, tilted)
    torso = LINKS.index("torso")
    assert s.wbf < 0.999 and s.wbf_links[torso] == pytest.approx(math.cos(0.3), abs=1e-9)
    assert np.allclose(np.delete(s.llf_links, torso), 1.0, atol=1e-9)


def test_aligning_the_lower_torsos_leaves_only_the_joint_angles_to_judge():
    """The same NAO pose seen with a leaning, turned torso and posed upright: WBF < 1 as they are,
    1 once align_lower_torso gives the upright one the other's lower-torso orientation (LLF is 1 both ways
    except the torso link, whose mother is the ground)."""
    from services.evaluation.nao_links import NaoSkeleton, to_camera
    from services.evaluation.similarity import align_lower_torso

    nao = NaoSkeleton.default()
    angles = {"LHipPitch": -0.6, "LKneePitch": 0.8, "LShoulderPitch": 0.3, "RElbowRoll": 0.9, "RShoulderRoll": -0.5}
    leaning = to_camera(nao.pose(angles, base_wxyz=[0.9, 0.3, 0.1, 0.05]), yaw=0.7)
    upright = to_camera(nao.pose(angles))
    assert similarity(leaning, upright).wbf < 0.95
    aligned = similarity(leaning, align_lower_torso(upright, leaning))
    assert aligned.wbf == pytest.approx(1.0, abs=1e-9) and aligned.llf == pytest.approx(1.0, abs=1e-9)
