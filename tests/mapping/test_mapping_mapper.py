"""The combined mapper: held chains, no NaN, mode changes with reasons, batch = streaming, method choice."""

from __future__ import annotations

import numpy as np
import pytest

from services.evaluation.nao_links import NaoSkeleton, nao_joint_limits, to_camera
from services.motion_mapping.ga_lvvj import JOINTS
from services.motion_mapping.mapper import CHAIN_NAMES, TARGET_JOINTS, MapperSettings, MotionMapper
from services.motion_mapping.mode_switch import SupportMode
from shared.skeleton import JOINT_INDEX as J
from shared.skeleton import HandState, SkeletonSequence, TrackingState

POSE = {"LShoulderPitch": 0.4, "LShoulderRoll": 0.3, "LElbowYaw": -1.0, "LElbowRoll": -0.6, "RShoulderPitch": 1.0,
        "RShoulderRoll": -0.2, "RElbowYaw": 0.8, "RElbowRoll": 0.5, "LHipPitch": -0.3, "LKneePitch": 0.6,
        "RHipPitch": -0.3, "RKneePitch": 0.6, "HeadPitch": 0.1}


@pytest.fixture(scope="module")
def nao():
    return NaoSkeleton.default()


@pytest.fixture(scope="module")
def limits(nao):
    return nao_joint_limits(nao.model)


def test_a_not_tracked_elbow_holds_the_left_arm_and_nothing_is_nan(nao, limits):
    """Frame 2 has ElbowLeft NOT_TRACKED at NaN: left_arm is reported held at frame 1's values; the rest updates."""
    m = MotionMapper(limits)
    p1 = to_camera(nao.pose(POSE))
    first = m.step(p1, 0.0)
    assert first.held == ()
    moved = dict(POSE, LShoulderPitch=0.9, RShoulderPitch=0.2)
    p2 = to_camera(nao.pose(moved))
    p2[J["ElbowLeft"]] = np.nan
    tracking = np.full(25, TrackingState.TRACKED)
    tracking[J["ElbowLeft"]] = TrackingState.NOT_TRACKED
    second = m.step(p2, 1 / 30, tracking=tracking)
    assert "left_arm" in second.held and "right_arm" not in second.held
    assert all(np.isfinite(v) for v in second.angles.values())
    assert second.angles["LShoulderPitch"] == first.angles["LShoulderPitch"]
    assert second.angles["RShoulderPitch"] == pytest.approx(0.2, abs=1e-9)


def test_chains_never_seen_sit_at_the_initial_posture(nao, limits):
    """An all-NOT_TRACKED first frame gives ShoulderPitch pi/2, other joints 0 clipped to the limits, all held."""
    m = MotionMapper(limits)
    out = m.step(np.full((25, 3), np.nan), 0.0, tracking=np.zeros(25, dtype=np.int8))
    assert set(out.held) == set(CHAIN_NAMES)
    assert out.angles["LShoulderPitch"] == pytest.approx(np.pi / 2)
    assert out.angles["LElbowRoll"] == limits["LElbowRoll"][1]  # 0 is outside NAO's LElbowRoll range
    assert all(np.isfinite(v) for v in out.angles.values())


def lifting_sequence(nao):
    """1 s at 30 Hz: standing, then the left foot lifted 8 cm from frame 10 (with the knee bent)."""
    frames = []
    for k in range(30):
        q = dict(POSE)
        p = to_camera(nao.pose(q))
        if k >= 10:
            for name in ("KneeLeft", "AnkleLeft", "FootLeft"):
                p[J[name]] += np.array([0.0, 0.08, 0.0])
        frames.append(p)
    seq = SkeletonSequence.from_positions(np.stack(frames), 30.0)
    hands = np.full(30, HandState.UNKNOWN, dtype=np.int8)
    hands[5:] = HandState.CLOSED
    return SkeletonSequence(seq.positions, seq.tracking, seq.times, hands, seq.hand_right,
                            seq.hand_left_confidence, seq.hand_right_confidence)


def test_lifting_a_foot_switches_to_single_support_on_the_third_loop_with_a_reason(nao, limits):
    """Left foot 8 cm up from frame 10: the change to single-right support happens at frame 12, once."""
    out = MotionMapper(limits).map_sequence(lifting_sequence(nao))
    assert [(t, c.mode) for t, c in out.changes] == [(12, SupportMode.SINGLE_RIGHT)]
    assert "left foot" in out.changes[0][1].reason
    assert not out.legs_enabled[10:12].any() and out.legs_enabled[12:].all()
    lh = TARGET_JOINTS.index("LHand")
    assert out.angles[4, lh] == 1.0 and (out.angles[5:, lh] == 0.0).all()


def test_the_batch_path_equals_stepping_frame_by_frame(nao, limits):
    """map_sequence and 30 calls of step give the same targets, held chains and modes."""
    seq = lifting_sequence(nao)
    batch = MotionMapper(limits).map_sequence(seq)
    m = MotionMapper(limits)
    for t in range(len(seq)):
        r = m.step(seq.positions[t], float(seq.times[t]), seq.tracking[t], (seq.hand_left[t], seq.hand_right[t]))
        assert np.allclose([r.angles[n] for n in TARGET_JOINTS], batch.angles[t], atol=1e-12)
        assert r.mode == batch.modes[t]


def test_the_euler_method_is_selectable_and_reports_neglected_joints(nao, limits):
    """method='euler': an arm raised sideways (roll > 76 deg) is reported neglected and its target held."""
    m = MotionMapper(limits, MapperSettings(method="euler"))
    p = to_camera(nao.pose(POSE))
    first = m.step(p, 0.0)
    q = dict(POSE, LShoulderPitch=np.pi / 2, LShoulderRoll=1.5)  # past Table 1's 76 deg
    sk = to_camera(NaoSkeleton(nao.model).pose({k: v for k, v in q.items() if k != "LShoulderRoll"}))
    sh = sk[J["ShoulderLeft"]]
    out_dir = sh - sk[J["SpineShoulder"]]
    sk[J["ElbowLeft"]] = sh + 0.105 * (np.cos(1.5) * np.array([0, -1.0, 0]) + np.sin(1.5) * out_dir / np.linalg.norm(out_dir))
    sk[J["WristLeft"]] = sk[J["ElbowLeft"]] + (sk[J["ElbowLeft"]] - sh) * 0.5 + np.array([0, 0, -0.02])
    second = m.step(sk, 1 / 30)
    assert "LShoulderRoll" in second.neglected
    assert second.angles["LShoulderRoll"] == first.angles["LShoulderRoll"]


def test_an_unknown_method_is_refused_with_the_valid_choices():
    """MapperSettings(method='ik') names ga_lvvj and euler."""
    with pytest.raises(ValueError, match="ga_lvvj, euler"):
        MapperSettings(method="ik")


def test_ga_lvvj_targets_equal_the_pose_in_double_support(nao, limits):
    """Standing pose, feet level: the mapper's arm and leg targets are the generating angles."""
    out = MotionMapper(limits).step(to_camera(nao.pose(POSE)), 0.0)
    for n in JOINTS:
        assert out.angles[n] == pytest.approx(POSE.get(n, 0.0), abs=1e-9), n


def test_a_walk_command_is_sent_only_in_walking_mode():
    """FrameTargets.walk: a loop step meeting the thresholds is the command in walking mode, none in single support."""
    from services.motion_mapping.locomotion import LocomotionStep
    from services.motion_mapping.mapper import FrameTargets

    step = LocomotionStep(0.5, 0.2, 0.0, 0.2, 0.2, turn=True, move=True)
    walking = FrameTargets({}, (), (), "", SupportMode.WALKING, None, step)
    single = walking._replace(mode=SupportMode.SINGLE_LEFT)
    still = walking._replace(locomotion=step._replace(turn=False, move=False))
    assert walking.walk is step and single.walk is None and still.walk is None
