"""Benchmark the Jaco2 reach env: µs per step/reset, HER compute_reward, vs baselines in the same process.

Baselines: (a) the same step paying the reward through the vectorised numpy path on a batch of one
(what the env did before its plain-float path); (b) a physics step: position actuators driven to
the new joint targets for 0.1 s of `mj_step` at 2 ms (what a dynamic env would cost).
Run: .venv/bin/python scripts/bench_reach_env.py [--steps N] [--repeats R]
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np

from services.policy_inference import rules
from services.policy_inference.env import ReachEnv


def _time_steps(env: ReachEnv, actions: np.ndarray, step) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - start) / len(actions) * 1e6


def _numpy_reward_step(env: ReachEnv):
    def step(a):
        obs, _, terminated, truncated, info = env.step(a)
        rules.evaluate(obs["achieved_goal"], obs["desired_goal"], info["reward_state"], env.settings.reward)
        return obs, 0.0, terminated, truncated, info

    return step


def _physics_step(env: ReachEnv):
    model = env.model
    data = mujoco.MjData(model)
    substeps = int(round(0.1 / model.opt.timestep))

    def step(a):
        out = env.step(a)
        data.ctrl[:6] = out[4]["q"]
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        return out

    return step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    env = ReachEnv()
    actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, 6)).astype(np.float32)

    ours = [_time_steps(env, actions, env.step) for _ in range(args.repeats)]
    numpy_path = [_time_steps(env, actions, _numpy_reward_step(env)) for _ in range(args.repeats)]
    physics = [_time_steps(env, actions[: args.steps // 10], _physics_step(env)) for _ in range(args.repeats)]

    resets = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        for s in range(500):
            env.reset(seed=s)
        resets.append((time.perf_counter() - start) / 500 * 1e6)

    # HER relabelling: 256 transitions per compute_reward call
    env.reset(seed=0)
    infos, achieved = [], []
    for a in actions[:256]:
        obs, _, terminated, truncated, info = env.step(a)
        infos.append(info)
        achieved.append(obs["achieved_goal"])
        if terminated or truncated:
            env.reset()
    achieved = np.array(achieved)
    goals = achieved[np.random.default_rng(1).permutation(256)]
    states = {"reward_state": np.stack([i["reward_state"] for i in infos])}
    her = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        for _ in range(200):
            env.compute_reward(achieved, goals, states)
        her.append((time.perf_counter() - start) / 200 * 1e6)

    med = statistics.median
    print(f"env.step (kinematic, plain-float reward)   median {med(ours):8.1f} µs/step")
    print(f"baseline: + numpy reward on a batch of 1    median {med(numpy_path):8.1f} µs/step"
          f"  ({med(numpy_path) / med(ours):.1f}× ours)")
    print(f"baseline: + 0.1 s physics (50 mj_step)      median {med(physics):8.1f} µs/step"
          f"  ({med(physics) / med(ours):.1f}× ours)")
    print(f"env.reset                                  median {med(resets):8.1f} µs")
    print(f"compute_reward, batch of 256 (dict of arrays) median {med(her):8.1f} µs"
          f"  ({med(her) / 256:.2f} µs/transition)")


if __name__ == "__main__":
    main()
