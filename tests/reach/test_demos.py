"""Rule-respecting demonstrations (demos.py) and DDPG + HER + demos (BC loss, Q-filter, demo buffer)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from services.policy_inference import rules
from services.policy_inference.ddpg import Batch, DDPGAgent, DDPGConfig
from services.policy_inference.demos import DemoSettings, RulePlanner, generate_demos
from services.policy_inference.env import WorkingRegion
from services.policy_inference.train import TrainConfig, rollout, train
from shared.errors import MimicError
from tests.reach.test_ddpg_her import SMALL, PointGoalEnv


@pytest.fixture(scope="module")
def planner() -> RulePlanner:
    return RulePlanner()


def test_demonstrations_end_reached_with_every_rule_held_within_the_episode(planner):
    """Demos to 12 working-region targets (3 per octant): ≥ 10 found; each ends within 1 cm with
    α′ ranges, Ω2 < Ω3, wrist order and β1′ ≤ 0.01 rad held, no collision, ≤ 20 steps, steps
    within speed × the bound."""
    rng = np.random.default_rng(11)
    found = 0
    for k in rules.OCTANTS:
        for _ in range(3):
            ep = planner.demo_episode(WorkingRegion().sample(rng, k), rng)
            if ep is None:
                continue
            found += 1
            last = ep["final_info"]
            assert last["rules"]["all_hold"] and last["distance_m"] <= 0.01 and not last["collision"]
            assert last["beta1"] <= 0.01 and last["octant"] == k
            assert len(ep["action"]) <= 20 and not ep["terminal"].any()
            assert np.abs(ep["action"]).max() <= planner.settings.speed + 1e-6
            omega2, omega3 = ep["obs"][-1][9:11]
            assert omega2 < omega3
    assert found >= 10


def test_the_solved_pose_keeps_the_margins(planner):
    """q* holds α′ inside the ranges shrunk by (almost all of) the margin, and its EE is within 2 mm."""
    goal = np.array([0.35, 0.40, 0.30])
    q = planner.solve(goal)
    assert q is not None
    p = planner.points(q)
    a1, a2 = rules.arm_angles_one(p[0], p[1], p[2], p[3])
    m = 0.9 * planner.settings.alpha_margin_rad
    assert 0.59 + m <= a1 <= 1.30 - m and 0.14 + m <= a2 <= 1.56 - m
    assert np.linalg.norm(p[6] - goal) <= 0.002


def test_a_target_out_of_reach_has_no_humanlike_pose(planner):
    assert planner.solve(np.array([1.2, 0.3, 0.3])) is None
    with pytest.raises(MimicError):
        planner.solve(np.array([0.3, np.nan, 0.3]))


def test_generated_demos_are_reproducible_and_counted():
    a, b = generate_demos(4, seed=3), generate_demos(4, seed=3)
    assert len(a.episodes) == 4 and a.tried == 4 + len(a.unsolved)
    for x, y in zip(a.episodes, b.episodes):
        np.testing.assert_array_equal(x["action"], y["action"])
    other = generate_demos(2, seed=4)
    assert not np.allclose(other.episodes[0]["goal"], a.episodes[0]["goal"])
    assert a.summary()["episodes"] == 4
    with pytest.raises(MimicError):
        DemoSettings(speed=1.5)


def _batch(n: int, rng: np.random.Generator) -> Batch:
    return Batch(obs=rng.normal(size=(n, 3)).astype(np.float32), ag=rng.normal(size=(n, 3)).astype(np.float32),
                 goal=rng.normal(size=(n, 3)).astype(np.float32), action=rng.uniform(-0.9, 0.9, (n, 3)).astype(np.float32),
                 reward=np.zeros(n, np.float32), obs_next=rng.normal(size=(n, 3)).astype(np.float32),
                 ag_next=rng.normal(size=(n, 3)).astype(np.float32), terminal=np.zeros(n, bool))


def _bc_error(agent: DDPGAgent, demo: Batch) -> float:
    with torch.no_grad():
        u = agent.actor(torch.from_numpy(agent.features(demo.obs, demo.ag, demo.goal))).numpy()
    return float(np.mean(np.sum((u - demo.action) ** 2, axis=1)))


def test_bc_loss_pulls_the_actor_onto_the_demo_actions_and_masked_samples_do_not():
    """200 updates with BC (no Q-filter) cut the actor's squared error on the demo actions ≥ 5×;
    with every sample masked out of BC (demo_bc all False) the error stays ≥ half of the start."""
    rng = np.random.default_rng(0)
    demo = _batch(64, rng)
    errors = {}
    for label, mask in (("bc", None), ("masked", np.zeros(64, bool))):
        agent = DDPGAgent(3, 3, 3, DDPGConfig(hidden=(64, 64), bc_weight=20.0, q_filter=False, action_l2=0.0), seed=1)
        agent.update_normalizers(demo.obs, demo.ag, demo.goal)
        start = _bc_error(agent, demo)
        for _ in range(200):
            agent.update(_batch(64, rng), demo, demo_bc=mask)
        errors[label] = (start, _bc_error(agent, demo))
    assert errors["bc"][1] <= errors["bc"][0] / 5
    assert errors["masked"][1] >= errors["masked"][0] / 2


class _QuadraticCritic(torch.nn.Module):
    """Q(x, a) = −Σ a² (shape (N, 1)), whatever the state; a dummy parameter for the optimiser."""

    def __init__(self, action_dim: int) -> None:
        super().__init__()
        self.action_dim = action_dim
        self.dummy = torch.nn.Parameter(torch.zeros(1))

    def forward(self, xa: torch.Tensor) -> torch.Tensor:
        return -xa[:, -self.action_dim:].pow(2).sum(dim=1, keepdim=True) + 0.0 * self.dummy


def test_q_filter_drops_bc_where_the_critic_prefers_the_actor():
    """With the Q-filter, BC acts only where Q(s, a_demo) > Q(s, π(s)). A fixed critic −‖a‖² rates
    the demo actions (|a| up to 0.9) below an actor output near 0, so the filtered actor is not
    pulled onto them (error stays ≥ half) while the unfiltered one is (≤ 1/5)."""
    rng = np.random.default_rng(2)
    demo = _batch(64, rng)
    errors = {}
    for q_filter in (True, False):
        agent = DDPGAgent(3, 3, 3, DDPGConfig(hidden=(64, 64), bc_weight=20.0, q_filter=q_filter, action_l2=0.0), seed=1)
        agent.critic = _QuadraticCritic(3)
        agent.critic_opt = torch.optim.SGD(agent.critic.parameters(), lr=0.0)
        agent.update_normalizers(demo.obs, demo.ag, demo.goal)
        start = _bc_error(agent, demo)
        for _ in range(200):
            agent.update(_batch(64, rng), demo)
        errors[q_filter] = (start, _bc_error(agent, demo))
    assert errors[False][1] <= errors[False][0] / 5
    assert errors[True][1] >= errors[True][0] / 2


def point_demos(n: int, seed: int) -> list[dict]:
    """Straight-line demonstrations on PointGoalEnv: full speed towards the goal."""
    env = PointGoalEnv()
    act = lambda ob: np.clip((ob["desired_goal"] - ob["observation"]) / 0.1, -1, 1)  # noqa: E731
    return [rollout(env, act, 50_000_000 + seed * 1000 + i, 20) for i in range(n)]


def run_with_demos(tmp_path, steps, resume=False, demos=10):
    cfg = TrainConfig(steps=steps, seed=5, eval_every=400, eval_episodes=5, checkpoint_every=400,
                      updates_per_episode=5, demo_episodes=demos, demo_batch_size=32,
                      ddpg=DDPGConfig(hidden=(64, 64), batch_size=128, bc_weight=10.0))
    return train(PointGoalEnv, cfg, tmp_path, resume=resume, progress=False, make_demos=point_demos)


def test_demo_steps_count_in_the_budget_and_the_log(tmp_path):
    """The demos' env steps are logged and counted in `steps`: the run stops once demos + own ≥ 800."""
    result = run_with_demos(tmp_path, 800)
    demo_steps = sum(len(ep["action"]) for ep in point_demos(10, 5))
    logged = json.loads((tmp_path / "log.json").read_text())
    assert logged["demos"]["steps"] == demo_steps > 0
    own_episodes = result.rows[-1]["episode"]
    assert 800 <= result.steps < 800 + 20
    assert own_episodes * 20 == result.steps - demo_steps  # PointGoalEnv episodes are 20 steps


def test_resume_with_demos_continues_exactly_as_an_uninterrupted_run(tmp_path):
    full = run_with_demos(tmp_path / "full", 1_200)
    run_with_demos(tmp_path / "part", 800)
    resumed = run_with_demos(tmp_path / "part", 1_200, resume=True)
    assert resumed.steps == full.steps
    assert all(torch.equal(x, y) for x, y in zip(full.agent.actor.parameters(), resumed.agent.actor.parameters()))


def test_demos_need_a_maker(tmp_path):
    cfg = TrainConfig(steps=100, demo_episodes=3, ddpg=SMALL)
    with pytest.raises(MimicError, match="make_demos"):
        train(PointGoalEnv, cfg, tmp_path, progress=False)


def test_demos_speed_up_learning_on_the_point_env(tmp_path):
    """1 200 steps (demos included) with 20 straight-line demos reach more held-out goals than
    1 200 steps without (both seed 5); the demo run ≥ 60 %."""
    base = TrainConfig(steps=1_200, seed=5, eval_every=1_200, eval_episodes=50, ddpg=SMALL)
    plain = train(PointGoalEnv, base, tmp_path / "plain", progress=False)
    cfg = TrainConfig(steps=1_200, seed=5, eval_every=1_200, eval_episodes=50, demo_episodes=20,
                      ddpg=DDPGConfig(hidden=(64, 64), batch_size=128, bc_weight=10.0))
    demo = train(PointGoalEnv, cfg, tmp_path / "demo", progress=False, make_demos=point_demos)
    assert demo.rows[-1]["success"] >= 0.6
    assert demo.rows[-1]["success"] > plain.rows[-1]["success"] + 0.1


def test_rule_feasible_mask_and_the_evaluation_subsets():
    """A reachable octant-I target is rule-feasible, one beyond reach is not; the evaluation's
    rule-feasible sets are the held-out/per-octant sets minus exactly the dropped targets."""
    from dataclasses import replace

    from services.policy_inference.evaluate import EvalSettings, evaluate, rule_feasible
    from services.policy_inference.rollout import RolloutSettings, dls_policy
    from services.policy_inference.env import ReachEnv

    mask = rule_feasible(np.array([[0.35, 0.40, 0.30], [1.2, 0.3, 0.3]]), RolloutSettings())
    assert mask.tolist() == [True, False]
    settings = replace(EvalSettings(), per_octant=2, heldout=6, targets={})
    report, _ = evaluate(dls_policy(ReachEnv()), settings, "dls")
    dropped = report["rule_infeasible_dropped"]
    assert report["heldout_rule_feasible"]["n"] == 6 - dropped["heldout"]
    assert report["octants_all_rule_feasible"]["n"] == 8 - dropped["octants"]
    plain, _ = evaluate(dls_policy(ReachEnv()), replace(settings, rule_feasible=False), "dls")
    assert "heldout_rule_feasible" not in plain


def test_demos_that_fill_the_whole_budget_are_refused(tmp_path):
    cfg = TrainConfig(steps=100, demo_episodes=10, ddpg=SMALL)  # 10 × 20 demo steps ≥ 100
    with pytest.raises(MimicError, match="whole budget"):
        train(PointGoalEnv, cfg, tmp_path, progress=False, make_demos=point_demos)


def test_reach_config_scales_the_demonstrations_with_the_budget():
    from services.policy_inference.train import reach_config

    assert reach_config(40_000).demo_episodes == 200
    assert reach_config(2_400).demo_episodes == 12
    assert reach_config(120).demo_episodes == 0


def test_bc_pretraining_makes_the_actor_imitate_before_its_first_episode(tmp_path):
    """400 BC-only pretraining updates on 10 point-env demos bring the actor's squared error on the
    demo actions below a quarter of an unpretrained actor's (both after one own episode)."""
    demos = point_demos(10, 5)
    obs = np.concatenate([ep["obs"][:-1] for ep in demos])
    ag = np.concatenate([ep["ag"][:-1] for ep in demos])
    goal = np.concatenate([np.repeat(ep["goal"][None], len(ep["action"]), 0) for ep in demos])
    act = np.concatenate([ep["action"] for ep in demos])
    errors = {}
    for pretrain in (0, 400):
        cfg = TrainConfig(steps=220, seed=5, eval_every=10_000, eval_episodes=2, demo_episodes=10, demo_batch_size=32,
                          bc_pretrain_updates=pretrain, updates_per_episode=1,
                          ddpg=DDPGConfig(hidden=(64, 64), batch_size=128, bc_weight=1.0, q_filter=False))
        result = train(PointGoalEnv, cfg, tmp_path / str(pretrain), progress=False, make_demos=point_demos)
        u = result.agent.act(obs, ag, goal)
        errors[pretrain] = float(np.mean(np.sum((u - act) ** 2, axis=1)))
    assert errors[400] < errors[0] / 4, errors
