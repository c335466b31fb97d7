"""A trained actor on disk (``actor.pt`` state_dict + ``policy.json`` stats) and its numpy forward pass.

The forward pass is numpy, not torch: for a 3 x 256 MLP one call is a few tens of µs, where torch's
per-call dispatch alone costs about as much; torch is only needed to read the weights file.
`Policy.act` (one observation, what policy-inference calls each step) takes a scalar path for the
Z4 turn and the normalisation: the batch path's ~30 numpy calls on 3-vectors cost more than the
MLP itself. Both compute the same float32/float64 operations (tests compare them).
"""

from __future__ import annotations

import json
import pickle
import re
from pathlib import Path

import numpy as np
import torch

from services.policy_inference.ddpg import DDPGAgent, canonicalize, log_distance
from shared.errors import ModelError

ACTOR_FILE = "actor.pt"
STATS_FILE = "policy.json"
FORMAT = "mimic.ddpg_her_actor/1"
REQUIRED_STATS = ("obs_dim", "goal_dim", "action_dim", "obs_mean", "obs_std", "goal_mean", "goal_std",
                  "delta_mean", "delta_std", "clip_obs", "norm_clip", "goal_delta", "action_low", "action_high", "ddpg")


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


def _torch_reason(exc: BaseException) -> str:
    """torch.load's refusal in a few words: its first line, without terminal colours, and not its
    advice to load with weights_only=False (wrong for a damaged or untrusted file)."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).strip()
    if "Weights only load failed" in text:
        detail = next((ln.strip() for ln in text.splitlines() if ln.strip().startswith(("Unsupported", "WeightsUnpickler"))), "")
        detail = detail.removeprefix("WeightsUnpickler error: ").split(". Please")[0]  # the fact, not the advice
        return "torch's tensors-only loader refused it" + (f": {detail}" if detail else "")
    return text.splitlines()[0] if text else type(exc).__name__


def _actor_weights(state: object, actor_path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (weight.T, bias) of each Linear layer of an actor state_dict, in order.

    Raises:
        ModelError: ``state`` is not a state_dict of numbered Linear layers.
    """
    if not isinstance(state, dict) or not state or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ModelError(f"{actor_path}: expected the actor's state_dict (layer name -> tensor), got {type(state).__name__}")
    try:
        linear = sorted({int(k.split(".")[0]) for k in state if k.endswith(".weight")})
        weights = [(state[f"{i}.weight"].numpy().T.copy(), state[f"{i}.bias"].numpy().copy()) for i in linear]
    except (KeyError, ValueError) as exc:
        raise ModelError(f"{actor_path}: not the layers of a mimic actor ({type(exc).__name__}: {exc})") from exc
    if not weights or any(w.ndim != 2 or b.ndim != 1 for w, b in weights):
        raise ModelError(f"{actor_path}: expected Linear layers (2-D weights, 1-D biases)")
    return weights


def _check_sizes(stats: dict, weights: list[tuple[np.ndarray, np.ndarray]], stats_path: Path, actor_path: Path) -> None:
    """Raise ModelError when the statistics and the layers disagree with the dimensions policy.json declares."""
    try:
        obs, goal, action = (int(stats[k]) for k in ("obs_dim", "goal_dim", "action_dim"))
        sizes = {k: len(stats[k]) for k in ("obs_mean", "obs_std", "goal_mean", "goal_std", "delta_mean", "delta_std",
                                           "action_low", "action_high")}
        log_distance = bool(stats["ddpg"].get("log_distance", False))
        if log_distance:
            sizes.update({k: len(stats[k]) for k in ("dist_mean", "dist_std")})
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ModelError(f"{stats_path}: malformed field ({type(exc).__name__}: {exc})") from exc
    want = {"obs": obs, "goal": goal, "delta": goal, "action": action, "dist": 1}
    wrong = [f"{k} has {n} entries, expected {want[k.split('_')[0]]}" for k, n in sizes.items() if n != want[k.split("_")[0]]]
    if wrong:
        raise ModelError(f"{stats_path}: sizes do not match obs_dim {obs}, goal_dim {goal}, action_dim {action}: {'; '.join(wrong)}")
    in_dim = obs + goal * (2 if stats["goal_delta"] else 1) + int(log_distance)
    widths = [in_dim] + [b.shape[0] for _, b in weights]
    for i, (w, b) in enumerate(weights):
        if w.shape != (widths[i], b.shape[0]):
            raise ModelError(f"{actor_path}: layer {i} maps {w.shape[0]} -> {w.shape[1]} with {b.shape[0]} biases, expected "
                             f"{widths[i]} inputs ({'the observation features' if i == 0 else 'the previous layer'})")
    if widths[-1] != action:
        raise ModelError(f"{actor_path}: the last layer has {widths[-1]} outputs, expected action_dim {action}")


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
    def load(cls, directory: Path | str, env: object | None = None) -> Policy:
        """Read ``actor.pt`` and ``policy.json`` from ``directory``; with ``env`` (a goal env), also
        check the policy's sizes against its spaces.

        A damaged or mismatched policy would otherwise load and fail on the first goal (a broadcast
        error deep in the forward pass) or crash the service at start, so every fault a file can
        carry is turned into one ModelError naming the file and what is wrong.

        Raises:
            ModelError: a file is missing, unreadable, or not a mimic DDPG+HER actor of consistent
                sizes (and, with ``env``, of the env's sizes).
        """
        directory = Path(directory)
        stats_path, actor_path = directory / STATS_FILE, directory / ACTOR_FILE
        try:
            stats = json.loads(stats_path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ModelError(f"{directory}: expected {ACTOR_FILE} and {STATS_FILE} of a saved policy: {exc}") from exc
        if not isinstance(stats, dict):
            raise ModelError(f"{stats_path}: expected a JSON object, got a JSON {type(stats).__name__}")
        if stats.get("format") != FORMAT:
            raise ModelError(f"{stats_path}: format {stats.get('format')!r}, expected {FORMAT!r}")
        missing = [k for k in REQUIRED_STATS if k not in stats]
        if missing:
            raise ModelError(f"{stats_path}: missing field(s) {', '.join(missing)}")
        if not actor_path.is_file():
            raise ModelError(f"{actor_path}: missing (a saved policy holds {ACTOR_FILE} beside {STATS_FILE})")
        try:
            # weights_only refuses anything but tensors (a checkpoint.pt, which pickles numpy state, too);
            # a truncated or random file fails inside torch's zip or pickle reader with one of these
            state = torch.load(actor_path, map_location="cpu", weights_only=True)
        except (OSError, EOFError, RuntimeError, ValueError, pickle.UnpicklingError) as exc:
            raise ModelError(f"{actor_path}: not an actor state_dict saved by mimic train ({_torch_reason(exc)})") from exc
        weights = _actor_weights(state, actor_path)
        _check_sizes(stats, weights, stats_path, actor_path)
        try:
            policy = cls(weights, stats)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ModelError(f"{stats_path}: malformed field ({type(exc).__name__}: {exc})") from exc
        if env is not None:
            policy.check_env(env, stats_path)
        return policy

    def check_env(self, env: object, where: object = STATS_FILE) -> None:
        """Raise ModelError unless the policy's observation, goal and action sizes are ``env``'s.

        Raises:
            ModelError: naming each size that differs (the policy's and the env's).
        """
        spaces = env.observation_space
        expected = {"obs_dim": spaces["observation"].shape[0], "goal_dim": spaces["desired_goal"].shape[0],
                    "action_dim": env.action_space.shape[0]}
        diff = [f"{k} {self.stats[k]} (the env's is {v})" for k, v in expected.items() if int(self.stats[k]) != v]
        if diff:
            raise ModelError(f"{where}: the policy does not fit the reach env: {'; '.join(diff)}")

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
