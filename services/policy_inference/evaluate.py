"""Reach evaluation (seed 0 §V.B–C): success per octant and on held-out targets, human rules, G1–G4.

What is measured, for one planner (a policy rolled out by `rollout.ReachPlanner`):
- Table 5: `per_octant` reaches per octant plus `heldout` targets over all octants, each drawn
  from the env's WorkingRegion with a Generator seeded by EVAL_SEED (training draws its goals
  from reset seeds of its own Generator, so these targets are held out). Success = final error
  ≤ 1 cm without collision.
- Among successes, each human rule (HUMAN_RULES) held at every step after the start, kept once
  held, and at the end.
- The same on the *rule-feasible* subsets (``rule_feasible``): the targets for which the rule
  planner (demos.RulePlanner) finds a pose within 2 mm with every rule held and the travel the
  episode allows. The others (16 of the 800 per-octant and 36 of the 1 000 held-out targets)
  have no human-like pose the planner finds, so the rules cannot be expected there; the rules
  goal is judged on this subset: the same draws minus the infeasible ones.
- Tables 3 and 4 for the seed's G1–G4: [min, max] of each joint and of α1′, α2′ over the waypoints.
- Fig. 17 (elbow vs wrist points along the octant's front axis per step) and Fig. 18 (β1′ against
  the distance to the goal) as PNGs (matplotlib, Agg backend).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from services.policy_inference import rules
from services.policy_inference.rollout import (
    END_RULES,
    HUMAN_RULES,
    GoalRejected,
    ReachPlanner,
    RolloutResult,
    RolloutSettings,
)

EVAL_SEED = 20_261_213
SEED_TARGETS = {"G1": (0.38, 0.45, 0.75), "G2": (-0.63, 0.55, 0.41), "G3": (-0.4, -0.5, 0.9), "G4": (0.28, -0.61, 0.88)}
SEED_TABLE5 = {1: (200, 180), 2: (200, 178), 3: (200, 182), 4: (200, 179)}  # (reaches, successes)
SEED_TABLE4 = {"G1": ((0.59, 0.61), (0.85, 1.23)), "G2": ((0.73, 1.15), (0.16, 0.78)),
               "G3": ((1.08, 1.27), (0.66, 1.56)), "G4": ((0.91, 1.09), (0.93, 1.51))}


@dataclass(frozen=True)
class EvalSettings:
    """How many reaches, which seed, which targets, and the rollout settings."""

    per_octant: int = 200
    heldout: int = 1000
    seed: int = EVAL_SEED
    targets: dict = field(default_factory=lambda: dict(SEED_TARGETS))
    rollout: RolloutSettings = field(default_factory=RolloutSettings)
    rule_feasible: bool = True  # also summarise the rule-feasible subsets (~20 ms per target)


# (goal, env settings) → a human-like pose exists; the planner is deterministic, and evaluate_reach
# judges several planners on the same targets in one process
_FEASIBLE: dict[tuple, bool] = {}


def rule_feasible(goals: np.ndarray, settings: RolloutSettings) -> np.ndarray:
    """Boolean mask: goals [m] (N, 3) for which demos.RulePlanner finds a human-like final pose."""
    from services.policy_inference.demos import RulePlanner

    planner = None
    out = []
    for g in np.asarray(goals, float).reshape(-1, 3):
        key = (tuple(g.tolist()), settings.env)  # every env setting the planner reads (ReachSettings is frozen)
        if key not in _FEASIBLE:
            planner = planner or RulePlanner(settings.env)
            _FEASIBLE[key] = planner.solve(g) is not None
        out.append(_FEASIBLE[key])
    return np.array(out, bool)


def sample_targets(settings: EvalSettings) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """Goals [m]: (per_octant, 3) for each octant 1..4, and (heldout, 3) with uniform random octants."""
    region = settings.rollout.env.region
    per = {}
    for k in rules.OCTANTS:
        rng = np.random.default_rng([settings.seed, k])
        per[k] = np.array([region.sample(rng, k) for _ in range(settings.per_octant)]).reshape(-1, 3)
    rng = np.random.default_rng([settings.seed, 0])
    octs = rng.integers(1, 5, settings.heldout)
    held = np.array([region.sample(rng, int(k)) for k in octs]).reshape(-1, 3)
    return per, held


def summarize(results: list[RolloutResult]) -> dict:
    """Success and rule rates of a batch of rollouts (rule rates among the successes)."""
    n = len(results)
    wins = [r for r in results if r.success]
    errors = np.array([r.final_error_m for r in results]) if results else np.zeros(0)
    rate = lambda hits, total: (hits / total) if total else None  # noqa: E731
    return {
        "n": n,
        "successes": len(wins),
        "success_rate": rate(len(wins), n),
        "collisions": sum(r.collision for r in results),
        "humanlike_rate": rate(sum(r.humanlike for r in wins), len(wins)),
        "every_step_rate": {k: rate(sum(r.held_every_step[k] for r in wins), len(wins)) for k in HUMAN_RULES},
        "kept_once_held_rate": {k: rate(sum(r.kept_once_held[k] for r in wins), len(wins)) for k in HUMAN_RULES},
        "at_end_rate": {k: rate(sum(r.held_at_end[k] for r in wins), len(wins)) for k in END_RULES},
        "all_kept_rate": rate(sum(r.held_at_end["all_hold"] and all(r.kept_once_held.values()) for r in wins), len(wins)),
        "final_error_m": {
            "median": float(np.median(errors)) if n else None,
            "p95": float(np.percentile(errors, 95)) if n else None,
        },
        "mean_steps": float(np.mean([r.steps for r in results])) if n else None,
        "refined_rate": rate(sum(r.refined_steps > 0 for r in results), n),
        "mean_policy_steps": float(np.mean([r.policy_steps for r in results])) if n else None,
        # plans that keep some of the policy's own waypoints (0: the rule planner's path from the start pose)
        "policy_part_rate": rate(sum(r.policy_steps > 0 for r in results), n),
    }


def target_report(result: RolloutResult) -> dict:
    """Seed Tables 3/4 for one target: joint and α′ ranges [rad] over the waypoints, plus outcome."""
    q, a = result.waypoints, result.alpha
    beta = result.beta1
    return {
        "goal_m": result.goal.tolist(),
        "octant": result.octant,
        "success": result.success,
        "final_error_m": result.final_error_m,
        "steps": result.steps,
        "policy_steps": result.policy_steps,
        "joint_range_rad": [[float(q[:, j].min()), float(q[:, j].max())] for j in range(6)],
        "joint_first_last_rad": [[float(q[0, j]), float(q[-1, j])] for j in range(6)],
        "alpha1_range_rad": [float(a[:, 0].min()), float(a[:, 0].max())],
        "alpha2_range_rad": [float(a[:, 1].min()), float(a[:, 1].max())],
        "alpha1_range_after_start_rad": [float(a[1:, 0].min()), float(a[1:, 0].max())] if result.steps else None,
        "alpha2_range_after_start_rad": [float(a[1:, 1].min()), float(a[1:, 1].max())] if result.steps else None,
        "beta1_first_last_rad": [float(beta[0]), float(beta[-1])],
        "beta1_non_increasing": bool(np.all(np.diff(beta) <= 1e-9)),
        "held_every_step": result.held_every_step,
        "held_at_end": result.held_at_end,
    }


def evaluate(policy: object, settings: EvalSettings | None = None, name: str = "policy") -> tuple[dict, dict]:
    """Run the whole evaluation; returns (JSON-able report, {target name: RolloutResult} for figures)."""
    settings = settings if settings is not None else EvalSettings()
    planner = ReachPlanner(policy, settings.rollout)
    per, held = sample_targets(settings)
    start = time.perf_counter()
    by_octant = {k: [planner.plan(g) for g in goals] for k, goals in per.items()}
    heldout = [planner.plan(g) for g in held]
    wall = time.perf_counter() - start
    steps = sum(r.steps for r in heldout) + sum(r.steps for rs in by_octant.values() for r in rs)
    targets, rejected = {}, {}
    for label, g in settings.targets.items():
        try:
            targets[label] = planner.plan(g)
        except GoalRejected as exc:
            rejected[label] = {"goal": list(g), "reason": exc.reason, "detail": exc.detail}
    all_octants = [r for rs in by_octant.values() for r in rs]
    feasible = {}
    if settings.rule_feasible:
        octant_goals = np.concatenate([per[k] for k in rules.OCTANTS])
        m_oct, m_held = rule_feasible(octant_goals, settings.rollout), rule_feasible(held, settings.rollout)
        feasible = {
            "octants_all_rule_feasible": summarize([r for r, ok in zip(all_octants, m_oct) if ok]),
            "heldout_rule_feasible": summarize([r for r, ok in zip(heldout, m_held) if ok]),
            "rule_infeasible_dropped": {"octants": int((~m_oct).sum()), "heldout": int((~m_held).sum())},
        }
    report = {
        "policy": name,
        "seed": settings.seed,
        "region": settings.rollout.env.region.to_json(),
        "per_octant": {str(k): summarize(rs) for k, rs in by_octant.items()},
        "octants_all": summarize(all_octants),
        "heldout": summarize(heldout),
        **feasible,
        "targets": {n: target_report(r) for n, r in targets.items()},
        "targets_rejected": rejected,
        "ms_per_step": 1e3 * wall / max(steps, 1),
        "ms_per_plan": 1e3 * wall / max(len(all_octants) + len(heldout), 1),
        "rollouts": len(all_octants) + len(heldout),
    }
    return report, targets


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.2f} %"


def _cm(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.2f} cm"


def _rng(r: list[float] | None) -> str:
    return "–" if r is None else f"[{r[0]:.2f}, {r[1]:.2f}]"


def markdown(reports: list[dict]) -> str:
    """Markdown tables (Table 5, rule rates, Tables 3 and 4) for one or more planners' reports."""
    out = ["### Success per octant (seed 0 Table 5: 200 reaches per octant)", "",
           "| planner | octant | reaches | successes | success rate | seed 0 |", "|---|---|---|---|---|---|"]
    for rep in reports:
        for k, s in rep["per_octant"].items():
            n, won = SEED_TABLE5[int(k)]
            out.append(f"| {rep['policy']} | {k} | {s['n']} | {s['successes']} | {_pct(s['success_rate'])} | {100 * won / n:.2f} % |")
        a, h = rep["octants_all"], rep["heldout"]
        out.append(f"| {rep['policy']} | all | {a['n']} | {a['successes']} | {_pct(a['success_rate'])} | 89.88 % |")
        out.append(f"| {rep['policy']} | held-out | {h['n']} | {h['successes']} | {_pct(h['success_rate'])} | – |")
        for label, key in (("all, rule-feasible", "octants_all_rule_feasible"), ("held-out, rule-feasible", "heldout_rule_feasible")):
            if key in rep:
                f = rep[key]
                out.append(f"| {rep['policy']} | {label} | {f['n']} | {f['successes']} | {_pct(f['success_rate'])} | – |")
    for rep in reports:
        if "rule_infeasible_dropped" in rep:
            d = rep["rule_infeasible_dropped"]
            out.append(f"\n{rep['policy']}: rule-feasible sets drop the {d['octants']} per-octant and {d['heldout']} held-out "
                       "targets for which the rule planner finds no human-like pose.")
    # the rule columns count successes; the error and refined columns every reach of the set (over the
    # successes alone the error would say little: a success ends within 1 cm by definition)
    out += ["", "### Human rules among successes: held at every step after the start / kept once held / at the end", "",
            "Error, refined and policy-part columns: over all reaches of the set, successes or not (policy part: "
            "plans that keep some of the policy's own waypoints; the others are the rule planner's from the start pose).", "",
            "| planner | set | " + " | ".join(HUMAN_RULES)
            + " | all at end | all kept once held + at end | all at every step | median error (all reaches) "
              "| p95 error (all reaches) | refined (all reaches) | policy part (all reaches) |",
            "|---|---|" + "---|" * (len(HUMAN_RULES) + 7)]
    for rep in reports:
        sets = [("octants", rep["octants_all"]), ("held-out", rep["heldout"])]
        sets += [(label, rep[key]) for label, key in (("octants, rule-feasible", "octants_all_rule_feasible"),
                                                      ("held-out, rule-feasible", "heldout_rule_feasible")) if key in rep]
        for label, s in sets:
            cells = [f"{_pct(s['every_step_rate'][k])} / {_pct(s['kept_once_held_rate'][k])} / {_pct(s['at_end_rate'][k])}"
                     for k in HUMAN_RULES]
            err = s["final_error_m"]
            out.append(f"| {rep['policy']} | {label} | " + " | ".join(cells)
                       + f" | {_pct(s['at_end_rate']['all_hold'])} | {_pct(s['all_kept_rate'])} | {_pct(s['humanlike_rate'])}"
                       + f" | {_cm(err['median'])} | {_cm(err['p95'])} | {_pct(s.get('refined_rate'))}"
                       + f" | {_pct(s.get('policy_part_rate'))} |")
    out += ["", "### Joint ranges [rad] over the waypoints (seed 0 Table 3)", "",
            "| planner | target | success | error | steps: policy + refined | joint 1 | joint 2 | joint 3 | joint 4 | joint 5 | joint 6 |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for rep in reports:
        for n, t in rep["targets"].items():
            own = t.get("policy_steps", t["steps"])
            out.append(f"| {rep['policy']} | {n} {tuple(t['goal_m'])} | {t['success']} | {100 * t['final_error_m']:.2f} cm | "
                       f"{own} + {t['steps'] - own} | " + " | ".join(_rng(r) for r in t["joint_range_rad"]) + " |")
    out += ["", "### Shoulder and elbow angles α1′, α2′ [rad] (seed 0 Table 4; ours: all waypoints / after the start)", "",
            "| planner | target | α1′ | α2′ | seed α1′ | seed α2′ | β1′ first → last | β1′ non-increasing |",
            "|---|---|---|---|---|---|---|---|"]
    for rep in reports:
        for n, t in rep["targets"].items():
            s1, s2 = SEED_TABLE4.get(n, (None, None))
            b0, b1 = t["beta1_first_last_rad"]
            out.append(f"| {rep['policy']} | {n} | {_rng(t['alpha1_range_rad'])} / {_rng(t['alpha1_range_after_start_rad'])}"
                       f" | {_rng(t['alpha2_range_rad'])} / {_rng(t['alpha2_range_after_start_rad'])}"
                       f" | {_rng(s1)} | {_rng(s2)} | {b0:.3f} → {b1:.4f} | {t['beta1_non_increasing']} |")
    regions = sorted({json.dumps(rep["region"]) for rep in reports if "region" in rep})
    for r in map(json.loads, regions):
        out += ["", f"Targets of the octant and held-out sets drawn from the working region: radius "
                f"{_rng(r['radius_m'])} m from the shoulder, elevation {_rng(r['elevation_rad'])} rad, z ≥ {r['min_height_m']} m."]
    return "\n".join(out) + "\n"


def figures(targets: dict[str, RolloutResult], out_dir: Path | str, name: str) -> list[Path]:
    """Fig. 17 (elbow/wrist front-axis coordinate per step) and Fig. 18 (β1′ vs distance) as PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n = max(len(targets), 1)
    paths = []
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.2), squeeze=False)
    for ax, (label, r) in zip(axes[0], targets.items()):
        f = rules.front_axis(r.octant)
        along = r.arm_points_m @ f  # (steps + 1, 4): X3, X4, X5, X6 on the front axis
        for j, (point, style) in enumerate(zip(("elbow X3", "wrist X4", "wrist X5", "wrist X6"), ("k-o", "C0-", "C1-", "C2-"))):
            ax.plot(np.arange(len(along)), along[:, j], style, ms=3, label=point)
        ax.set(title=f"{label} (octant {r.octant})", xlabel="step", ylabel="front-axis coordinate [m]")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{name}: elbow vs wrist along the octant's front axis (seed 0 Fig. 17)", fontsize=9)
    fig.tight_layout()
    paths.append(out_dir / f"fig17_elbow_wrist_{name}.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.2), squeeze=False)
    for ax, (label, r) in zip(axes[0], targets.items()):
        ax.plot(100 * r.distance_m, r.beta1, "C3-o", ms=3)
        ax.axhline(0.01, color="gray", ls="--", lw=0.8)
        ax.invert_xaxis()
        ax.set(title=label, xlabel="distance to goal [cm]", ylabel="β1′ [rad]")
    fig.suptitle(f"{name}: wrist angle β1′ vs distance (seed 0 Fig. 18; dashed: 0.01 rad)", fontsize=9)
    fig.tight_layout()
    paths.append(out_dir / f"fig18_beta1_distance_{name}.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def write(reports: list[dict], out_dir: Path | str) -> tuple[Path, Path]:
    """Write reach_eval.json and reach_eval.md into out_dir."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    js, md = out_dir / "reach_eval.json", out_dir / "reach_eval.md"
    js.write_text(json.dumps(reports, indent=1))
    md.write_text(markdown(reports))
    return js, md
