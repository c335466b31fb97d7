"""DDPG + HER on a tiny 3-D point-mass goal env: learning, relabelling, determinism, resume, policy file."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import gymnasium as gym
from gymnasium import spaces

from services.policy_inference.ddpg import DDPGConfig
from services.policy_inference.her import HerBuffer
from services.policy_inference.policy import Policy
from services.policy_inference.train import TrainConfig, evaluate, rollout, train

TOL = 0.05


class PointGoalEnv(gym.Env):
    """A point in [-0.5, 0.5]^3 moved by up to 0.1 per axis per step; sparse reward, 20 steps."""

    metadata: dict = {"render_modes": []}

    def __init__(self) -> None:
        box = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.pos = np.zeros(3, np.float32)
        self.goal = np.zeros(3, np.float32)
        self.t = 0

    def _obs(self) -> dict:
        return {"observation": self.pos.copy(), "achieved_goal": self.pos.copy(), "desired_goal": self.goal.copy()}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = self.np_random.uniform(-0.5, 0.5, 3).astype(np.float32)
        self.goal = self.np_random.uniform(-0.5, 0.5, 3).astype(np.float32)
        self.t = 0
        return self._obs(), {}

    def compute_reward(self, achieved_goal, desired_goal, info):
        # info is used (step index) so the test sees the buffer hands the right info to each sample.
        d = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(d > TOL).astype(np.float32)

    def step(self, action):
        self.pos = np.clip(self.pos + 0.1 * np.clip(action, -1, 1), -0.5, 0.5).astype(np.float32)
        self.t += 1
        info = {"is_success": float(np.linalg.norm(self.pos - self.goal) <= TOL), "t": self.t}
        reward = float(self.compute_reward(self.pos, self.goal, info))
        return self._obs(), reward, False, self.t >= 20, info


SMALL = DDPGConfig(hidden=(64, 64), batch_size=128)


def random_success(n: int = 100) -> float:
    env, rng = PointGoalEnv(), np.random.default_rng(1)
    ok = [rollout(env, lambda ob: rng.uniform(-1, 1, 3), 10_000_000 + i, 20)["final_info"]["is_success"]
          for i in range(n)]
    return float(np.mean(ok))


def test_short_seeded_run_beats_random_policy_by_a_clear_margin(tmp_path):
    """After 6 000 steps the greedy policy reaches ≥ 50 % of held-out goals; random reaches < 10 %."""
    cfg = TrainConfig(steps=6_000, seed=3, eval_every=6_000, eval_episodes=100, ddpg=SMALL)
    result = train(PointGoalEnv, cfg, tmp_path, progress=False)
    baseline = random_success()
    assert baseline < 0.1
    assert result.rows[-1]["success"] >= 0.5
    assert result.rows[-1]["success"] >= baseline + 0.4


def filled_buffer(k: int = 4) -> HerBuffer:
    env = PointGoalEnv()
    buf = HerBuffer(50, 20, 3, 3, 3, env.compute_reward, n_sampled_goal=k)
    rng = np.random.default_rng(0)
    for i in range(30):
        ep = rollout(env, lambda ob: rng.uniform(-1, 1, 3), i, 20)
        n = 5 + i % 16  # variable lengths, as collisions make them
        buf.store_episode(ep["obs"][: n + 1], ep["ag"][: n + 1], ep["goal"], ep["action"][:n],
                          ep["reward"][:n], ep["terminal"][:n], ep["infos"][:n])
    return buf


def test_relabelled_goals_come_from_the_same_episode_at_later_or_equal_steps():
    """Every relabelled goal equals ag[t'] of the sampled episode with t < t' ≤ its length."""
    buf = filled_buffer()
    idx = buf.sample_index(20_000, np.random.default_rng(1))
    batch = buf.gather(idx)
    rel = idx.goal_t >= 0
    assert np.all(idx.t < buf.length[idx.episode])
    assert np.all(idx.goal_t[rel] > idx.t[rel]) and np.all(idx.goal_t[rel] <= buf.length[idx.episode[rel]])
    np.testing.assert_array_equal(batch.goal[rel], buf.ag[idx.episode[rel], idx.goal_t[rel]])
    np.testing.assert_array_equal(batch.goal[~rel], buf.goal[idx.episode[~rel]])
    assert abs(rel.mean() - 0.8) < 0.02  # k = 4 → future with probability 4/5
    # next state really is the one after the sampled one (episode step t+1)
    np.testing.assert_array_equal(batch.ag_next, buf.ag[idx.episode, idx.t + 1])


def test_relabelled_rewards_equal_compute_reward_of_the_new_goal_and_info_follows_the_step():
    """Rewards match compute_reward(ag_{t+1}, g'), and each sample's info is that of step t."""
    buf, env = filled_buffer(), PointGoalEnv()
    seen = []
    def spy(ag, g, infos):
        seen.append(np.array([i["t"] for i in infos]))
        return env.compute_reward(ag, g, infos)
    buf.compute_reward = spy
    idx = buf.sample_index(5_000, np.random.default_rng(2))
    batch = buf.gather(idx)
    expected = -(np.linalg.norm(batch.ag_next - batch.goal, axis=1) > TOL).astype(np.float32)
    np.testing.assert_array_equal(batch.reward, expected)
    np.testing.assert_array_equal(seen[0], idx.t + 1)  # env's info["t"] after step t is t+1
    # relabelling with the very next achieved goal must always count as success
    nxt = (idx.goal_t == idx.t + 1)
    assert nxt.sum() > 100 and np.all(batch.reward[nxt] == 0.0)


def test_success_terminal_is_recomputed_for_each_relabelled_goal():
    """With success_radius, a sample is terminal exactly when ag_{t+1} is within it of its (new) goal."""
    buf = filled_buffer()
    buf.success_radius = TOL
    idx = buf.sample_index(5_000, np.random.default_rng(3))
    batch = buf.gather(idx)
    near = np.linalg.norm(batch.ag_next - batch.goal, axis=1) <= TOL
    np.testing.assert_array_equal(batch.terminal, near | buf.terminal[idx.episode, idx.t])
    nxt = idx.goal_t == idx.t + 1  # relabelled with the very next achieved goal: always reached
    assert nxt.sum() > 100 and batch.terminal[nxt].all()
    assert (~batch.terminal).sum() > 1000  # not everything: the flag depends on the goal
    buf.success_radius = None
    assert not buf.gather(idx).terminal[nxt & ~buf.terminal[idx.episode, idx.t]].any()


def test_evaluation_with_stop_on_success_counts_a_reach_at_any_step():
    """An agent that goes to the goal for 12 steps, then runs off: a success at any step, not at the end."""
    class ReachThenLeave:
        calls = 0

        def act(self, obs, ag, goal, rng=None):
            self.calls += 1
            return np.clip((goal - ag) / 0.1, -1, 1) if self.calls % 20 < 12 else np.ones(3)

    at_end, _, _ = evaluate(PointGoalEnv(), ReachThenLeave(), 10, 0, 20)
    any_step, dist, _ = evaluate(PointGoalEnv(), ReachThenLeave(), 10, 0, 20, stop_on_success=True)
    assert at_end <= 0.2 and any_step >= 0.9
    assert np.median(dist) <= TOL  # the distance is taken where the episode is cut


def run(tmp_path, steps, resume=False, seed=5):
    cfg = TrainConfig(steps=steps, seed=seed, eval_every=400, eval_episodes=5, checkpoint_every=400,
                      updates_per_episode=5, ddpg=SMALL)
    return train(PointGoalEnv, cfg, tmp_path, resume=resume, progress=False)


def actor_params(result) -> list[torch.Tensor]:
    return [p.detach().clone() for p in result.agent.actor.parameters()]


def test_same_seed_gives_identical_training_and_another_seed_does_not(tmp_path):
    a, b, c = run(tmp_path / "a", 800), run(tmp_path / "b", 800), run(tmp_path / "c", 800, seed=6)
    assert all(torch.equal(x, y) for x, y in zip(actor_params(a), actor_params(b)))
    assert [r["final_dist_mean_m"] for r in a.rows] == [r["final_dist_mean_m"] for r in b.rows]
    assert not all(torch.equal(x, y) for x, y in zip(actor_params(a), actor_params(c)))


def test_resume_from_checkpoint_continues_exactly_as_an_uninterrupted_run(tmp_path):
    full = run(tmp_path / "full", 1_200)
    run(tmp_path / "part", 800)
    resumed = run(tmp_path / "part", 1_200, resume=True)
    assert resumed.steps == 1_200
    assert all(torch.equal(x, y) for x, y in zip(actor_params(full), actor_params(resumed)))
    assert [r["critic_loss"] for r in full.rows] == [r["critic_loss"] for r in resumed.rows]


def test_saved_policy_acts_like_the_trained_actor(tmp_path):
    """policy.py's numpy forward pass reproduces the torch actor (incl. normalisation, scaling)."""
    result = run(tmp_path, 400)
    policy = Policy.load(tmp_path / "policy")
    env = PointGoalEnv()
    ob, _ = env.reset(seed=0)
    for _ in range(10):
        want = result.agent.act(ob["observation"], ob["achieved_goal"], ob["desired_goal"])
        np.testing.assert_allclose(policy.act(ob), want, atol=1e-5)
        ob, *_ = env.step(want)
    success, _, ended = evaluate(env, result.agent, 3, 0, 20)
    assert ended == 0.0
    assert 0.0 <= success <= 1.0


def test_loading_a_folder_without_a_policy_raises_model_error(tmp_path):
    from shared.errors import ModelError
    with pytest.raises(ModelError, match="actor.pt"):
        Policy.load(tmp_path)


def quarter_turn(v: np.ndarray, k: int) -> np.ndarray:
    c, s = np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)
    out = v.copy()
    out[..., 0], out[..., 1] = c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]
    return out


def test_quarter_turned_copies_of_a_state_have_one_canonical_form():
    """Turning goal, achieved goal and obs positions by k·90° (base joint shifted by its offset) changes nothing."""
    from services.policy_inference.ddpg import Z4Symmetry, canonicalize
    z4 = Z4Symmetry(positions=(0, 7), joint=3)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(200, 10)).astype(np.float32)
    goal = np.abs(rng.normal(size=(200, 3))).astype(np.float32) + 0.01  # quadrant I
    ag = rng.normal(size=(200, 3)).astype(np.float32)
    ref = canonicalize(obs, ag, goal, z4)
    np.testing.assert_allclose(ref[2], goal, atol=1e-6)  # quadrant I is left alone
    for k in range(1, 4):
        o = obs.copy()
        o[:, 0:3], o[:, 7:10] = quarter_turn(obs[:, 0:3], k), quarter_turn(obs[:, 7:10], k)
        o[:, 3] += z4.joint_offsets[k]
        got = canonicalize(o, quarter_turn(ag, k), quarter_turn(goal, k), z4)
        for a, b in zip(got, ref):
            np.testing.assert_allclose(a, b, atol=1e-5)


def test_saved_policy_with_symmetry_matches_the_torch_actor(tmp_path):
    """With Z4Symmetry on, policy.json carries it and the numpy policy still equals the actor."""
    from services.policy_inference.ddpg import Z4Symmetry
    cfg = TrainConfig(steps=200, seed=1, eval_every=200, eval_episodes=2, updates_per_episode=2,
                      ddpg=DDPGConfig(hidden=(32, 32), z4=Z4Symmetry(positions=(0,), joint=None)))
    result = train(PointGoalEnv, cfg, tmp_path, progress=False)
    policy = Policy.load(tmp_path / "policy")
    env = PointGoalEnv()
    for seed in range(8):
        ob, _ = env.reset(seed=seed)
        np.testing.assert_allclose(policy.act(ob), result.agent.act(ob["observation"], ob["achieved_goal"],
                                                                     ob["desired_goal"]), atol=1e-5)


def test_saved_policy_with_the_log_distance_feature_matches_the_torch_actor(tmp_path):
    """log_distance adds one input, ln of the goal distance; policy.json carries its stats and the
    numpy policy still equals the actor."""
    from services.policy_inference.ddpg import log_distance
    cfg = TrainConfig(steps=200, seed=1, eval_every=200, eval_episodes=2, updates_per_episode=2,
                      ddpg=DDPGConfig(hidden=(32, 32), log_distance=True))
    result = train(PointGoalEnv, cfg, tmp_path, progress=False)
    assert result.agent.actor[0].in_features == 3 + 3 + 3 + 1
    policy = Policy.load(tmp_path / "policy")
    assert policy.log_distance and policy.dist_std[0] > 0
    env = PointGoalEnv()
    for seed in range(8):
        ob, _ = env.reset(seed=seed)
        np.testing.assert_allclose(policy.act(ob), result.agent.act(ob["observation"], ob["achieved_goal"],
                                                                     ob["desired_goal"]), atol=1e-5)
    np.testing.assert_allclose(log_distance(np.zeros(3), np.array([0.0, 3.0, 4.0])), [np.log(5.0)], rtol=1e-6)
    np.testing.assert_allclose(log_distance(np.zeros(3), np.zeros(3)), [np.log(1e-3)], rtol=1e-6)


def test_the_single_observation_path_equals_the_batch_path_bit_for_bit():
    """Policy.act's scalar Z4 turn and one-shot normalisation give the same features and actions as
    the batch path, in every quadrant (the committed reach policy: Z4 with the base joint offset)."""
    from pathlib import Path

    from services.policy_inference.env import ReachEnv
    policy = Policy.load(Path(__file__).resolve().parents[2] / "models" / "policies" / "jaco2_reach")
    assert policy._z4 is not None and policy._z4[1] is not None
    env, rng = ReachEnv(), np.random.default_rng(0)
    quadrants = set()
    for seed in range(40):
        ob, _ = env.reset(seed=seed)
        for _ in range(3):
            o, a, g = (np.asarray(ob[k], np.float32) for k in ("observation", "achieved_goal", "desired_goal"))
            quadrants.add((bool(g[0] >= 0), bool(g[1] >= 0)))
            assert np.array_equal(policy._features_one(o, a, g), policy.features(o, a, g))
            batch = policy.action_mid + policy.action_half * policy.act_normalized(o[None], a[None], g[None])[0]
            assert np.array_equal(policy.act(ob), batch)
            ob, *_ = env.step(rng.uniform(-1, 1, 6))
    assert len(quadrants) == 4
