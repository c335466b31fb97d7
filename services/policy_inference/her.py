"""Episode replay buffer with HER "future" relabelling (seed 0 Algorithm 1, lines 18-22), vectorised.

Hand-written (not SB3's HerReplayBuffer) so relabelling can be sampled lazily per minibatch in a
few numpy ops, episodes may end early (a collision terminates, Algorithm 1 line 12), and the
sampled indices can be returned for tests.

Relabelling follows baselines' ``make_sample_her_transitions``: a sampled transition t of an
episode of length L keeps its goal with probability 1/(1+k) and otherwise gets the achieved goal
ag[t'] with t' uniform in [t+1, L] (ag[t'] is what the arm achieved after transition t'-1 >= t, so
the new goal comes from the same episode at a later-or-equal step). Rewards are always recomputed
with the environment's vectorised ``compute_reward(achieved_next, goal, infos)``, infos being the
object array of per-step info dicts (the same call Stable-Baselines3 makes), so goal-dependent
reward terms are recomputed for relabelled goals. ``terminal`` (collision) is taken as goal-free.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from services.policy_inference.ddpg import Batch
from shared.errors import MimicError

RewardFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


class SampleIndex(NamedTuple):
    """Where each sampled transition came from: episode slot, step t, goal step t' (-1: kept)."""

    episode: np.ndarray
    t: np.ndarray
    goal_t: np.ndarray


class HerBuffer:
    """Ring buffer of whole episodes (at most ``horizon`` steps each) with "future" HER sampling."""

    def __init__(self, capacity_episodes: int, horizon: int, obs_dim: int, goal_dim: int,
                 action_dim: int, compute_reward: RewardFn, n_sampled_goal: int = 4,
                 success_radius: float | None = None, terminal_fn: RewardFn | None = None) -> None:
        n, T = capacity_episodes, horizon
        self.capacity, self.horizon, self.compute_reward = n, T, compute_reward
        # for the learner, reaching a (relabelled) goal within success_radius [m], or terminal_fn(ag_next,
        # goal, infos) true, ends the episode; both are recomputed per relabelled goal
        self.success_radius, self.terminal_fn = success_radius, terminal_fn
        self.future_p = 1.0 - 1.0 / (1.0 + n_sampled_goal)
        self.obs = np.zeros((n, T + 1, obs_dim), np.float32)
        self.ag = np.zeros((n, T + 1, goal_dim), np.float32)
        self.goal = np.zeros((n, goal_dim), np.float32)
        self.action = np.zeros((n, T, action_dim), np.float32)
        self.reward = np.zeros((n, T), np.float32)
        self.terminal = np.zeros((n, T), bool)
        self.infos = np.empty((n, T), object)
        self.length = np.zeros(n, np.int64)
        self.size = 0
        self.next_slot = 0
        self.n_transitions = 0

    def store_episode(self, obs: np.ndarray, ag: np.ndarray, goal: np.ndarray, action: np.ndarray,
                      reward: np.ndarray, terminal: np.ndarray, infos: list[dict]) -> int:
        """Store one episode of L steps (obs/ag have L+1 rows); returns its slot."""
        steps = len(action)
        if not 1 <= steps <= self.horizon or len(obs) != steps + 1 or len(ag) != steps + 1:
            raise MimicError(f"episode needs 1..{self.horizon} actions and one more obs/ag row; "
                             f"got {steps} actions, {len(obs)} obs, {len(ag)} ag")
        i = self.next_slot
        self.n_transitions += steps - self.length[i]
        self.obs[i, : steps + 1], self.ag[i, : steps + 1], self.goal[i] = obs, ag, goal
        self.action[i, :steps], self.reward[i, :steps], self.terminal[i, :steps] = action, reward, terminal
        self.infos[i, :steps] = infos
        self.infos[i, steps:] = None
        self.length[i] = steps
        self.next_slot = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return i

    def sample_index(self, n: int, rng: np.random.Generator,
                     episodes: np.ndarray | None = None) -> SampleIndex:
        """Transitions uniformly over stored steps (or over ``episodes``), goals relabelled."""
        slots = np.arange(self.size) if episodes is None else np.asarray(episodes)
        cum = np.cumsum(self.length[slots])
        flat = rng.integers(cum[-1], size=n)
        pos = np.searchsorted(cum, flat, side="right")
        ep = slots[pos]
        t = flat - (cum[pos] - self.length[ep])
        relabel = rng.uniform(size=n) < self.future_p
        offset = np.floor(rng.uniform(size=n) * (self.length[ep] - t)).astype(np.int64)
        goal_t = np.where(relabel, t + 1 + offset, -1)
        return SampleIndex(ep, t, goal_t)

    def gather(self, index: SampleIndex) -> Batch:
        """The minibatch at ``index``, rewards recomputed for its (new) goals."""
        ep, t, goal_t = index
        goal = np.where((goal_t >= 0)[:, None], self.ag[ep, np.maximum(goal_t, 0)], self.goal[ep])
        ag_next = self.ag[ep, t + 1]
        reward = np.asarray(self.compute_reward(ag_next, goal, self.infos[ep, t]), np.float32)
        terminal = self.terminal[ep, t]
        if self.success_radius is not None:  # goal-dependent: recomputed for relabelled goals
            terminal = terminal | (np.linalg.norm(ag_next - goal, axis=-1) <= self.success_radius)
        if self.terminal_fn is not None:
            terminal = terminal | np.asarray(self.terminal_fn(ag_next, goal, self.infos[ep, t]), bool).reshape(-1)
        return Batch(obs=self.obs[ep, t], ag=self.ag[ep, t], goal=goal, action=self.action[ep, t],
                     reward=reward.reshape(-1), obs_next=self.obs[ep, t + 1], ag_next=ag_next,
                     terminal=terminal)

    def sample(self, n: int, rng: np.random.Generator, episodes: np.ndarray | None = None) -> Batch:
        return self.gather(self.sample_index(n, rng, episodes))

    def state(self) -> dict:
        """Everything needed to resume (only the filled slots)."""
        k = self.size
        return {"obs": self.obs[:k].copy(), "ag": self.ag[:k].copy(), "goal": self.goal[:k].copy(),
                "action": self.action[:k].copy(), "reward": self.reward[:k].copy(),
                "terminal": self.terminal[:k].copy(), "infos": self.infos[:k].copy(),
                "length": self.length[:k].copy(), "size": k, "next_slot": self.next_slot,
                "n_transitions": self.n_transitions}

    def load(self, state: dict) -> None:
        k = state["size"]
        for name in ("obs", "ag", "goal", "action", "reward", "terminal", "infos", "length"):
            getattr(self, name)[:k] = state[name]
        self.size, self.next_slot, self.n_transitions = k, state["next_slot"], state["n_transitions"]
