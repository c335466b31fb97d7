"""Train a policy: ``mimic train reach`` trains the Jaco2 DDPG+HER reach policy (seed 0).

Runs on the training host (needs torch); the import happens only when the command runs, so the
rest of ``mimic`` works on a host without torch. Writes OUT/log.csv, OUT/log.json (one row per
evaluation), OUT/checkpoint.pt (resume with --resume), OUT/policy/ (final actor) and OUT/best/
(best evaluation so far); --export DIR copies the final actor, the logs and a metadata.json there.
An OUT that already holds a run is refused unless --resume is given (choose another --out to start
afresh). Ctrl-C (or SIGTERM, SIGHUP) stops at the end of the episode in progress, saves OUT/checkpoint.pt and OUT/policy/
there and exits 130 (--resume continues exactly); invalid options exit 2 in one line.
"""

from __future__ import annotations

import argparse

TASKS = ("reach",)
USES_BUS = False  # training reads and writes files only (shared.cli adds no --router/--root)


def add_reach_arguments(p: argparse.ArgumentParser) -> None:
    """Options of the reach training (shared with ``python -m services.policy_inference.train``)."""
    p.add_argument("--steps", type=int, default=40_000, help="environment steps (default 40000; whole episodes, so the last may end a few steps past it)")
    p.add_argument("--seed", type=int, default=0, help="seeds networks, exploration, goals (default 0)")
    p.add_argument("--out", default="runs/reach", help="run folder: logs, checkpoint, policy/, best/ (default runs/reach)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in OUT from OUT/checkpoint.pt (without it, an OUT holding a run is refused)")
    p.add_argument("--export", default=None, metavar="DIR",
                   help="copy the final policy, logs and metadata.json to DIR (e.g. models/policies/jaco2_reach)")
    p.add_argument("--export-best", action="store_true",
                   help="export OUT/best (the best training evaluation) instead of the final policy")
    p.add_argument("--eval-every", type=int, default=None, help="env steps between evaluations (default 2000)")
    p.add_argument("--eval-episodes", type=int, default=None, help="episodes per evaluation (default 100)")
    p.add_argument("--checkpoint-every", type=int, default=None, help="env steps between checkpoints (default 10000)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    # DDPG + HER + demonstrations (Nair et al. 2018); unset: reach_config's defaults
    p.add_argument("--demo-episodes", type=int, default=None,
                   help="rule-planner demonstrations generated before training; their steps count in --steps (default 1 per 200 steps, at most 200)")
    p.add_argument("--bc-weight", type=float, default=None, help="behaviour-cloning loss weight on demo samples (default 1)")
    p.add_argument("--q-filter", type=lambda v: v.lower() in ("1", "true", "yes", "on"), default=None,
                   metavar="{on,off}", help="BC only where Q(s, a_demo) > Q(s, pi(s)) (default off)")
    p.add_argument("--demo-batch-size", type=int, default=None, help="demo samples added to each minibatch (default 64)")
    p.add_argument("--bc-pretrain-updates", type=int, default=None, help="BC-only updates on the demos before training (default 0)")
    p.add_argument("--bc-near-weight", type=float, default=None,
                   help="extra BC weight near the goal: bc_weight + W·exp(-d / --bc-near-m) per demo sample (default 0)")
    p.add_argument("--bc-near-m", type=float, default=None, help="distance scale [m] of --bc-near-weight (default 0.05)")
    # the learner's reward bounds and terminal for the human rules (services/policy_inference/train.py)
    p.add_argument("--rule-bonus", type=float, default=None, metavar="R",
                   help="the learner's reward for reaching with every rule held (the seed's rt = 10; default 0: the bonus clipped off)")
    p.add_argument("--learner-terminal", choices=("reached", "all_hold"), default=None,
                   help="learner terminal: the first waypoint within 1 cm, or reached with every rule held (default reached)")
    p.add_argument("--rule-scale", type=float, default=None,
                   help="the learner's reward weights the rule terms r2, r3, r4 this many times more (default 1)")
    p.add_argument("--reach-reward", type=float, default=None, metavar="R",
                   help="the learner's reward for reaching with some rule broken (default: the env's rt there)")
    p.add_argument("--twin-q", type=lambda v: v.lower() in ("1", "true", "yes", "on"), default=None, metavar="{on,off}",
                   help="TD3's clipped double Q in the critic target, against over-estimation (default off)")
    # the working region targets are drawn from (services/policy_inference/env.py WorkingRegion)
    p.add_argument("--region-radius", type=float_pair, default=None, metavar="MIN,MAX",
                   help="targets' distance from the shoulder [m] (default 0.45,0.78); recorded in the policy, "
                        "so scripts/evaluate_reach.py evaluates on the same region")
    p.add_argument("--region-elevation", type=float_pair, default=None, metavar="MIN,MAX",
                   help="targets' elevation above the shoulder's horizontal plane [rad] (default -0.35,0.35; write a negative MIN as --region-elevation=-0.35,0.85)")
    p.add_argument("--reward-ramp", type=_step_pair, default=None, metavar="START,END",
                   help="--rule-bonus/--rule-scale/--reach-reward blend in from env step START to END; before START the committed reward (default: from the start)")


def _pair(text: str, cast: type, what: str) -> tuple:
    try:
        first, second = (cast(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected {what}; got {text!r}") from exc
    return first, second


def _step_pair(text: str) -> tuple[int, int]:
    return _pair(text, int, "START,END env steps (two integers)")


def float_pair(text: str) -> tuple[float, float]:
    """MIN,MAX of a region bound; the order and range checks are WorkingRegion's (a clear error)."""
    return _pair(text, float, "MIN,MAX (two numbers)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("task", choices=TASKS, help="what to train (reach: Jaco2 DDPG+HER reach policy)")
    add_reach_arguments(p)


# option: (lowest valid value, what it counts); None values are the defaults, always valid
LOWER_BOUNDS = {"steps": (1, "environment steps"), "eval_every": (1, "env steps between evaluations"),
                "eval_episodes": (1, "episodes per evaluation"), "checkpoint_every": (1, "env steps between checkpoints"),
                "demo_episodes": (0, "demonstrations (0: none)"), "demo_batch_size": (1, "demo samples per minibatch"),
                "bc_weight": (0, "a loss weight"), "bc_pretrain_updates": (0, "updates"),
                "bc_near_weight": (0, "a loss weight")}
BC_OPTIONS = ("bc_weight", "q_filter", "demo_batch_size", "bc_pretrain_updates", "bc_near_weight", "bc_near_m")


def check_options(args: argparse.Namespace) -> tuple[str | None, list[str]]:
    """The first invalid option as one line (None: all valid), and one line per option that would be ignored.

    Checked before torch is imported or any file is touched, so a typo costs nothing.
    """
    for name, (low, what) in LOWER_BOUNDS.items():
        value = getattr(args, name, None)
        if value is not None and not value >= low:  # `not ≥`: NaN is refused too
            return f"--{name.replace('_', '-')} must be ≥ {low} ({what}); got {value}", []
    if getattr(args, "bc_near_m", None) is not None and not args.bc_near_m > 0:
        return f"--bc-near-m must be > 0 [m]; got {args.bc_near_m}", []
    warnings = []
    given = [f"--{k.replace('_', '-')}" for k in BC_OPTIONS if getattr(args, k, None) is not None]
    if getattr(args, "demo_episodes", None) == 0 and given:
        warnings.append(f"{', '.join(given)} ignored: --demo-episodes 0 trains without demonstrations")
    if args.export_best and not args.export:
        warnings.append("--export-best ignored: it picks what --export DIR copies, and no --export was given")
    return None, warnings


def run(args: argparse.Namespace) -> int:
    error, warnings = check_options(args)
    if error is not None:
        print(f"mimic train {args.task}: {error}")
        return 2
    for line in warnings:
        print(f"mimic train {args.task}: warning: {line}")
    from services.policy_inference.train import run_reach  # torch: only on the training host

    return run_reach(args)
