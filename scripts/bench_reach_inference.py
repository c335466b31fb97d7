"""Benchmark reach policy inference: µs per policy call and per rollout step, vs the DLS baseline.

Goal (issue 6): policy inference ≤ 0.2 ms per step. Measured in one process on the same goals:
(a) the policy call alone (obs dict → action; also timed call by call for median and p99), (b) a whole planned reach per step (env kinematics,
collision check, rule bookkeeping + the policy), each for the learned policy and for the DLS
controller, (c) whole plans: the policy alone (stop at the first reached waypoint), and with the
rule refinement (rollout.refine) stopping at the first reached waypoint or, as policy-inference
does by default, at the first one holding every rule; median and p99 ms per plan. Without a saved policy, a stand-in numpy MLP of the trainer's shape (17 → 256 → 256 →
6, random weights) times the forward pass (said so in the output).
Run: .venv/bin/python scripts/bench_reach_inference.py [--policy models/policies/jaco2_reach]
         [--goals 50] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from services.policy_inference.env import ReachEnv, WorkingRegion
from services.policy_inference.rollout import ReachPlanner, RolloutSettings, as_policy, dls_policy

DEFAULT_POLICY = Path("models/policies/jaco2_reach")


def stand_in_policy(seed: int = 0):
    """A 17 → 256 → 256 → 6 tanh MLP with random weights over [obs, goal, goal − achieved]."""
    rng = np.random.default_rng(seed)
    sizes = (17, 256, 256, 6)
    layers = [(rng.normal(0, 1 / np.sqrt(a), (a, b)).astype(np.float32), np.zeros(b, np.float32))
              for a, b in zip(sizes[:-1], sizes[1:])]

    def act(obs: dict) -> np.ndarray:
        g, ag = obs["desired_goal"], obs["achieved_goal"]
        x = np.concatenate([obs["observation"], g, g - ag]).astype(np.float32)
        for i, (w, b) in enumerate(layers):
            x = x @ w + b
            if i < len(layers) - 1:
                np.maximum(x, 0.0, out=x)
        return np.tanh(x)

    return act


def _observations(n: int) -> list[dict]:
    env = ReachEnv()
    obs = []
    rng = np.random.default_rng(1)
    for s in range(n):
        o, _ = env.reset(seed=s)
        obs.append(o)
        for _ in range(3):
            o, *_ = env.step(rng.uniform(-1, 1, 6))
            obs.append(o)
    return obs


def _median_us(run, repeats: int) -> tuple[float, float]:
    """Median (wall, thread CPU) µs per unit of `run()` (which returns its unit count)."""
    wall, cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.thread_time()
        units = max(run(), 1)
        wall.append((time.perf_counter() - w0) / units * 1e6)
        cpu.append((time.thread_time() - c0) / units * 1e6)
    return statistics.median(wall), statistics.median(cpu)


def _us_per_call(act, observations: list[dict], repeats: int) -> tuple[float, float]:
    def run() -> int:
        for o in observations:
            act(o)
        return len(observations)

    return _median_us(run, repeats)


def _per_call_percentiles(act, observations: list[dict], repeats: int) -> tuple[float, float]:
    """Median and p99 wall µs of single policy calls (each call timed on its own)."""
    times = []
    for _ in range(repeats):
        for o in observations:
            t0 = time.perf_counter_ns()
            act(o)
            times.append((time.perf_counter_ns() - t0) / 1e3)
    return float(np.median(times)), float(np.percentile(times, 99))


def _us_per_rollout_step(planner: ReachPlanner, goals: np.ndarray, repeats: int) -> tuple[float, float]:
    return _median_us(lambda: sum(planner.plan(g).steps for g in goals), repeats)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, default=None, help=f"saved policy folder (default {DEFAULT_POLICY})")
    parser.add_argument("--goals", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    folder = args.policy or DEFAULT_POLICY
    if (folder / "policy.json").is_file():
        from services.policy_inference.policy import Policy

        learned, label = as_policy(Policy.load(folder)), f"learned policy {folder}"
    else:
        learned, label = stand_in_policy(), "STAND-IN random MLP 17-256-256-6 (no saved policy found)"
    env = ReachEnv()
    dls = dls_policy(env)
    observations = _observations(max(args.goals // 4, 5))
    rng = np.random.default_rng(2)
    goals = np.array([WorkingRegion().sample(rng, k % 4 + 1) for k in range(args.goals)])
    never = replace(RolloutSettings(), stop_on="never")  # every reach takes all T = 20 steps
    print(f"{label}; {len(observations)} observations, {args.goals} goals x 20 steps, median of {args.repeats}")
    pol_call = _us_per_call(learned, observations, args.repeats)
    dls_call = _us_per_call(dls, observations, args.repeats)
    pol_step = _us_per_rollout_step(ReachPlanner(learned, never), goals, args.repeats)
    dls_step = _us_per_rollout_step(ReachPlanner(dls, never), goals, args.repeats)
    print("                        wall µs   CPU µs   (CPU: thread time, robust to a shared machine)")
    print(f"policy call:           {pol_call[0]:8.1f} {pol_call[1]:8.1f}   goal ≤ 200 µs: "
          f"{'met' if max(pol_call) <= 200 else 'NOT met'}")
    single = _per_call_percentiles(learned, observations, args.repeats)
    print(f"policy call, one by one: median {single[0]:.1f} µs, p99 {single[1]:.1f} µs wall")
    print(f"DLS call:              {dls_call[0]:8.1f} {dls_call[1]:8.1f}   policy / DLS (CPU) = {pol_call[1] / dls_call[1]:.2f}")
    print(f"rollout step, policy:  {pol_step[0]:8.1f} {pol_step[1]:8.1f}   policy + env kinematics, collisions, rules")
    print(f"rollout step, DLS:     {dls_step[0]:8.1f} {dls_step[1]:8.1f}   policy / DLS (CPU) = {pol_step[1] / dls_step[1]:.2f}")
    print(f"planned reach (20 steps), policy: {20 * pol_step[0] / 1e3:.2f} ms wall, {20 * pol_step[1] / 1e3:.2f} ms CPU")
    for stop, refine in (("reached", False), ("reached", True), ("all_hold", True)):  # the last: policy-inference's default
        planner = ReachPlanner(learned, RolloutSettings(stop_on=stop, refine=refine))
        ms, refined = [], 0
        for _ in range(max(args.repeats // 2, 1)):
            for g in goals:
                t0 = time.perf_counter()
                refined += planner.plan(g).refined_steps > 0
                ms.append((time.perf_counter() - t0) * 1e3)
        what = f"stop {stop:<8}, " + ("with rule refinement" if refine else "policy only         ")
        print(f"plan, {what}: median {np.median(ms):7.2f} ms, p99 {np.percentile(ms, 99):7.2f} ms"
              + (f"  ({refined / len(ms):.0%} of the plans refined)" if refine else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
