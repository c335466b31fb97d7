"""Seed 0's human-motion-rule rewards on hand-computed poses, bounds, and scalar/vector agreement."""

import math

import numpy as np
import pytest

from services.policy_inference import rules
from shared.robots.jaco2 import Jaco2Kinematics

P = rules.RewardParams()


def _state(x3=(0, 0.3, 0.5), wrists=((0, 0.4, 0.5),) * 3, alpha=(0.8, 0.8), omega=(0.1, 0.2), collided=False):
    w = np.asarray(wrists, dtype=float)
    return rules.pack_reward_state(np.asarray(x3, float), w[0], w[1], w[2], *alpha, *omega, collided)


def test_r1_is_minus_log_of_centimetres_and_zero_within_one():
    """r1 = −ln(100·d) beyond 1 cm (5 cm → −ln 5) and exactly 0 within 1 cm."""
    goal = np.array([0.3, 0.3, 0.5])
    assert rules.r1_distance(rules.scaled_distance(goal + [0.05, 0, 0], goal)) == pytest.approx(-math.log(5))
    assert rules.r1_distance(rules.scaled_distance(goal + [0, 0.006, 0], goal)) == 0.0


def test_r2_is_zero_inside_the_human_ranges_and_arctan_outside():
    """r2 = 0 for α′ inside [0.59, 1.30] × [0.14, 1.56]; α1′ = 1.50 gives −0.5·(2/π)·atan(0.2)."""
    assert rules.r2_arm_angles(0.59, 1.56) == 0.0
    assert rules.r2_arm_angles(1.50, 1.0) == pytest.approx(-0.5 * 2 / math.pi * math.atan(0.2))
    both = rules.r2_arm_angles(0.39, 0.04)  # 0.2 and 0.1 below the ranges
    assert both == pytest.approx(-(math.atan(0.2) + math.atan(0.1)) / math.pi)


def test_arm_angles_of_a_vertical_and_a_right_angle_arm():
    """A straight vertical arm has α1′ = α2′ = 0; a horizontal upper arm has α1′ = π/2."""
    x1, x2 = np.array([0, 0, 0.15]), np.array([0, 0, 0.28])
    a1, a2 = rules.arm_angles(x1, x2, x2 + [0, 0, 0.41], x2 + [0, 0, 0.62])
    assert a1 == pytest.approx(0) and a2 == pytest.approx(0)
    a1, a2 = rules.arm_angles(x1, x2, x2 + [0.41, 0, 0], x2 + [0.41, 0.2, 0])
    assert a1 == pytest.approx(math.pi / 2) and a2 == pytest.approx(math.pi / 2)


def test_arm_angles_on_the_model_follow_joints_2_and_3():
    """On the Jaco2, cos α1′ = cos(q2 − π)·cos ε and cos α2′ = cos(q3 − π)·cos δ.

    ε = atan(1.6 mm / 118.75 mm) and δ = atan(11.4 mm / D3) are the lateral ring offsets (along the
    joint axes, out of the arm's plane) of the shoulder column and the forearm.
    """
    kin = Jaco2Kinematics()
    eps = math.atan2(0.0016, 0.2755 - 0.15675)
    delta = math.atan2(0.0114, 0.2073)
    for lean, bend in ((0.7, 0.9), (0.3, 1.4), (1.1, 0.2)):
        p = kin.points(np.array([0.4, math.pi - lean, math.pi + bend, 0.3, 1.0, 0.0]))
        a1, a2 = rules.arm_angles(p.x1, p.x2, p.x3, p.x4)
        assert math.cos(a1) == pytest.approx(math.cos(lean) * math.cos(eps), abs=1e-9)
        assert math.cos(a2) == pytest.approx(math.cos(bend) * math.cos(delta), abs=1e-9)


def test_r3_is_zero_when_the_wrist_leads_and_weighted_when_it_lags():
    """Octant I (front +y): a wrist point 0.1 m behind the elbow costs ω·(1 − e^−0.1); II uses −x."""
    x3 = np.array([0.0, 0.3, 0.5])
    ahead = np.array([[0, 0.4, 0.5]] * 3)
    assert rules.r3_elbow_wrist(x3, ahead, 1) == 0.0
    lag = ahead.copy()
    lag[0, 1] = 0.2
    assert rules.r3_elbow_wrist(x3, lag, 1) == pytest.approx(-0.6 * (1 - math.exp(-0.1)))
    # octant II: front is −x; the same points (all x = 0) are level, hence no penalty
    assert rules.r3_elbow_wrist(x3, lag, 2) == 0.0
    x3_ii = np.array([-0.3, 0.1, 0.5])
    wrists_ii = np.array([[-0.4, 0.1, 0.5], [-0.25, 0.1, 0.5], [-0.5, 0.1, 0.5]])
    assert rules.r3_elbow_wrist(x3_ii, wrists_ii, 2) == pytest.approx(-0.2 * (1 - math.exp(-0.05)))


def test_octants_follow_the_signs_of_x_and_y():
    """I: x≥0,y≥0; II: x<0,y≥0; III: x<0,y<0; IV: x≥0,y<0."""
    goals = np.array([[0.3, 0.2, 0.5], [-0.3, 0.2, 0.5], [-0.3, -0.2, 0.5], [0.3, -0.2, 0.5]])
    np.testing.assert_array_equal(rules.octant(goals), [1, 2, 3, 4])


def test_joint_1_octant_rotation_carries_octant_one_into_each_octant():
    """Turning joint 1 by 0, −90°, 180°, 90° moves an octant-I hand into octants I, II, III, IV."""
    kin = Jaco2Kinematics()
    q = np.array([-math.pi / 4, math.pi - 0.65, math.pi + 1.45, -1.3, 0.0, 0.0])
    assert rules.octant(kin.points(q).end_effector) == 1
    for k, turn in rules.OCTANT_JOINT1_ROTATION.items():
        turned = q.copy()
        turned[0] += turn
        assert rules.octant(kin.points(turned).end_effector) == k


def test_beta1_is_the_wrapped_azimuth_difference():
    """β1′ of a 30° goal and a 20° wrist is 10°; across ±180° it wraps (179° vs −179° → 2°)."""
    az = lambda deg: np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg)), 0.4])
    assert rules.beta1(az(20), az(30)) == pytest.approx(math.radians(10))
    assert rules.beta1(az(-179), az(179)) == pytest.approx(math.radians(2))


def test_r4_is_zero_up_to_the_threshold_then_arctan():
    """r4 = 0 for β1′ ≤ 0.01 rad; β1′ = 0.51 gives −(2/π)·atan(0.5)."""
    assert rules.r4_wrist(0.01) == 0.0
    assert rules.r4_wrist(0.51) == pytest.approx(-2 / math.pi * math.atan(0.5))


def test_rt_is_ten_when_all_hold_minus_100_on_collision_else_weighted_sum():
    """rt: 10 when reached with every rule held; −100 on collision; Σ λ r otherwise."""
    goal = np.array([0.0, 0.5, 0.5])
    x5 = goal + [0, -0.1, 0]  # same azimuth as the goal: β1′ = 0
    good = _state(wrists=(goal + [0, -0.15, 0], x5, goal + [0, -0.05, 0]))
    assert rules.reward(goal + [0, 0, 0.005], goal, good)[0] == 10.0
    crash = _state(wrists=(goal, x5, goal), collided=True)
    assert rules.reward(goal, goal, crash)[0] == -100.0
    # Ω2 > Ω3 breaks the "less upper arm" rule: reward falls back to Σ λ r = 0 here
    lazy = _state(wrists=(goal + [0, -0.15, 0], x5, goal + [0, -0.05, 0]), omega=(0.3, 0.1))
    assert rules.reward(goal, goal, lazy)[0] == 0.0
    far = goal + [0.0, 0.0, 0.2]
    bad = _state(alpha=(1.5, 1.0), wrists=(goal + [0, -0.15, 0], x5, goal + [0, -0.05, 0]))
    terms = rules.evaluate(far, goal, bad)
    expected = -math.log(20) + terms.r2[0]
    assert terms.reward[0] == pytest.approx(expected, rel=1e-6)


def test_terms_are_bounded_in_minus_one_zero():
    """r2, r3, r4 stay in (−1, 0] for arbitrary poses and goals, as the seed requires."""
    rng = np.random.default_rng(0)
    n = 2000
    states = np.column_stack(
        [rng.normal(0, 1, (n, 12)), rng.uniform(0, 4, (n, 2)), rng.uniform(0, 3, (n, 2)), rng.integers(0, 2, n)]
    )
    terms = rules.evaluate(rng.normal(0, 1, (n, 3)), rng.normal(0, 1, (n, 3)), states)
    for r in (terms.r2, terms.r3, terms.r4):
        assert np.all(r <= 0.0) and np.all(r > -1.0)


def test_scalar_path_equals_vectorised_path_exactly():
    """evaluate_one (the env's step) and evaluate (HER's batch) agree bit for bit on rewards and rules."""
    rng = np.random.default_rng(3)
    n = 500
    states = np.column_stack(
        [rng.normal(0, 0.5, (n, 12)), rng.uniform(0, 2, (n, 2)), rng.uniform(0, 1, (n, 2)), rng.integers(0, 2, n)]
    )
    achieved = rng.normal(0, 0.5, (n, 3))
    desired = achieved + rng.normal(0, 0.02, (n, 3))
    batch = rules.evaluate(achieved, desired, states)
    for i in range(n):
        one = rules.evaluate_one(achieved[i].tolist(), desired[i].tolist(), states[i].tolist())
        assert one.reward == batch.reward[i]
        for name in ("reached", "angles_ok", "omega_ok", "order_ok", "beta_ok", "all_hold"):
            assert bool(getattr(one, name)) == bool(getattr(batch, name)[i]), name
