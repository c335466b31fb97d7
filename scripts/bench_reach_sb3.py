"""Side by side on the Jaco2 reach env: Stable-Baselines3 DDPG + HerReplayBuffer vs mimic's DDPG+HER.

Same env, seed, step budget, evaluation episodes (fixed reset seeds) and machine, one torch thread
each. SB3 as in /work/shared/ANCHORS.md: "future", k = 4, [256, 256], γ 0.95, batch 256, one
gradient step per env step, Gaussian action noise σ = 0.1 of the bound. Training time excludes
evaluation for both. Prints success rate and median final error vs steps and wall time, and the
time-to-same-success ratio (SB3 time / ours to reach the best success SB3 reached; if SB3 never
succeeds, to reach SB3's best median final error).

    python scripts/bench_reach_sb3.py --steps 40000 --seed 0
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from services.policy_inference.train import make_reach_env, train_reach


def sb3_run(algo: str, steps: int, seed: int, eval_every: int, eval_episodes: int, eval_seed: int,
            stop_on_success: bool = False) -> list[dict]:
    from stable_baselines3 import DDPG, SAC, TD3, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    env, eval_env = make_reach_env(), make_reach_env()
    n_act = env.action_space.shape[0]
    kwargs = dict(replay_buffer_class=HerReplayBuffer,
                  replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future", copy_info_dict=True),
                  policy_kwargs=dict(net_arch=[256, 256]), gamma=0.95, batch_size=256, learning_starts=1000,
                  seed=seed, verbose=0, device="cpu")
    if algo != "sac":
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n_act), 0.1 * env.action_space.high)
    model = {"ddpg": DDPG, "td3": TD3, "sac": SAC}[algo]("MultiInputPolicy", env, **kwargs)
    rows: list[dict] = []
    clock = {"start": time.perf_counter(), "eval": 0.0}

    class Eval(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                t0 = time.perf_counter()
                success, dist = [], []
                for i in range(eval_episodes):
                    ob, _ = eval_env.reset(seed=eval_seed + i)
                    for _ in range(200):
                        action, _ = model.predict(ob, deterministic=True)
                        ob, _, terminated, truncated, info = eval_env.step(action)
                        if terminated or truncated or (stop_on_success and info.get("is_success", False)):
                            break
                    success.append(float(info.get("is_success", 0.0)))
                    dist.append(float(np.linalg.norm(ob["achieved_goal"] - ob["desired_goal"])))
                clock["eval"] += time.perf_counter() - t0
                rows.append({"step": self.num_timesteps,
                             "train_s": time.perf_counter() - clock["start"] - clock["eval"],
                             "success": float(np.mean(success)), "final_dist_median_m": float(np.median(dist))})
            return True

    model.learn(total_timesteps=steps, callback=Eval())
    return rows


def read_ours(path: Path, steps: int, seed: int, eval_episodes: int, eval_seed: int, wait_s: float = 3600) -> list[dict]:
    """Our curve from a `mimic train reach` log.json run alongside (waits for it to reach ``steps``)."""
    deadline = time.monotonic() + wait_s
    while True:
        log = json.loads(path.read_text()) if path.exists() else {"rows": []}
        if log["rows"] and log["rows"][-1]["step"] >= steps:
            break
        if time.monotonic() > deadline:
            raise SystemExit(f"{path}: no row at step {steps} after {wait_s:.0f} s")
        time.sleep(10)
    cfg = log["config"]
    if (cfg["seed"], cfg["eval_episodes"], cfg["eval_seed"]) != (seed, eval_episodes, eval_seed):
        raise SystemExit(f"{path}: seed/eval_episodes/eval_seed {cfg['seed']}, {cfg['eval_episodes']}, {cfg['eval_seed']}"
                         f" differ from this benchmark's {seed}, {eval_episodes}, {eval_seed}")
    rows = [r for r in log["rows"] if r["step"] < steps + 20]
    print(f"ours: {len(rows)} evaluations from {path}", flush=True)
    return rows


def first_time(rows: list[dict], ok) -> float | None:
    return next((r["train_s"] for r in rows if ok(r)), None)


def compare(ours: list[dict], theirs: list[dict], name: str) -> None:
    best = max(r["success"] for r in theirs)
    if best > 0:
        level, ok, what = best, (lambda r: r["success"] >= best), f"success >= {100 * best:.1f} %"
    else:
        level = min(r["final_dist_median_m"] for r in theirs)
        ok, what = (lambda r: r["final_dist_median_m"] <= level), f"median final error <= {100 * level:.2f} cm"
    t_theirs, t_ours = first_time(theirs, ok), first_time(ours, ok)
    ratio = f"{t_theirs / t_ours:.2f}x" if t_ours else "ours never got there"
    t_ours_txt = f"{t_ours:.0f} s" if t_ours else "never"
    print(f"time to {what}: {name} {t_theirs:.0f} s, ours {t_ours_txt} -> speed-up {ratio}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=40_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=4_000)
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--algos", default="ddpg", help="SB3 algorithms, comma separated: ddpg,td3,sac")
    parser.add_argument("--out", default="runs/bench_reach")
    parser.add_argument("--end-success", action="store_true",
                        help="judge SB3's evaluation episodes at the last step; default: cut at the first success, as "
                             "ours is evaluated (reach_config's success_terminal_m) and as policy-inference plans")
    parser.add_argument("--ours-log", default=None, metavar="LOG_JSON",
                        help="take our curve from the log.json of a `mimic train reach` run started alongside (same seed and "
                             "evaluation episodes, same machine and load) instead of training ours first")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    eval_seed = 10_000_000
    results = {}
    t0 = time.perf_counter()
    if not args.ours_log:
        ours = train_reach(args.steps, args.seed, Path(args.out) / "ours", progress=False, eval_every=args.eval_every,
                           eval_episodes=args.eval_episodes, eval_seed=eval_seed)
        results["ours"] = ours.rows
        print(f"ours done in {time.perf_counter() - t0:.0f} s wall", flush=True)
    for algo in args.algos.split(","):
        t0 = time.perf_counter()
        results[f"sb3_{algo}"] = sb3_run(algo, args.steps, args.seed, args.eval_every, args.eval_episodes, eval_seed,
                                         stop_on_success=not args.end_success)
        print(f"sb3_{algo} done in {time.perf_counter() - t0:.0f} s wall", flush=True)
    if args.ours_log:
        results = {"ours": read_ours(Path(args.ours_log), args.steps, args.seed, args.eval_episodes, eval_seed), **results}
    print(f"\n{'run':<10} {'step':>7} {'train_s':>8} {'success %':>10} {'median err cm':>14}")
    for name, rows in results.items():
        for r in rows:
            print(f"{name:<10} {r['step']:>7} {r['train_s']:>8.0f} {100 * r['success']:>10.1f} "
                  f"{100 * r['final_dist_median_m']:>14.2f}")
    for name, rows in results.items():
        if name != "ours":
            compare(results["ours"], rows, name)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_reach_sb3.json").write_text(json.dumps(results, indent=1))
    print(f"curves in {out / 'bench_reach_sb3.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
