"""Reach rollout: goal validation, waypoint bounds, kinematic consistency, rule bookkeeping, DLS baseline."""

import numpy as np
import pytest
from scipy.optimize import minimize

from services.policy_inference import rules
from services.policy_inference.env import SEED_START_POSE, ReachEnv, WorkingRegion
from services.policy_inference.evaluate import SEED_TARGETS
from services.policy_inference.rollout import (
    ARM_REACH_M,
    END_RULES,
    HUMAN_RULES,
    GoalRejected,
    ReachPlanner,
    RolloutSettings,
    Workspace,
    dls_policy,
    rollout,
)
from shared.errors import MimicError
from shared.robots.jaco2 import Jaco2Kinematics, joint_limits


@pytest.fixture(scope="module")
def dls_planner():
    env = ReachEnv()
    return ReachPlanner(dls_policy(env))


def _still(obs):
    return np.zeros(6)


def test_arm_reach_constant_bounds_random_poses_and_is_attained():
    """No random pose puts the end effector farther than ARM_REACH_M from X2; an optimiser gets within 1 mm of it."""
    kin = Jaco2Kinematics()
    rng = np.random.default_rng(0)
    dist = lambda q: np.linalg.norm(np.subtract(*kin.points_array(q)[[6, 1]]))  # noqa: E731
    worst = max(dist(q) for q in rng.uniform(0, 2 * np.pi, (3000, 6)))
    assert worst <= ARM_REACH_M + 1e-4
    best = max(-minimize(lambda x: -dist(np.r_[0.0, x]), rng.uniform(0, 2 * np.pi, 5), method="Nelder-Mead",
                         options={"maxiter": 3000, "xatol": 1e-7, "fatol": 1e-9}).fun for _ in range(4))
    assert best >= ARM_REACH_M - 1e-3


@pytest.mark.parametrize(
    "goal, reason",
    [((np.nan, 0.3, 0.5), "non_finite"), ((0.3, np.inf, 0.5), "non_finite"), ((0.3, 0.5), "malformed"),
     ("far", "malformed"), ([[0.3, 0.3, 0.3]], "malformed"), ((0.0, 0.0, 1.3), "beyond_reach"),
     ((0.9, 0.4, 0.3), "beyond_reach"), ((0.03, -0.02, 0.2), "inside_base_column"), ((0.5, 0.3, 0.0), "below_table"),
     ((0.4, -0.4, -0.2), "below_table")],
)
def test_unreachable_or_malformed_goals_are_rejected_with_their_reason(goal, reason):
    """Each bad goal raises GoalRejected (a MimicError) naming why."""
    with pytest.raises(GoalRejected) as err:
        Workspace().validate(goal)
    assert err.value.reason == reason and isinstance(err.value, MimicError) and reason in str(err.value)


def test_working_region_targets_and_the_seed_targets_are_accepted():
    """Every target the env samples, G1–G4 and a point straight above the shoulder pass validation."""
    region, rng, ws = WorkingRegion(), np.random.default_rng(4), Workspace()
    goals = [region.sample(rng, k) for k in rules.OCTANTS for _ in range(50)]
    for g in [*goals, *SEED_TARGETS.values(), (0.0, 0.0, 1.0)]:
        np.testing.assert_array_equal(ws.validate(g), np.asarray(g, float))


def test_a_rejected_goal_takes_no_step(dls_planner):
    """plan() raises before rolling out: the env's previous episode is untouched."""
    before = dls_planner.plan(SEED_TARGETS["G1"])
    q_before = dls_planner.env._q.copy()
    with pytest.raises(GoalRejected):
        dls_planner.plan((2.0, 0.0, 0.3))
    np.testing.assert_array_equal(dls_planner.env._q, q_before)
    assert before.success


def test_waypoints_start_at_the_octant_pose_and_move_at_most_the_step_bound(dls_planner):
    """Φ row 0 is the seed start turned by the octant's joint-1 rotation; |Δq| ≤ 0.15 rad; joints 2, 3 in limits."""
    limits = joint_limits()
    for name, goal in SEED_TARGETS.items():
        r = dls_planner.plan(goal)
        k = int(rules.octant(np.array(goal)))
        expected = np.array(SEED_START_POSE) + [rules.OCTANT_JOINT1_ROTATION[k], 0, 0, 0, 0, 0]
        np.testing.assert_allclose(r.waypoints[0], expected)
        assert r.octant == k and 1 <= r.steps <= 20 and r.waypoints.shape == (r.steps + 1, 6)
        assert np.all(np.abs(np.diff(r.waypoints, axis=0)) <= 0.15 + 1e-12)
        assert np.all(r.waypoints[:, 1:3] >= limits.lower[1:3] - 1e-12)
        assert np.all(r.waypoints[:, 1:3] <= limits.upper[1:3] + 1e-12)


def test_recorded_positions_angles_and_error_match_independent_forward_kinematics(dls_planner):
    """End effector, X3..X6, α1′/α2′, distance and final error all follow from Φ by Jaco2Kinematics."""
    kin = Jaco2Kinematics()
    r = dls_planner.plan(SEED_TARGETS["G2"])
    pts = np.array([kin.points_array(q) for q in r.waypoints])
    np.testing.assert_allclose(r.end_effector_m, pts[:, 6], atol=1e-12)
    np.testing.assert_allclose(r.arm_points_m, pts[:, 2:6], atol=1e-12)
    a1, a2 = rules.arm_angles(pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3])
    np.testing.assert_allclose(r.alpha, np.stack([a1, a2], 1), atol=1e-9)
    dist = np.linalg.norm(pts[:, 6] - r.goal, axis=1)
    np.testing.assert_allclose(r.distance_m, dist, atol=1e-12)
    assert r.final_error_m == pytest.approx(dist[-1], abs=1e-12)
    assert r.success == (dist[-1] <= 0.01)


def test_rule_summaries_agree_with_the_per_waypoint_rule_table(dls_planner):
    """held_every_step = all of rows 1..N; held_at_end = last row; held_from_step = start of the final run of holds."""
    for goal in SEED_TARGETS.values():
        r = dls_planner.plan(goal)
        for i, k in enumerate(END_RULES):
            assert r.held_at_end[k] == r.rules[-1, i]
        for k in HUMAN_RULES:
            col = r.rules[:, END_RULES.index(k)]
            assert r.held_every_step[k] == bool(col[1:].all())
            start = r.held_from_step[k]
            if start is None:
                assert not col[-1]
            else:
                assert col[start:].all() and (start == 0 or not col[start - 1])
            first = np.flatnonzero(col)
            assert r.kept_once_held[k] == bool(len(first) and col[first[0]:].all())
        assert r.humanlike == (r.success and r.held_at_end["all_hold"] and all(r.held_every_step.values()))


def test_beta_rule_column_is_the_wrist_azimuth_threshold(dls_planner):
    """beta_ok at a waypoint ⇔ the azimuths of the goal and X5 differ by ≤ 0.01 rad."""
    r = dls_planner.plan(SEED_TARGETS["G3"])
    x5 = r.arm_points_m[:, 2]
    diff = np.arctan2(r.goal[1], r.goal[0]) - np.arctan2(x5[:, 1], x5[:, 0])
    beta = np.abs((diff + np.pi) % (2 * np.pi) - np.pi)
    np.testing.assert_allclose(r.beta1, beta, atol=1e-12)
    np.testing.assert_array_equal(r.rules[:, END_RULES.index("beta_ok")], beta <= 0.01)


def test_dls_baseline_reaches_most_working_region_targets_within_one_centimetre():
    """The DLS controller converges: ≥ 90 % of 24 sampled targets end within 1 cm, with no collision."""
    planner = ReachPlanner(dls_policy(ReachEnv()))
    rng = np.random.default_rng(7)
    results = [planner.plan(WorkingRegion().sample(rng, k)) for k in rules.OCTANTS for _ in range(6)]
    assert np.mean([r.success for r in results]) >= 0.9
    assert not any(r.collision for r in results)


def test_dls_action_lies_in_the_box_and_decreases_the_distance_to_first_order():
    """Each DLS action is in [−1, 1]^6 with a saturated joint, and a small step along it shortens ‖X_G − X_E‖."""
    env = ReachEnv()
    act = dls_policy(env)
    kin = Jaco2Kinematics()
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        a = act(obs)
        assert np.all(np.abs(a) <= 1.0 + 1e-6) and np.max(np.abs(a)) == pytest.approx(1.0, abs=1e-6)
        q = obs["observation"][3:9]
        d0 = np.linalg.norm(kin.points_array(q)[6] - obs["desired_goal"])
        d1 = np.linalg.norm(kin.points_array(q + 1e-4 * a)[6] - obs["desired_goal"])
        assert d1 < d0
        obs, *_ = env.step(a)


def test_stop_on_reached_ends_at_the_first_waypoint_within_one_centimetre():
    """With stop_on='reached' only the last waypoint is within 1 cm (and the rollout is shorter than T)."""
    env = ReachEnv()
    r = rollout(env, dls_policy(env), np.array(SEED_TARGETS["G1"]), stop_on="reached")
    assert r.distance_m[-1] <= 0.01 and np.all(r.distance_m[:-1] > 0.01) and r.steps < 20


def test_a_still_policy_runs_all_twenty_steps_and_fails():
    """A policy that never moves keeps the start pose for T = 20 steps and is not a success."""
    r = ReachPlanner(_still).plan(SEED_TARGETS["G4"])
    assert r.steps == 20 and not r.success and not r.collision
    np.testing.assert_array_equal(r.waypoints, np.repeat(r.waypoints[:1], 21, axis=0))


def test_collision_ends_the_rollout_as_a_failure():
    """Driving joint 2 down into the table stops the rollout at the colliding waypoint, success False."""
    env = ReachEnv()
    r = rollout(env, lambda obs: np.array([0, -1.0, 0, 0, 0, 0]), np.array([0.5, 0.3, 0.3]),
                start_pose=np.array([0.0, 1.2, np.pi, 0.0, np.pi, 0.0]))
    assert r.collision and not r.success and r.steps == 1


def test_objects_with_an_act_method_are_policies_and_others_are_refused():
    """ReachPlanner accepts obj.act(obs); a non-callable raises MimicError; a bad stop_on raises MimicError."""

    class Actor:
        def act(self, obs):
            return np.zeros(6)

    assert ReachPlanner(Actor()).plan(SEED_TARGETS["G1"]).steps == 20
    with pytest.raises(MimicError):
        ReachPlanner(42)
    with pytest.raises(MimicError):
        RolloutSettings(stop_on="sometimes")


def test_no_first_step_from_the_seed_start_brings_the_shoulder_angle_into_its_human_range():
    """From SEED_START_POSE (α1′ ≈ 0.30 rad) every action corner leaves α1′ < 0.59 after step 1, so
    'angles_ok at every step' is unattainable and the evaluation also reports 'kept once held'."""
    env = ReachEnv()
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6)).reshape(6, -1).T
    for k in rules.OCTANTS:
        for a in corners:
            env.reset(seed=k, options={"octant": k})
            *_, info = env.step(a)
            assert info["alpha1"] < 0.59 and not info["rules"]["angles_ok"]
