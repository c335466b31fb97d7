"""Learner-side rewards for the human rules: scaled rule terms, a reach reward, the rt = 10 bonus kept,
scaled and ramped in, the reach config's mapping of those options, and the training evaluation's rule rate."""

from __future__ import annotations

import numpy as np
import pytest

from services.policy_inference import rules
from services.policy_inference.env import ReachEnv
from services.policy_inference.train import TrainConfig, evaluate, learner_reward_fn, reach_config
from shared.errors import MimicError


def _state(x3=(0, 0.3, 0.5), wrists=((0, 0.4, 0.5),) * 3, alpha=(0.8, 0.8), omega=(0.1, 0.2), collided=False):
    w = np.asarray(wrists, dtype=float)
    return rules.pack_reward_state(np.asarray(x3, float), w[0], w[1], w[2], *alpha, *omega, collided)


GOAL = np.array([0.0, 0.5, 0.5])
X5 = GOAL + [0, -0.1, 0]  # on the goal's azimuth: β1′ = 0
LEADING = (GOAL + [0, -0.15, 0], X5, GOAL + [0, -0.05, 0])  # wrist points ahead of the elbow at y = 0.3


def _cases():
    """(achieved, reward state) rows: held (reached, every rule), reached with α1′ out of range,
    far with α′ out of range, collided."""
    near, far = GOAL + [0, 0, 0.005], GOAL + [0, 0, 0.2]
    states = [_state(wrists=LEADING), _state(wrists=LEADING, alpha=(0.3, 0.8)),
              _state(wrists=LEADING, alpha=(1.5, 2.0)), _state(wrists=LEADING, collided=True)]
    return np.array([near, near, far, near]), np.repeat(GOAL[None], 4, 0), np.array(states)


def test_scaled_rule_reward_is_rt_at_scale_one_and_scales_only_the_rule_terms():
    ag, goal, states = _cases()
    terms = rules.evaluate(ag, goal, states)
    assert np.array_equal(rules.scaled_rule_reward(terms), terms.reward)
    scaled = rules.scaled_rule_reward(terms, rule_scale=10.0)
    lam = rules.RewardParams().lambdas
    assert scaled[0] == 10.0 and scaled[3] == -100.0  # the bonus and the collision are kept
    rule_part = lam[1] * terms.r2 + lam[2] * terms.r3 + lam[3] * terms.r4
    assert rule_part[1] < 0 and rule_part[2] < 0
    assert scaled[1:3] == pytest.approx(lam[0] * terms.r1[1:3] + 10.0 * rule_part[1:3], rel=1e-6)
    # reach_reward replaces only "reached with some rule broken" (row 1)
    reach = rules.scaled_rule_reward(terms, reach_reward=3.0)
    assert reach[1] == 3.0 and reach[0] == 10.0 and reach[2] == terms.reward[2] and reach[3] == -100.0


def test_env_learner_reward_equals_compute_reward_by_default_on_a_real_episode():
    env = ReachEnv()
    ob, _ = env.reset(seed=4)
    rng = np.random.default_rng(4)
    ags, infos = [], []
    for _ in range(20):
        ob, _, terminated, _, info = env.step(rng.uniform(-1, 1, 6))
        ags.append(ob["achieved_goal"]), infos.append(info)
        if terminated:
            break
    ag, goal = np.array(ags), np.repeat(ob["desired_goal"][None], len(ags), 0)
    infos = np.array(infos, dtype=object)
    assert np.array_equal(env.learner_reward(ag, goal, infos), env.compute_reward(ag, goal, infos))
    relabelled = ag[::-1]  # another goal per row: the goal-dependent terms are recomputed
    assert np.array_equal(env.learner_reward(ag, relabelled, infos), env.compute_reward(ag, relabelled, infos))
    assert not np.array_equal(env.learner_reward(ag, goal, infos, rule_scale=5.0), env.compute_reward(ag, goal, infos))


class _Rewards:
    """A stand-in env whose compute_reward returns the infos it is given (the rewards to transform)."""

    class unwrapped:  # noqa: N801 (mirrors gym.Env.unwrapped)
        @staticmethod
        def compute_reward(ag, g, infos):
            return np.asarray(infos, float)


def test_learner_bonus_is_clipped_scaled_and_ramped_in_by_env_steps():
    raw = np.array([-150.0, -2.0, 0.0, 10.0])
    steps = [0]
    plain = learner_reward_fn(_Rewards, TrainConfig(reward_clip=(-100.0, 0.0)), steps)
    assert plain(None, None, raw).tolist() == [-100.0, -2.0, 0.0, 0.0]
    cfg = TrainConfig(reward_clip=(-100.0, 10.0), bonus_scale=3.0, reward_ramp=(1_000, 3_000))
    ramped = learner_reward_fn(_Rewards, cfg, steps)
    assert ramped(None, None, raw).tolist() == [-100.0, -2.0, 0.0, 0.0]  # before the ramp: no bonus
    steps[0] = 2_000
    assert ramped(None, None, raw).tolist() == [-100.0, -2.0, 0.0, 15.0]  # half way: 0.5 · 3 · 10
    steps[0] = 9_000
    assert ramped(None, None, raw).tolist() == [-100.0, -2.0, 0.0, 30.0]
    with pytest.raises(MimicError, match="reward_ramp"):
        learner_reward_fn(_Rewards, TrainConfig(reward_ramp=(3_000, 1_000)), steps)
    with pytest.raises(MimicError, match="learner_reward"):
        learner_reward_fn(_Rewards, TrainConfig(rule_scale=2.0), steps)


def test_reach_config_maps_the_rule_options_onto_reward_bounds_and_terminal():
    base = reach_config(40_000, 2)
    assert base.reward_clip == (-100.0, 0.0) and base.ddpg.q_clip == (-5000.0, 0.0) and base.bonus_scale == 1.0
    assert base.success_terminal_m == 0.01 and base.terminal_reward is None
    kept = reach_config(40_000, 2, rule_bonus=10.0, reward_ramp=(6_000, 12_000))
    assert kept.reward_clip == (-100.0, 10.0) and kept.ddpg.q_clip == (-5000.0, 10.0) and kept.bonus_scale == 1.0
    assert kept.reward_ramp == (6_000, 12_000) and kept.success_terminal_m == 0.01
    big = reach_config(40_000, 2, rule_bonus=30.0)
    assert big.bonus_scale == 3.0 and big.ddpg.q_clip == (-5000.0, 30.0)  # Q ≤ the bonus: reaching is terminal
    held = reach_config(40_000, 2, learner_terminal="all_hold")
    assert held.success_terminal_m is None and held.terminal_reward == 10.0
    with pytest.raises(MimicError, match="learner_terminal"):
        reach_config(40_000, 2, learner_terminal="never")
    with pytest.raises(MimicError, match="rule_bonus"):
        reach_config(40_000, 2, rule_bonus=-1.0)


def test_training_evaluation_reports_the_rule_rate_among_successes():
    """The rule-blind DLS controller reaches but never holds β1′ ≤ 0.01 rad: rule rate 0 among its
    successes; nothing reached gives None."""
    from services.policy_inference.rollout import dls_policy

    env = ReachEnv()
    dls = dls_policy(ReachEnv())

    class Agent:
        def __init__(self, act):
            self._act = act

        def act(self, obs, ag, goal):
            return self._act({"observation": obs, "achieved_goal": ag, "desired_goal": goal})

    stats: dict = {}
    success, _, _ = evaluate(env, Agent(dls), 10, 10_000_000, 20, stop_on_success=True, stats=stats)
    assert success >= 0.8 and stats["rules_at_success"] == 0.0
    still: dict = {}
    success, _, _ = evaluate(env, Agent(lambda ob: np.zeros(6, np.float32)), 5, 10_000_000, 20,
                             stop_on_success=True, stats=still)
    assert success == 0.0 and still["rules_at_success"] is None


def test_cli_rule_options_reach_the_config_and_the_exported_command(tmp_path):
    import json

    from shared.cli import main

    fast = ["--eval-every", "60", "--eval-episodes", "2", "--checkpoint-every", "60", "--no-progress"]
    args = ["train", "reach", "--steps", "60", "--seed", "3", "--out", str(tmp_path / "run"), *fast,
            "--reach-reward", "-5", "--reward-ramp", "20,40", "--rule-scale", "2", "--export", str(tmp_path / "export")]
    assert main(args) == 0
    meta = json.loads((tmp_path / "export" / "metadata.json").read_text())
    assert meta["config"]["reach_reward"] == -5.0 and meta["config"]["reward_ramp"] == [20, 40]
    assert meta["config"]["rule_scale"] == 2.0 and meta["config"]["reward_clip"] == [-100.0, 0.0]
    assert all(opt in meta["command"] for opt in ("--reach-reward -5.0", "--reward-ramp 20,40", "--rule-scale 2.0"))
    assert "rules_at_success" in meta["curve"][-1]
    with pytest.raises(SystemExit):
        main(["train", "reach", "--steps", "60", "--out", str(tmp_path / "bad"), "--reward-ramp", "20"])


def test_bc_near_weight_imitates_hardest_at_the_goal():
    """bc_weight + W·exp(−d/m): with m ≫ d every demo sample weighs W (the plain BC loss at weight W),
    with m ≪ d none does (no BC); the actor losses of fresh, equally seeded agents show it."""
    from services.policy_inference.ddpg import Batch, DDPGAgent, DDPGConfig

    n, obs_dim = 32, 5

    def batch(k: int) -> Batch:
        r = np.random.default_rng(k)
        goal = r.normal(0, 1, (n, 3)).astype(np.float32)
        ag = goal + 0.1  # every sample 0.17 m from its goal
        return Batch(obs=r.normal(0, 1, (n, obs_dim)).astype(np.float32), ag=ag, goal=goal,
                     action=r.uniform(-1, 1, (n, 2)).astype(np.float32), reward=-np.ones(n, np.float32),
                     obs_next=r.normal(0, 1, (n, obs_dim)).astype(np.float32), ag_next=ag, terminal=np.zeros(n, bool))

    own, demo = batch(1), batch(2)

    def actor_loss(**cfg) -> float:
        agent = DDPGAgent(obs_dim, 3, 2, DDPGConfig(hidden=(16,), q_filter=False, **cfg), seed=0)
        return agent.update(own, demo)[1]

    plain, none = actor_loss(bc_weight=4.0), actor_loss(bc_weight=0.0)
    assert plain > none + 0.1  # the BC term is there
    assert actor_loss(bc_near_weight=4.0, bc_near_m=1e7) == pytest.approx(plain, rel=1e-4)
    assert actor_loss(bc_near_weight=4.0, bc_near_m=1e-3) == pytest.approx(none, rel=1e-4)
