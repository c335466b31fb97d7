"""Head, wrist-yaw and hand mapping (seed 2 §3.3-3.4) against NAO poses and scripted hand states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.evaluation.nao_links import NaoSkeleton, nao_joint_limits, to_camera
from services.motion_mapping.head_hands import HAND_CLOSED, HAND_OPEN, hand_value, hand_values, head_angles, wrist_yaw
from shared.skeleton import HandState


@pytest.fixture(scope="module")
def nao():
    return NaoSkeleton.default()


def _pose(rng, limits):
    q = {n: rng.uniform(*limits[n]) for n in ("LShoulderPitch", "LShoulderRoll", "RShoulderPitch", "RShoulderRoll",
                                              "HeadPitch", "LWristYaw", "RWristYaw")}
    q["LElbowRoll"], q["RElbowRoll"] = rng.uniform(-1.5, -0.2), rng.uniform(0.2, 1.5)
    q["LElbowYaw"], q["RElbowYaw"] = rng.uniform(-2, 1.5), rng.uniform(-1.5, 2)
    return q


def test_head_pitch_and_wrist_yaw_are_recovered_from_the_nao_points(nao):
    """HeadPitch and both WristYaws that posed the NAO come back to 1e-9 rad (HeadYaw from points: 0)."""
    limits = nao_joint_limits(nao.model)
    rng = np.random.default_rng(21)
    for _ in range(50):
        q = _pose(rng, limits)
        p = to_camera(nao.pose(q), yaw=rng.uniform(-3, 3))
        yaw, pitch = head_angles(p)
        lw, rw = wrist_yaw(p)
        assert yaw == 0.0 and pitch == pytest.approx(q["HeadPitch"], abs=1e-9)
        assert lw == pytest.approx(q["LWristYaw"], abs=1e-9) and rw == pytest.approx(q["RWristYaw"], abs=1e-9)


def test_a_face_turned_left_and_down_gives_positive_yaw_and_pitch(nao):
    """Face quaternion: turned 0.4 rad to the person's left, 0.2 rad down -> HeadYaw 0.4, HeadPitch 0.2."""
    p = to_camera(nao.pose({}))  # person faces the sensor; camera up = +y
    # gaze at identity is -z; +0.4 rad about +y turns it to (-sin 0.4, 0, -cos 0.4): toward -x, the person's left
    yaw_q = np.array([math.cos(0.2), 0.0, math.sin(0.2), 0.0])
    # -0.2 rad about +x turns the gaze to (0, -sin 0.2, -cos 0.2): down
    pitch_q = np.array([math.cos(-0.1), math.sin(-0.1), 0.0, 0.0])
    w1, v1 = yaw_q[0], yaw_q[1:]
    w2, v2 = pitch_q[0], pitch_q[1:]
    q = np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])  # yaw after pitch
    yaw, pitch = head_angles(p, q)
    assert float(yaw) == pytest.approx(0.4, abs=1e-9) and float(pitch) == pytest.approx(0.2, abs=1e-9)


def test_hands_open_and_close_with_the_kinect_and_hold_otherwise():
    """OPEN -> 1, CLOSED -> 0; UNKNOWN, NOT_TRACKED, LASSO keep the last value (streaming and batch agree)."""
    states = [HandState.UNKNOWN, HandState.CLOSED, HandState.LASSO, HandState.NOT_TRACKED, HandState.OPEN, HandState.UNKNOWN]
    expect = [HAND_OPEN, HAND_CLOSED, HAND_CLOSED, HAND_CLOSED, HAND_OPEN, HAND_OPEN]
    v, out = HAND_OPEN, []
    for s in states:
        v = hand_value(s, v)
        out.append(v)
    assert out == expect
    assert hand_values(np.array(states, dtype=np.int8)).tolist() == expect
