"""Evaluate Jaco2 reach planners (seed 0 Tables 3–5, Figs. 17–18): markdown tables, JSON and PNGs.

Run: .venv/bin/python scripts/evaluate_reach.py [--policy models/policies/jaco2_reach] [--baseline dls]
         [--per-octant 200] [--heldout 1000] [--seed 20261213] [--stop-on all_hold,reached] [--refine on,off]
         [--no-rule-feasible]
         [--region policy|default] [--region-radius MIN,MAX] [--region-elevation=MIN,MAX] --out runs/reach_eval

The octant and held-out targets are drawn from the working region the policy was trained on (the
``region`` its policy.json records; policies from before that record have the default region),
unless --region default or explicit bounds say otherwise. The baseline is judged on the same targets.
``--refine`` evaluates the policy with the rule planner's refinement (``on``, what policy-inference
runs by default: label ``ddpg_her+refine``), without it (``off``: the policy's waypoints alone), or both;
the rule-blind baseline is never refined.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from services.policy_inference.evaluate import EVAL_SEED, EvalSettings, evaluate, figures, markdown, write
from services.policy_inference.rollout import STOP_CHOICES, dls_policy
from shared.cli.train import float_pair
from shared.errors import MimicError

DEFAULT_POLICY = "models/policies/jaco2_reach"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default=None, help=f"saved policy folder (default {DEFAULT_POLICY} if present; 'none': no learned policy)")
    parser.add_argument("--baseline", choices=["dls", "none"], default="none",
                        help="also evaluate a baseline planner (dls: damped-least-squares Jacobian controller)")
    parser.add_argument("--per-octant", type=int, default=200, help="reaches per octant, ≥ 0 (default 200, seed Table 5)")
    parser.add_argument("--heldout", type=int, default=1000, help="held-out targets over all octants, ≥ 0 (default 1000)")
    parser.add_argument("--seed", type=int, default=EVAL_SEED, help=f"target sampling seed, not training's (default {EVAL_SEED})")
    parser.add_argument("--out", default="runs/reach_eval",
                        help="folder for reach_eval.{md,json} and figures (default runs/reach_eval); an earlier "
                             "evaluation's files there are removed first")
    parser.add_argument("--stop-on", default="all_hold",
                        help=f"comma-separated planner stop rules, one evaluation each ({', '.join(STOP_CHOICES)}; "
                             "all_hold: stop at the first waypoint reached with every rule held, reached: within 1 cm, "
                             "never: always T steps; default all_hold)")
    parser.add_argument("--refine", default="on",
                        help="comma-separated: on (the policy's rollouts finished by the rule planner, as policy-inference "
                             "runs them), off (the policy alone), or on,off (default on)")
    parser.add_argument("--no-rule-feasible", action="store_true",
                        help="skip the rule-feasible subsets (targets the rule planner finds a human-like pose for; "
                             "~20 ms per target to decide)")
    parser.add_argument("--region", choices=["policy", "default"], default="policy",
                        help="working region of the octant and held-out targets: the one the policy was trained on "
                             "(default), or env.WorkingRegion's default bounds")
    parser.add_argument("--region-radius", type=float_pair, default=None, metavar="MIN,MAX",
                        help="override the region's distance from the shoulder [m]")
    parser.add_argument("--region-elevation", type=float_pair, default=None, metavar="MIN,MAX",
                        help="override the region's elevation [rad] (negative MIN: --region-elevation=-0.35,0.85)")
    args = parser.parse_args(argv)
    if args.per_octant < 0 or args.heldout < 0 or args.per_octant + args.heldout == 0:
        parser.error(f"--per-octant and --heldout take counts ≥ 0, at least one > 0; got {args.per_octant} and {args.heldout}")
    stops = args.stop_on.split(",")
    if not stops or any(s not in STOP_CHOICES for s in stops):
        parser.error(f"--stop-on takes {', '.join(STOP_CHOICES)}; got {args.stop_on!r}")
    refines = args.refine.split(",")
    if not refines or any(r not in ("on", "off") for r in refines):
        parser.error(f"--refine takes on, off or both comma-separated; got {args.refine!r}")
    if "on" in refines and "never" in stops:
        parser.error("--refine on needs a stop rule (reached or all_hold), not --stop-on never")
    planners: list[tuple[str, object]] = []
    policy_dir = args.policy or (DEFAULT_POLICY if Path(DEFAULT_POLICY, "policy.json").is_file() else None)
    policy_dir = None if policy_dir == "none" else policy_dir
    try:
        region = eval_region(policy_dir if args.region == "policy" else None, args.region_radius, args.region_elevation)
    except MimicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    base = replace(EvalSettings(), per_octant=args.per_octant, heldout=args.heldout, seed=args.seed,
                   rule_feasible=not args.no_rule_feasible)
    base = replace(base, rollout=replace(base.rollout, env=replace(base.rollout.env, region=region)))
    print(f"working region: {region.to_json()}")
    if policy_dir is not None:
        from services.policy_inference.env import ReachEnv
        from services.policy_inference.policy import Policy  # torch: only when a policy is evaluated

        try:
            planners.append(("ddpg_her", Policy.load(policy_dir, env=ReachEnv(base.rollout.env))))
        except MimicError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    if args.baseline == "dls":
        planners.append(("dls", None))
    if not planners:
        why = "--policy none" if args.policy == "none" else f"no policy at {DEFAULT_POLICY}"
        print(f"error: {why} and no --baseline; nothing to evaluate", file=sys.stderr)
        return 2
    cleared = clear_outputs(Path(args.out))
    if cleared:
        print(f"removed {cleared} files of an earlier evaluation in {args.out}")
    reports = []
    for name, policy in planners:
        if policy is None:  # the DLS controller needs the planner's env model; any ReachEnv's is the same
            from services.policy_inference.env import ReachEnv

            policy = dls_policy(ReachEnv(base.rollout.env))
        for stop in stops:
            for refine in refines if name == "ddpg_her" else ["off"]:
                settings = replace(base, rollout=replace(base.rollout, stop_on=stop, refine=refine == "on"))
                label = name + ("+refine" if refine == "on" else "") + (f"/stop:{stop}" if len(stops) > 1 else "")
                report, targets = evaluate(policy, settings, label)
                report["stop_on"] = stop
                report["refine"] = refine == "on"
                report["source"] = policy_dir if name == "ddpg_her" else "services.policy_inference.rollout.dls_policy"
                fig_name = label.replace("/stop:", "_stop_").replace("+", "_")
                report["figures"] = [str(p) for p in figures(targets, args.out, fig_name)]
                reports.append(report)
                print(f"{label}: {report['rollouts']} rollouts, {report['ms_per_step']:.3f} ms per step (policy + env"
                      f"{' + refinement' if refine == 'on' else ''}), {report['ms_per_plan']:.1f} ms per plan")
    js, md = write(reports, args.out)
    print(markdown(reports))
    print(f"wrote {md}, {js} and {sum(len(r['figures']) for r in reports)} figures in {args.out}")
    return 0


def clear_outputs(out: Path) -> int:
    """Remove an earlier evaluation's reach_eval.{json,md} and figures from ``out`` (their number), so the
    folder never mixes two evaluations, even when this one stops half-way or makes other figures."""
    stale = [out / "reach_eval.json", out / "reach_eval.md", *out.glob("fig17_elbow_wrist_*.png"),
             *out.glob("fig18_beta1_distance_*.png")]
    stale = [p for p in stale if p.is_file()]
    for path in stale:
        path.unlink()
    return len(stale)


def eval_region(policy_dir: str | None, radius: tuple[float, float] | None, elevation: tuple[float, float] | None):
    """The WorkingRegion to draw targets from: the policy's recorded one (or the default), with
    any explicit bound replacing its counterpart. MimicError for a malformed record or bad bounds."""
    import json

    from services.policy_inference.env import WorkingRegion

    region = WorkingRegion()
    path = Path(policy_dir, "policy.json") if policy_dir is not None else None
    if path is not None and path.is_file():  # a missing policy is Policy.load's error to report
        try:
            stats = json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise MimicError(f"{path}: not JSON ({exc})") from exc
        if not isinstance(stats, dict):
            raise MimicError(f"{path}: expected a JSON object, got a JSON {type(stats).__name__}")
        recorded = stats.get("region")
        if recorded is not None:
            region = WorkingRegion.from_json(recorded)
    return replace(region, **{k: v for k, v in (("radius_m", radius), ("elevation_rad", elevation)) if v is not None})


if __name__ == "__main__":
    raise SystemExit(main())
