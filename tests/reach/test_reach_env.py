"""Reach environment: env checkers, HER relabelling consistency, determinism, limits, collisions."""

import warnings

import numpy as np
import pytest

from services.policy_inference import rules
from services.policy_inference.env import (
    OBSERVATION_SIZE,
    SHOULDER_M,
    START_POSE,
    ReachEnv,
    ReachSettings,
    state_vector,
)


def _rollout(env, actions, **reset_kwargs):
    obs, info = env.reset(**reset_kwargs)
    out = []
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        out.append((obs, r, terminated, truncated, info))
        if terminated or truncated:
            break
    return out


def test_passes_gymnasium_env_checker():
    """gymnasium.utils.env_checker.check_env accepts the env unchanged."""
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(ReachEnv())


def test_passes_stable_baselines3_env_checker():
    """stable_baselines3's check_env (GoalEnv checks: compute_reward single and vectorised) passes."""
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(ReachEnv(), warn=False)


def test_relabelled_rewards_equal_the_rewards_of_an_episode_run_for_that_goal():
    """compute_reward(ag_{t+1}, g′, info_t) equals what the env pays when g′ is the episode's goal.

    g′ are future achieved goals (HER "future") and goals of other episodes in other octants, so the
    goal-dependent terms (r1, β1′ of r4, the octant's front axis of r3) all change under relabelling.
    """
    env, replay = ReachEnv(), ReachEnv()
    rng = np.random.default_rng(0)
    foreign = [ReachEnv().reset(seed=s, options={"octant": k})[0]["desired_goal"] for s, k in ((1, 2), (2, 3), (3, 4))]
    checked = 0
    for episode in range(6):
        actions = rng.uniform(-1, 1, (20, 6))
        steps = _rollout(env, actions, seed=episode)
        start = env.reset(seed=episode)[1]["q"]
        achieved = np.array([s[0]["achieved_goal"] for s in steps])
        infos = [s[4] for s in steps]
        for t in range(len(steps)):
            goals = [achieved[f] for f in rng.integers(t, len(steps), 2)] + foreign
            relabelled = env.compute_reward(
                np.repeat(achieved[t : t + 1], len(goals), 0), np.array(goals), np.array([infos[t]] * len(goals))
            )
            for g, r in zip(goals, relabelled):
                again = _rollout(replay, actions[: t + 1], options={"goal": g, "start_pose": start})
                assert again[-1][1] == r
                checked += 1
    assert checked > 100


def test_single_compute_reward_equals_the_step_reward():
    """compute_reward on one transition reproduces the reward step returned."""
    env = ReachEnv()
    for obs, r, *_, info in _rollout(env, np.random.default_rng(1).uniform(-1, 1, (20, 6)), seed=5):
        assert env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == r


def test_same_seed_same_episode():
    """reset(seed) and the same actions give identical goals, observations and rewards."""
    actions = np.random.default_rng(2).uniform(-1, 1, (20, 6))
    a = _rollout(ReachEnv(), actions, seed=42)
    b = _rollout(ReachEnv(), actions, seed=42)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for key in ("observation", "achieved_goal", "desired_goal"):
            np.testing.assert_array_equal(x[0][key], y[0][key])
        assert x[1] == y[1]
    c = _rollout(ReachEnv(), actions, seed=43)
    assert not np.array_equal(a[0][0]["desired_goal"], c[0][0]["desired_goal"])


def test_episode_is_truncated_after_twenty_steps():
    """Without collision an episode lasts exactly T = 20 steps, ending truncated."""
    steps = _rollout(ReachEnv(), np.zeros((30, 6)), seed=0)
    assert len(steps) == 20 and steps[-1][3] and not steps[-1][2]


def test_a_step_rotates_each_joint_at_most_max_delta_and_respects_limits():
    """|Δq| ≤ 0.15 rad per step for every joint; joints 2 and 3 stay inside 47°–313°, 19°–341°."""
    env = ReachEnv()
    env.reset(seed=0)
    q = env.reset(seed=0)[1]["q"]
    rng = np.random.default_rng(3)
    for _ in range(20):
        *_, info = env.step(rng.choice([-5.0, 5.0], 6))  # out-of-bound actions are clipped
        assert np.all(np.abs(info["q"] - q) <= 0.15 + 1e-12)
        assert np.radians(47) - 1e-9 <= info["q"][1] <= np.radians(313) + 1e-9
        assert np.radians(19) - 1e-9 <= info["q"][2] <= np.radians(341) + 1e-9
        q = info["q"]


def test_omega_accumulates_the_absolute_rotations_of_joints_2_and_3():
    """observation[9:11] = Ω2, Ω3 = Σ|θ2|, Σ|θ3| over the episode (eq. 9)."""
    env = ReachEnv()
    env.reset(seed=0)
    env.step(np.array([0, 1.0, -0.5, 0, 0, 0]))
    obs, *_ = env.step(np.array([0, -1.0, 1.0, 0, 0, 0]))
    np.testing.assert_allclose(obs["observation"][9:11], [0.30, 0.225])
    assert obs["observation"].shape == (OBSERVATION_SIZE,)


def test_collision_with_the_table_pays_minus_100_and_ends_the_episode():
    """An arm bent down into the table collides: rt = −100, terminated."""
    env = ReachEnv()
    env.reset(seed=0, options={"start_pose": (0.0, 1.2, np.pi, 0.0, np.pi, 0.0)})
    _, r, terminated, _, info = env.step(np.array([0, -1.0, 0, 0, 0, 0]))
    assert info["collision"] and terminated and r == -100.0


def test_start_pose_is_collision_free_and_turned_by_the_octant():
    """For a target in octant k the episode starts with q1 = START q1 + rotation(k), no collision."""
    env = ReachEnv()
    for k in rules.OCTANTS:
        obs, info = env.reset(seed=k, options={"octant": k})
        assert rules.octant(obs["desired_goal"]) == k == info["octant"]
        assert info["q"][0] == pytest.approx(START_POSE[0] + rules.OCTANT_JOINT1_ROTATION[k])
        assert not info["collision"]
        assert rules.octant(obs["achieved_goal"]) == k


def test_sampled_targets_lie_in_the_working_region():
    """Targets sit 0.45–0.78 m from the shoulder, above 0.10 m, in the requested octant."""
    env = ReachEnv()
    for s in range(200):
        obs, info = env.reset(seed=s)
        g = obs["desired_goal"]
        assert 0.45 - 1e-9 <= np.linalg.norm(g - SHOULDER_M) <= 0.78 + 1e-9
        assert g[2] >= 0.10


def test_success_threshold_is_configurable():
    """is_success compares the hand-target distance with settings.success_threshold_m."""
    near = ReachEnv(ReachSettings(success_threshold_m=10.0))
    _, info = near.reset(seed=0)
    assert info["is_success"]
    _, info = ReachEnv().reset(seed=0)
    assert not info["is_success"] and info["distance_m"] > 0.01


def test_state_vector_is_the_seeds_state_with_recomputed_distance():
    """state_vector = [S_grip, S_goal, S_joint, S_dis] and S_dis follows a relabelled goal."""
    obs, _ = ReachEnv().reset(seed=0)
    s = state_vector(obs)
    assert s.shape == (13,)
    assert s[-1] == pytest.approx(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]), abs=1e-6)
    relabelled = dict(obs, desired_goal=obs["achieved_goal"])
    assert state_vector(relabelled)[-1] == 0.0


def test_elbow_folded_to_its_limit_is_not_a_collision_but_hand_in_the_base_is():
    """Joint 3 at 19° with the wrist in line is collision-free (as on the robot); the hand driven
    into the base column is a self-collision that ends the episode."""
    env = ReachEnv()
    for q2 in (2.8, np.pi, 3.44):
        _, info = env.reset(seed=0, options={"start_pose": (np.pi / 2, q2, 0.3317, 0.0, 0.0, 0.0)})
        assert not info["collision"]
    env.reset(seed=0, options={"start_pose": (0.0, 4.4, 0.35, 0.0, 0.0, 0.0)})
    _, r, terminated, _, info = env.step(np.array([0, 0.5, 0, 0, 0, 0]))
    assert info["collision"] and terminated and r == -100.0


def test_non_finite_or_misshaped_actions_are_rejected():
    """NaN or wrongly sized actions raise MimicError instead of corrupting the joint state."""
    from shared.errors import MimicError

    env = ReachEnv()
    env.reset(seed=0)
    with pytest.raises(MimicError):
        env.step(np.array([np.nan, 0, 0, 0, 0, 0]))
    with pytest.raises(MimicError):
        env.step(np.zeros(5))
    obs, *_ = env.step(np.zeros(6))
    assert np.all(np.isfinite(obs["observation"]))
