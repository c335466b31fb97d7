"""DDPG for goal-conditioned tasks (seed 0 Algorithm 1): running-stat normaliser, actor, critic, update.

Hand-written rather than SB3's so the HER details that make it sample-efficient (shared obs/goal
normalisers fed with relabelled goals, target-Q clipping, action L2 penalty, a goal-minus-achieved
input feature) are ours to choose; see ``DDPGConfig`` for each choice and why.

Extension (documented, optional): learning from demonstrations as Nair et al. 2018 ("Overcoming
Exploration in Reinforcement Learning with Demonstrations"). ``update`` then takes a second
minibatch from a separate demonstration buffer (HER-relabelled like the agent's own): both
minibatches train the critic and the actor's −Q term, and the actor gets a behaviour-cloning loss
‖π(s) − a_demo‖² on the demo samples that keep their original goal, optionally gated by the
Q-filter (only where Q(s, a_demo) > Q(s, π(s)), so a demonstrator worse than the actor stops
pulling it back). Optional BC-only pretraining on the demos is in train.py.
SB3 has no demonstration buffer or BC loss for DDPG, one more reason the loop is ours.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field
from typing import NamedTuple

import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class Z4Symmetry:
    """A task unchanged by quarter turns about the base z axis (arm on a square table, rules per octant).

    The nets see every sample turned into the first quadrant of its goal (x ≥ 0, y ≥ 0): goal,
    achieved goal and the xyz triplets of the observation are rotated by −(k−1)·90° and the base
    joint's angle is shifted by −joint_offsets[k−1], k = the goal's quadrant 1..4. One quadrant's
    policy then serves all four, so it needs a quarter of the experience.

    Attributes:
        positions: start indices of xyz triplets in the observation vector.
        joint: index of the base (yaw) joint angle in the observation vector (None: no joint).
        joint_offsets: the base joint angle [rad] that turns quadrant I's arm into quadrant k's.
    """

    positions: tuple[int, ...] = (0,)
    joint: int | None = 3
    joint_offsets: tuple[float, float, float, float] = (0.0, -np.pi / 2, np.pi, np.pi / 2)


def log_distance(ag: np.ndarray, goal: np.ndarray, floor_m: float = 1e-3) -> np.ndarray:
    """ln of the goal distance [m], floored at ``floor_m``, as a (…, 1) float32 feature."""
    d = np.linalg.norm(np.asarray(goal, np.float32) - np.asarray(ag, np.float32), axis=-1, keepdims=True)
    return np.log(np.maximum(d, floor_m)).astype(np.float32)


def canonicalize(obs: np.ndarray, ag: np.ndarray, goal: np.ndarray, z4: Z4Symmetry | dict):
    """(obs, ag, goal) turned into the goal's first quadrant (see Z4Symmetry); batches or single."""
    positions, joint, offsets = (z4["positions"], z4["joint"], z4["joint_offsets"]) if isinstance(z4, dict) \
        else (z4.positions, z4.joint, z4.joint_offsets)
    x, y = goal[..., 0], goal[..., 1]
    k = np.where(y >= 0, np.where(x >= 0, 0, 1), np.where(x < 0, 2, 3))
    theta = k * (np.pi / 2)
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]

    def turn(v: np.ndarray) -> np.ndarray:
        out = np.array(v, dtype=np.float32, copy=True)
        out[..., 0:1], out[..., 1:2] = c * v[..., 0:1] + s * v[..., 1:2], c * v[..., 1:2] - s * v[..., 0:1]
        return out

    obs_c = np.array(obs, dtype=np.float32, copy=True)
    for i in positions:
        obs_c[..., i:i + 3] = turn(obs[..., i:i + 3])
    if joint is not None:
        obs_c[..., joint] -= np.asarray(offsets, dtype=np.float32)[k]
    return obs_c, turn(ag), turn(goal)


@dataclass(frozen=True)
class DDPGConfig:
    """DDPG hyper-parameters (defaults: OpenAI baselines' HER, then measured changes noted).

    Attributes:
        hidden: hidden layer widths of actor and critic (baselines: 3 x 256).
        lr_actor, lr_critic: Adam step sizes (baselines: 1e-3 both).
        gamma: discount; 0.98 as baselines HER (horizon ~ 1/(1-γ) = 50 > the 20-step episode).
        polyak: target-network averaging factor, target ← polyak·target + (1-polyak)·online (0.95).
        action_l2: weight of the mean squared (normalised) action penalty in the actor loss (1.0);
            keeps tanh out of saturation, which matters for small final corrections.
        batch_size: minibatch size (256).
        clip_obs: raw observations/goals clipped to ±clip_obs before normalising (200).
        norm_clip: normalised inputs clipped to ±norm_clip (5).
        norm_eps: floor of the normaliser's std (1e-2), so constant inputs do not blow up.
        noise_eps: Gaussian exploration std as a fraction of the action bound (0.2).
        random_eps: probability of a uniformly random action while exploring (0.3).
        q_clip: (low, high) bounds for the TD target; for rewards in [r_lo, r_hi] the return lies
            in [r_lo/(1-γ), r_hi/(1-γ)], so clipping is lossless and stops early over-estimates.
            None: no clipping.
        goal_delta: also feed (desired - achieved) goal to both nets: the direction to the goal
            is then one linear feature instead of something the first layer must learn.
        twin_q: TD3's clipped double Q (min of two critics in the target) against over-estimation.
        target_noise: TD3's target-policy smoothing: Gaussian std (fraction of the bound, clipped
            at 2.5 std) added to the target action; 0 disables.
        z4: the task's quarter-turn symmetry to factor out (None: use inputs as they are).
        log_distance: also feed ln(max(‖desired − achieved‖, 1e-3 m)) to both nets. A reward like
            seed 0's r1 = −ln(100·d) makes Q close to linear in ln d; from the raw delta alone a
            ReLU net must build that steep curve at 1 cm, where 1 cm is ~0.05 normalised units.
        bc_weight: weight of the behaviour-cloning loss (squared action error summed over action
            dimensions, mean over the demo samples) against the −Q term's 1 (Nair et al. 2018);
            0: no BC. On the Jaco2 reach env 1 keeps DDPG's learning and shifts the poses towards
            the demonstrator's; 20 and more slowed learning down (models/policies/jaco2_reach).
        bc_near_weight, bc_near_m: a BC weight that depends on the state: each demo sample's BC
            term is weighted bc_weight + bc_near_weight·exp(−d / bc_near_m), d = its goal distance
            [m], so the demonstrator's posture is imitated hardest where the reach is decided
            (near the goal, where the human rules are judged). 0: the plain bc_weight.
        q_filter: apply BC only where the critic rates the demo action above the actor's (Nair's
            Q-filter). Off for the reach env: its learner reward hardly values the human rules,
            so the critic prefers faster rule-breaking actions and the filter would switch off
            the rules' only teacher.
    """

    hidden: tuple[int, ...] = (256, 256, 256)
    lr_actor: float = 1e-3
    lr_critic: float = 1e-3
    gamma: float = 0.98
    polyak: float = 0.95
    action_l2: float = 1.0
    batch_size: int = 256
    clip_obs: float = 200.0
    norm_clip: float = 5.0
    norm_eps: float = 1e-2
    noise_eps: float = 0.2
    random_eps: float = 0.3
    q_clip: tuple[float, float] | None = (-1.0 / (1.0 - 0.98), 0.0)
    goal_delta: bool = True
    twin_q: bool = False
    target_noise: float = 0.0
    z4: Z4Symmetry | None = None
    log_distance: bool = False
    bc_weight: float = 0.0
    bc_near_weight: float = 0.0
    bc_near_m: float = 0.05
    q_filter: bool = True

    def to_json(self) -> dict:
        return asdict(self)


class Batch(NamedTuple):
    """A minibatch of (relabelled) transitions, numpy arrays with a leading batch axis."""

    obs: np.ndarray
    ag: np.ndarray
    goal: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    obs_next: np.ndarray
    ag_next: np.ndarray
    terminal: np.ndarray


@dataclass
class Normalizer:
    """Running mean/std over everything seen (baselines' Normalizer), clipped output."""

    size: int
    eps: float = 1e-2
    clip: float = 5.0
    total: np.ndarray = field(init=False)
    total_sq: np.ndarray = field(init=False)
    count: float = field(init=False, default=0.0)
    mean: np.ndarray = field(init=False)
    std: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.total = np.zeros(self.size)
        self.total_sq = np.zeros(self.size)
        self.mean = np.zeros(self.size, dtype=np.float32)
        self.std = np.ones(self.size, dtype=np.float32)

    def update(self, values: np.ndarray) -> None:
        values = np.asarray(values, dtype=np.float64).reshape(-1, self.size)
        self.total += values.sum(axis=0)
        self.total_sq += np.square(values).sum(axis=0)
        self.count += values.shape[0]
        mean = self.total / self.count
        var = np.maximum(self.eps**2, self.total_sq / self.count - np.square(mean))
        self.mean = mean.astype(np.float32)
        self.std = np.sqrt(var).astype(np.float32)

    def __call__(self, values: np.ndarray) -> np.ndarray:
        return np.clip((values - self.mean) / self.std, -self.clip, self.clip)

    def state(self) -> dict:
        return {"total": self.total.copy(), "total_sq": self.total_sq.copy(), "count": self.count,
                "mean": self.mean.copy(), "std": self.std.copy()}

    def load(self, state: dict) -> None:
        self.total, self.total_sq = state["total"].copy(), state["total_sq"].copy()
        self.count, self.mean, self.std = state["count"], state["mean"].copy(), state["std"].copy()


def mlp(sizes: list[int], out_act: nn.Module | None) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


class DDPGAgent:
    """Actor-critic pair with targets, normalisers and the DDPG update (Algorithm 1, line 22)."""

    def __init__(self, obs_dim: int, goal_dim: int, action_dim: int, config: DDPGConfig,
                 seed: int = 0) -> None:
        self.config, self.obs_dim, self.goal_dim, self.action_dim = config, obs_dim, goal_dim, action_dim
        self.obs_norm = Normalizer(obs_dim, config.norm_eps, config.norm_clip)
        self.goal_norm = Normalizer(goal_dim, config.norm_eps, config.norm_clip)
        self.delta_norm = Normalizer(goal_dim, config.norm_eps, config.norm_clip)
        self.dist_norm = Normalizer(1, config.norm_eps, config.norm_clip)
        in_dim = obs_dim + goal_dim * (2 if config.goal_delta else 1) + int(config.log_distance)
        torch.manual_seed(seed)
        self.actor = mlp([in_dim, *config.hidden, action_dim], nn.Tanh())
        self.critic = mlp([in_dim + action_dim, *config.hidden, 1 + int(config.twin_q)], None)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr_actor)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr_critic)

    def features(self, obs: np.ndarray, ag: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Normalised network input [obs, goal, (goal - achieved)] as float32."""
        c = self.config.clip_obs
        if self.config.z4 is not None:
            obs, ag, goal = canonicalize(obs, ag, goal, self.config.z4)
        obs, ag, goal = np.clip(obs, -c, c), np.clip(ag, -c, c), np.clip(goal, -c, c)
        parts = [self.obs_norm(obs), self.goal_norm(goal)]
        if self.config.goal_delta:
            parts.append(self.delta_norm(goal - ag))
        if self.config.log_distance:
            parts.append(self.dist_norm(log_distance(ag, goal)))
        return np.concatenate(parts, axis=-1).astype(np.float32)

    def update_normalizers(self, obs: np.ndarray, ag: np.ndarray, goal: np.ndarray) -> None:
        if self.config.z4 is not None:
            obs, ag, goal = canonicalize(obs, ag, goal, self.config.z4)
        self.obs_norm.update(obs)
        self.goal_norm.update(goal)
        self.delta_norm.update(goal - ag)
        if self.config.log_distance:
            self.dist_norm.update(log_distance(ag, goal))

    def act(self, obs: np.ndarray, ag: np.ndarray, goal: np.ndarray,
            rng: np.random.Generator | None = None) -> np.ndarray:
        """Action in [-1, 1]^action_dim; with ``rng``, Gaussian + random-eps exploration."""
        x = torch.from_numpy(self.features(obs, ag, goal))
        with torch.no_grad():
            u = self.actor(x).numpy()
        if rng is None:
            return u
        u = np.clip(u + self.config.noise_eps * rng.standard_normal(u.shape), -1.0, 1.0)
        random_u = rng.uniform(-1.0, 1.0, size=u.shape)
        pick = rng.uniform(size=u.shape[:-1] + (1,)) < self.config.random_eps
        return np.where(pick, random_u, u).astype(np.float32)

    def update(self, batch: Batch | None, demo: Batch | None = None, demo_bc: np.ndarray | None = None,
               q_filter: bool | None = None, bc_only: bool = False) -> tuple[float, float]:
        """One gradient step on critic and actor; returns (critic_loss, actor_loss).

        With ``demo`` (a minibatch from the demonstration buffer; ``batch`` None: demos only) both
        train the critic and the −Q term; ``demo_bc`` (bool per demo sample, default all) marks the samples the BC
        loss applies to (those with their original goal), weighted by ``bc_weight`` and Q-filtered
        unless ``q_filter`` (default: the config's) is False. ``bc_only``: the actor's loss is the
        BC term alone (pretraining, while the critic's Q is still meaningless); the critic still
        takes its TD step.
        """
        cfg = self.config
        if batch is None and demo is None:
            raise ValueError("update needs a batch, a demo batch or both")
        if demo is not None:
            batch = demo if batch is None else Batch(*(np.concatenate([a, b]) for a, b in zip(batch, demo)))
        x = torch.from_numpy(self.features(batch.obs, batch.ag, batch.goal))
        x2 = torch.from_numpy(self.features(batch.obs_next, batch.ag_next, batch.goal))
        a = torch.from_numpy(batch.action.astype(np.float32))
        r = torch.from_numpy(batch.reward.astype(np.float32)).reshape(-1, 1)
        not_done = torch.from_numpy(1.0 - batch.terminal.astype(np.float32)).reshape(-1, 1)
        with torch.no_grad():
            a2 = self.actor_target(x2)
            if cfg.target_noise > 0:
                smooth = (cfg.target_noise * torch.randn_like(a2)).clamp(-2.5 * cfg.target_noise, 2.5 * cfg.target_noise)
                a2 = (a2 + smooth).clamp(-1.0, 1.0)
            q_next = self.critic_target(torch.cat([x2, a2], dim=1)).min(dim=1, keepdim=True).values
            target = r + cfg.gamma * not_done * q_next
            if cfg.q_clip is not None:
                target = target.clamp(cfg.q_clip[0], cfg.q_clip[1])
        critic_loss = (self.critic(torch.cat([x, a], dim=1)) - target).pow(2).mean()
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()
        u = self.actor(x)
        q_pi = self.critic(torch.cat([x, u], dim=1))[:, 0]
        actor_loss = torch.zeros(()) if bc_only else -q_pi.mean() + cfg.action_l2 * u.pow(2).mean()
        if demo is not None and (cfg.bc_weight > 0 or cfg.bc_near_weight > 0 or bc_only):
            n_demo = len(demo.action)
            mask = torch.ones(n_demo, dtype=torch.bool) if demo_bc is None else torch.from_numpy(np.asarray(demo_bc, bool))
            u_d, a_d, x_d = u[-n_demo:], a[-n_demo:], x[-n_demo:]
            if cfg.q_filter if q_filter is None else q_filter:
                with torch.no_grad():
                    q_demo = self.critic(torch.cat([x_d, a_d], dim=1))[:, 0]
                mask = mask & (q_demo > q_pi[-n_demo:].detach())
            err = (u_d - a_d).pow(2).sum(dim=1) * mask.float()
            if bc_only or cfg.bc_near_weight == 0:
                bc = err.sum() / n_demo
                actor_loss = actor_loss + (bc if bc_only else cfg.bc_weight * bc)
            else:  # state-dependent weight: strongest near the goal
                d = np.linalg.norm(np.asarray(demo.goal, np.float64) - np.asarray(demo.ag, np.float64), axis=-1)
                w = torch.from_numpy((cfg.bc_weight + cfg.bc_near_weight * np.exp(-d / cfg.bc_near_m)).astype(np.float32))
                actor_loss = actor_loss + (err * w).sum() / n_demo
        self.actor_opt.zero_grad()
        actor_loss.backward()
        self.actor_opt.step()
        return critic_loss.item(), actor_loss.item()

    def update_targets(self) -> None:
        p = self.config.polyak
        with torch.no_grad():
            for net, tgt in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
                for w, wt in zip(net.parameters(), tgt.parameters()):
                    wt.mul_(p).add_(w, alpha=1.0 - p)

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "obs_norm": self.obs_norm.state(), "goal_norm": self.goal_norm.state(),
            "delta_norm": self.delta_norm.state(), "dist_norm": self.dist_norm.state(),
        }

    def load_state_dict(self, state: dict) -> None:
        for name in ("actor", "critic", "actor_target", "critic_target", "actor_opt", "critic_opt"):
            getattr(self, name).load_state_dict(state[name])
        for name in ("obs_norm", "goal_norm", "delta_norm", "dist_norm"):
            if name in state:
                getattr(self, name).load(state[name])
