"""A trained actor on disk (``actor.pt`` state_dict + ``policy.json`` stats) and its numpy forward pass.

The forward pass is numpy, not torch: for a 3 x 256 MLP one call is a few tens of µs, where torch's
per-call dispatch alone costs about as much; torch is only needed to read the weights file.
`Policy.act` (one observation, what policy-inference calls each step) takes a scalar path for the
Z4 turn and the normalisation: the batch path's ~30 numpy calls on 3-vectors cost more than the
MLP itself. Both compute the same float32/float64 operations (tests compare them).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from services.policy_inference.ddpg import DDPGAgent, canonicalize, log_distance
from shared.errors import ModelError

ACTOR_FILE = "actor.pt"
STATS_FILE = "policy.json"
FORMAT = "mimic.ddpg_her_actor/1"


def save_policy(agent: DDPGAgent, out_dir: Path, action_low: np.ndarray, action_high: np.ndarray,
                meta: dict) -> Path:
    """Write the actor weights and everything needed to turn an observation into an action."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.save({k: v.detach().clone() for k, v in agent.actor.state_dict().items()}, out_dir / ACTOR_FILE)
    cfg = agent.config
    stats = {
        "format": FORMAT,
        "obs_dim": agent.obs_dim, "goal_dim": agent.goal_dim, "action_dim": agent.action_dim,
        "obs_mean": agent.obs_norm.mean.tolist(), "obs_std": agent.obs_norm.std.tolist(),
        "goal_mean": agent.goal_norm.mean.tolist(), "goal_std": agent.goal_norm.std.tolist(),
        "delta_mean": agent.delta_norm.mean.tolist(), "delta_std": agent.delta_norm.std.tolist(),
        "dist_mean": agent.dist_norm.mean.tolist(), "dist_std": agent.dist_norm.std.tolist(),
        "clip_obs": cfg.clip_obs, "norm_clip": cfg.norm_clip, "goal_delta": cfg.goal_delta,
        "action_low": np.asarray(action_low, float).tolist(),
        "action_high": np.asarray(action_high, float).tolist(),
        "ddpg": cfg.to_json(), **meta,
    }
    (out_dir / STATS_FILE).write_text(json.dumps(stats, indent=1))
    return out_dir


class Policy:
    """Deterministic actor: goal-env observation dict -> action in the env's action space."""

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]], stats: dict) -> None:
        self.weights, self.stats = weights, stats
        f32 = lambda key: np.asarray(stats[key], np.float32)  # noqa: E731
        self.obs_mean, self.obs_std = f32("obs_mean"), f32("obs_std")
        self.goal_mean, self.goal_std = f32("goal_mean"), f32("goal_std")
        self.delta_mean, self.delta_std = f32("delta_mean"), f32("delta_std")
        self.clip_obs, self.norm_clip, self.goal_delta = stats["clip_obs"], stats["norm_clip"], stats["goal_delta"]
        self.log_distance = bool(stats["ddpg"].get("log_distance", False))
        if self.log_distance:
            self.dist_mean, self.dist_std = f32("dist_mean"), f32("dist_std")
        low, high = f32("action_low"), f32("action_high")
        self.action_mid, self.action_half = (high + low) / 2, (high - low) / 2
        # the single-observation path: one normalisation over [obs, goal, goal − achieved] concatenated
        means, stds = [self.obs_mean, self.goal_mean], [self.obs_std, self.goal_std]
        if self.goal_delta:
            means.append(self.delta_mean), stds.append(self.delta_std)
        self._mean_cat, self._std_cat = np.concatenate(means), np.concatenate(stds)
        z4 = stats["ddpg"].get("z4")
        self._z4 = None
        if z4 is not None:
            # cos, sin of k·π/2 exactly as canonicalize computes them (numpy's, not math's)
            theta = np.arange(4) * (np.pi / 2)
            self._z4 = (tuple(z4["positions"]), z4["joint"], np.asarray(z4["joint_offsets"], np.float32),
                        np.cos(theta).tolist(), np.sin(theta).tolist())

    @classmethod
    def load(cls, directory: Path | str) -> Policy:
        """Read ``actor.pt`` and ``policy.json`` from ``directory``.

        Raises:
            ModelError: a file is missing or is not a mimic DDPG+HER actor.
        """
        directory = Path(directory)
        try:
            stats = json.loads((directory / STATS_FILE).read_text())
            state = torch.load(directory / ACTOR_FILE, map_location="cpu", weights_only=True)
        except (OSError, json.JSONDecodeError, RuntimeError) as exc:
            raise ModelError(f"{directory}: expected {ACTOR_FILE} and {STATS_FILE} of a saved policy: {exc}") from exc
        if stats.get("format") != FORMAT:
            raise ModelError(f"{directory / STATS_FILE}: format {stats.get('format')!r}, expected {FORMAT!r}")
        linear = sorted({int(k.split(".")[0]) for k in state if k.endswith(".weight")})
        weights = [(state[f"{i}.weight"].numpy().T.copy(), state[f"{i}.bias"].numpy().copy()) for i in linear]
        return cls(weights, stats)

    def features(self, obs: np.ndarray, achieved: np.ndarray, goal: np.ndarray) -> np.ndarray:
        c, n = self.clip_obs, self.norm_clip
        if self.stats["ddpg"].get("z4") is not None:
            obs, achieved, goal = canonicalize(obs, achieved, goal, self.stats["ddpg"]["z4"])
        obs, achieved, goal = np.clip(obs, -c, c), np.clip(achieved, -c, c), np.clip(goal, -c, c)
        parts = [np.clip((obs - self.obs_mean) / self.obs_std, -n, n),
                 np.clip((goal - self.goal_mean) / self.goal_std, -n, n)]
        if self.goal_delta:
            parts.append(np.clip((goal - achieved - self.delta_mean) / self.delta_std, -n, n))
        if self.log_distance:
            parts.append(np.clip((log_distance(achieved, goal) - self.dist_mean) / self.dist_std, -n, n))
        return np.concatenate(parts, axis=-1).astype(np.float32)

    def act_normalized(self, obs: np.ndarray, achieved: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The actor's tanh output in [-1, 1]^action_dim (batch or single)."""
        x = self.features(obs, achieved, goal)
        for i, (w, b) in enumerate(self.weights):
            x = x @ w + b
            if i < len(self.weights) - 1:
                np.maximum(x, 0.0, out=x)
        return np.tanh(x)

    def _features_one(self, obs: np.ndarray, achieved: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """`features` for one observation (1-D float32 arrays), with Python scalars for the Z4 turn."""
        obs, achieved, goal = obs.copy(), achieved.copy(), goal.copy()
        if self._z4 is not None:
            positions, joint, offsets, cos, sin = self._z4
            x, y = float(goal[0]), float(goal[1])
            k = (0 if x >= 0 else 1) if y >= 0 else (2 if x < 0 else 3)
            c, s = cos[k], sin[k]
            for v, at in [(obs, i) for i in positions] + [(achieved, 0), (goal, 0)]:
                a, b = float(v[at]), float(v[at + 1])
                v[at], v[at + 1] = c * a + s * b, c * b - s * a  # float64 products, stored as float32
            if joint is not None:
                obs[joint] -= offsets[k]
        c, n = self.clip_obs, self.norm_clip
        obs, achieved, goal = np.clip(obs, -c, c), np.clip(achieved, -c, c), np.clip(goal, -c, c)
        parts = [obs, goal, goal - achieved] if self.goal_delta else [obs, goal]
        x = np.clip((np.concatenate(parts) - self._mean_cat) / self._std_cat, -n, n)
        if self.log_distance:
            x = np.concatenate([x, np.clip((log_distance(achieved, goal) - self.dist_mean) / self.dist_std, -n, n)])
        return x.astype(np.float32, copy=False)

    def act(self, observation: dict) -> np.ndarray:
        """Action for one goal-env observation dict (keys observation/achieved_goal/desired_goal)."""
        obs = np.asarray(observation["observation"], np.float32)
        achieved = np.asarray(observation["achieved_goal"], np.float32)
        goal = np.asarray(observation["desired_goal"], np.float32)
        if obs.ndim != 1:
            u = self.act_normalized(obs, achieved, goal)
        else:
            x = self._features_one(obs, achieved, goal)
            for i, (w, b) in enumerate(self.weights):
                x = x @ w + b
                if i < len(self.weights) - 1:
                    np.maximum(x, 0.0, out=x)
            u = np.tanh(x)
        return self.action_mid + self.action_half * u
