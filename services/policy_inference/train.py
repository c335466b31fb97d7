"""DDPG + HER training loop (seed 0 Algorithm 1): seeded, checkpointed, resumable, logged, evaluated.

Determinism: one numpy Generator drives everything random in training (episode reset seeds,
exploration noise, minibatch sampling) and is checkpointed with the agent, optimisers, normalisers
and buffer, so a resumed run continues exactly as the uninterrupted one. Evaluation uses its own
env reset with fixed seeds, so it never perturbs training. Torch is pinned to one thread.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

from services.policy_inference.ddpg import DDPGAgent, DDPGConfig
from services.policy_inference.her import HerBuffer
from services.policy_inference.policy import save_policy

CHECKPOINT = "checkpoint.pt"
LOG_COLUMNS = ("step", "episode", "train_s", "success", "final_dist_median_m", "final_dist_mean_m",
               "terminated", "train_return_mean", "critic_loss", "actor_loss")


@dataclass(frozen=True)
class TrainConfig:
    """Training-loop settings.

    Attributes:
        steps: environment steps to train for.
        seed: seeds networks, exploration, env resets and sampling.
        updates_per_episode: gradient steps after each episode (Algorithm 1 line 22); 20 = one
            update per env step of a 20-step episode.
        buffer_episodes: replay capacity in episodes.
        n_sampled_goal: k, relabelled goals per real one ("future" with probability k/(k+1)).
        random_episodes: initial episodes with uniformly random actions (fills the buffer).
        eval_every: env steps between evaluations; eval_episodes: episodes per evaluation.
        eval_seed: first reset seed of the (fixed) evaluation episodes.
        checkpoint_every: env steps between checkpoints (0: only at the end).
        horizon: max steps per episode when the env has no TimeLimit.
        reward_clip: (low, high) the learner clips ``compute_reward`` to (None: as is). The seed's
            rt = 10 success bonus over rewards of ~ -5..0 makes the Q target discontinuous at
            1 cm and DDPG over-estimates; clipping at 0 keeps the optimum where every shaped
            term is 0, i.e. reached with the rules held (measured: see the reach README).
    """

    steps: int = 40_000
    seed: int = 0
    updates_per_episode: int = 20
    buffer_episodes: int = 100_000
    n_sampled_goal: int = 4
    random_episodes: int = 0
    eval_every: int = 2_000
    eval_episodes: int = 100
    eval_seed: int = 10_000_000
    checkpoint_every: int = 10_000
    horizon: int = 20
    reward_clip: tuple[float, float] | None = None
    ddpg: DDPGConfig = field(default_factory=DDPGConfig)


@dataclass
class TrainResult:
    """What a run produced: the log rows, the agent, and where files went."""

    rows: list[dict]
    agent: DDPGAgent
    out_dir: Path
    train_s: float
    steps: int


def rollout(env: gym.Env, act: Callable[[dict], np.ndarray], seed: int, horizon: int) -> dict:
    """One episode; returns arrays for HerBuffer.store_episode plus return and final info."""
    ob, _ = env.reset(seed=seed)
    obs, ag, actions, rewards, terms, infos = [ob["observation"]], [ob["achieved_goal"]], [], [], [], []
    goal = ob["desired_goal"].copy()
    info: dict = {}
    for _ in range(horizon):
        u = act(ob)
        ob, r, terminated, truncated, info = env.step(action_to_env(env, u))
        obs.append(ob["observation"]), ag.append(ob["achieved_goal"]), actions.append(u)
        rewards.append(r), terms.append(terminated), infos.append(info)
        if terminated or truncated:
            break
    return {"obs": np.array(obs), "ag": np.array(ag), "goal": goal, "action": np.array(actions),
            "reward": np.array(rewards, float), "terminal": np.array(terms), "infos": infos,
            "final_info": info}


def action_to_env(env: gym.Env, u: np.ndarray) -> np.ndarray:
    low, high = env.action_space.low, env.action_space.high
    return ((high + low) / 2 + (high - low) / 2 * u).astype(env.action_space.dtype)


def evaluate(env: gym.Env, agent: DDPGAgent, n: int, seed: int, horizon: int) -> tuple[float, np.ndarray, float]:
    """Success rate (``info['is_success']`` at the last step), final goal distances, terminated share."""
    act = lambda ob: agent.act(ob["observation"], ob["achieved_goal"], ob["desired_goal"])  # noqa: E731
    success, dist, ended = [], [], []
    for i in range(n):
        ep = rollout(env, act, seed + i, horizon)
        success.append(float(ep["final_info"].get("is_success", 0.0)))
        dist.append(float(np.linalg.norm(ep["ag"][-1] - ep["goal"])))
        ended.append(float(ep["terminal"][-1]))
    return float(np.mean(success)), np.array(dist), float(np.mean(ended))


def train(make_env: Callable[[], gym.Env], config: TrainConfig, out_dir: Path | str,
          resume: bool = False, progress: bool = True, meta: dict | None = None) -> TrainResult:
    """Train DDPG+HER on a goal env; writes log.csv, log.json, checkpoint.pt, policy/ and best/."""
    torch.set_num_threads(1)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    env, eval_env = make_env(), make_env()
    spaces = env.observation_space
    dims = spaces["observation"].shape[0], spaces["desired_goal"].shape[0], env.action_space.shape[0]
    horizon = env.spec.max_episode_steps if env.spec and env.spec.max_episode_steps else config.horizon
    agent = DDPGAgent(*dims, config.ddpg, seed=config.seed)
    reward_fn = env.unwrapped.compute_reward
    if config.reward_clip is not None:
        low, high = config.reward_clip
        reward_fn = lambda ag, g, infos: np.clip(env.unwrapped.compute_reward(ag, g, infos), low, high)  # noqa: E731
    buffer = HerBuffer(config.buffer_episodes, horizon, *dims, reward_fn, config.n_sampled_goal)
    rng = np.random.default_rng(config.seed)
    s = {"steps": 0, "episodes": 0, "train_s": 0.0, "rows": [], "returns": [], "losses": [],
         "next_eval": config.eval_every, "next_ckpt": config.checkpoint_every or config.steps, "best": -1.0}
    ckpt = out_dir / CHECKPOINT
    if resume and ckpt.exists():
        saved = torch.load(ckpt, weights_only=False)
        agent.load_state_dict(saved["agent"])
        buffer.load(saved["buffer"])
        rng.bit_generator.state = saved["rng"]
        torch.set_rng_state(saved["torch_rng"])
        s = saved["loop"]
    meta = {"train": {k: v for k, v in asdict(config).items() if k != "ddpg"}, **(meta or {})}
    bar = tqdm(total=config.steps, initial=s["steps"], disable=not progress, unit="step", smoothing=0.05)

    def explore(ob: dict) -> np.ndarray:
        if s["episodes"] < config.random_episodes:
            return rng.uniform(-1.0, 1.0, dims[2]).astype(np.float32)
        return agent.act(ob["observation"], ob["achieved_goal"], ob["desired_goal"], rng)

    while s["steps"] < config.steps:
        t0 = time.perf_counter()
        ep = rollout(env, explore, int(rng.integers(2**31)), horizon)
        slot = buffer.store_episode(ep["obs"], ep["ag"], ep["goal"], ep["action"], ep["reward"],
                                    ep["terminal"], ep["infos"])
        # Normalisers see the same relabelled goal distribution the nets are trained on (baselines).
        norm = buffer.sample(len(ep["action"]) * 2, rng, episodes=np.array([slot]))
        agent.update_normalizers(norm.obs, norm.ag, norm.goal)
        for _ in range(config.updates_per_episode):
            s["losses"].append(agent.update(buffer.sample(config.ddpg.batch_size, rng)))
        agent.update_targets()
        s["steps"] += len(ep["action"])
        s["episodes"] += 1
        s["returns"].append(float(ep["reward"].sum()))
        s["train_s"] += time.perf_counter() - t0
        bar.update(len(ep["action"]))
        if s["steps"] >= s["next_eval"] or s["steps"] >= config.steps:
            s["next_eval"] += config.eval_every
            row = log_eval(eval_env, agent, config, horizon, s, out_dir)
            bar.set_postfix(success=f"{row['success']:.2f}", dist_cm=f"{100 * row['final_dist_median_m']:.1f}")
            if row["success"] > s["best"]:
                s["best"] = row["success"]
                save_policy(agent, out_dir / "best", env.action_space.low, env.action_space.high,
                            {**meta, "eval": row})
        if s["steps"] >= s["next_ckpt"] or s["steps"] >= config.steps:
            s["next_ckpt"] += config.checkpoint_every or config.steps
            torch.save({"agent": agent.state_dict(), "buffer": buffer.state(), "rng": rng.bit_generator.state,
                        "torch_rng": torch.get_rng_state(), "loop": s}, ckpt)
    bar.close()
    last = s["rows"][-1] if s["rows"] else {}
    save_policy(agent, out_dir / "policy", env.action_space.low, env.action_space.high, {**meta, "eval": last})
    return TrainResult(s["rows"], agent, out_dir, s["train_s"], s["steps"])


def log_eval(env: gym.Env, agent: DDPGAgent, config: TrainConfig, horizon: int, s: dict, out_dir: Path) -> dict:
    success, dist, ended = evaluate(env, agent, config.eval_episodes, config.eval_seed, horizon)
    losses = np.array(s["losses"][-200:]) if s["losses"] else np.full((1, 2), np.nan)
    row = {"step": s["steps"], "episode": s["episodes"], "train_s": round(s["train_s"], 2), "success": success,
           "final_dist_median_m": float(np.median(dist)), "final_dist_mean_m": float(np.mean(dist)),
           "terminated": ended, "train_return_mean": float(np.mean(s["returns"][-50:])),
           "critic_loss": float(losses[:, 0].mean()), "actor_loss": float(losses[:, 1].mean())}
    s["rows"].append(row)
    with open(out_dir / "log.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=LOG_COLUMNS)
        writer.writeheader()
        writer.writerows(s["rows"])
    (out_dir / "log.json").write_text(json.dumps({"config": asdict(config), "rows": s["rows"]}, indent=1))
    return row


def reach_config(steps: int = 40_000, seed: int = 0, **overrides) -> TrainConfig:
    """The settings measured best on the Jaco2 reach env (see models/policies/jaco2_reach/README.md)."""
    ddpg = {k: overrides.pop(k) for k in list(overrides) if k in DDPGConfig.__dataclass_fields__}
    base = TrainConfig(steps=steps, seed=seed, ddpg=DDPGConfig(hidden=(256, 256), q_clip=None))
    return replace(base, ddpg=replace(base.ddpg, **ddpg), **overrides)


def make_reach_env() -> gym.Env:
    from services.policy_inference.env import ReachEnv  # the env module is heavier (MuJoCo)

    return ReachEnv()


def train_reach(steps: int = 40_000, seed: int = 0, out_dir: Path | str = "runs/reach", resume: bool = False,
                progress: bool = True, **overrides) -> TrainResult:
    """Train the Jaco2 reach policy (``mimic train reach``); files land in ``out_dir``."""
    config = reach_config(steps, seed, **overrides)
    command = f"mimic train reach --steps {steps} --seed {seed} --out {out_dir}"
    return train(make_reach_env, config, out_dir, resume=resume, progress=progress,
                 meta={"env": "jaco2_reach", "command": command})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="mimic train reach", description=__doc__)
    parser.add_argument("--steps", type=int, default=40_000, help="environment steps (default 40000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/reach", help="output folder (logs, checkpoint, policy/, best/)")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    result = train_reach(args.steps, args.seed, args.out, resume=args.resume, progress=not args.no_progress)
    last = result.rows[-1]
    print(f"{result.steps} steps in {result.train_s:.0f} s: success {100 * last['success']:.1f} %, "
          f"median final error {100 * last['final_dist_median_m']:.2f} cm; policy in {result.out_dir / 'policy'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
