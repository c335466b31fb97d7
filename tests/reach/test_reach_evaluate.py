"""Reach evaluation: held-out target sampling, rate bookkeeping, seed-table reports, figures, the script."""

import importlib.util
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from services.policy_inference import rules
from services.policy_inference.env import SHOULDER_M, ReachEnv
from services.policy_inference.evaluate import (
    EvalSettings,
    evaluate,
    figures,
    markdown,
    sample_targets,
    summarize,
    write,
)
from services.policy_inference.rollout import HUMAN_RULES, ReachPlanner, dls_policy

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "evaluate_reach.py"
SMALL = replace(EvalSettings(), per_octant=3, heldout=4)


@pytest.fixture(scope="module")
def dls_eval():
    return evaluate(dls_policy(ReachEnv()), SMALL, "dls")


def test_targets_are_reproducible_in_their_octants_and_change_with_the_seed():
    """Same seed → same goals; each per-octant goal lies in its octant; another seed gives other goals."""
    per, held = sample_targets(SMALL)
    per2, held2 = sample_targets(SMALL)
    other, held3 = sample_targets(replace(SMALL, seed=1))
    for k in rules.OCTANTS:
        np.testing.assert_array_equal(per[k], per2[k])
        assert per[k].shape == (3, 3) and np.all(rules.octant(per[k]) == k)
        assert not np.allclose(per[k], other[k])
    np.testing.assert_array_equal(held, held2)
    assert held.shape == (4, 3) and not np.allclose(held, held3)
    r = np.linalg.norm(np.concatenate([*per.values(), held]) - SHOULDER_M, axis=1)
    assert np.all((r >= 0.45 - 1e-9) & (r <= 0.78 + 1e-9))


def test_heldout_targets_differ_from_the_trainers_reset_goals():
    """No held-out goal coincides with a goal the env draws for reset seeds 0..199 (training's kind of draw)."""
    _, held = sample_targets(replace(SMALL, heldout=50))
    env = ReachEnv()
    train_goals = np.array([env.reset(seed=s)[0]["desired_goal"] for s in range(200)])
    gaps = np.linalg.norm(held[:, None] - train_goals[None], axis=2)
    assert gaps.min() > 1e-6


def test_counts_and_rates_add_up(dls_eval):
    """Successes per octant sum to the all-octant count; rates are successes / n; rule rates lie in [0, 1]."""
    report, _ = dls_eval
    per = report["per_octant"]
    assert sum(s["n"] for s in per.values()) == report["octants_all"]["n"] == 12
    assert sum(s["successes"] for s in per.values()) == report["octants_all"]["successes"]
    for s in [*per.values(), report["heldout"]]:
        assert s["success_rate"] == pytest.approx(s["successes"] / s["n"])
        for rate in [*s["every_step_rate"].values(), *s["at_end_rate"].values()]:
            assert rate is None or 0.0 <= rate <= 1.0
    assert report["heldout"]["n"] == 4 and report["rollouts"] == 16


def test_a_policy_that_never_moves_scores_zero(dls_eval):
    """The evaluation can fail: a still arm succeeds nowhere and rule rates among (no) successes are None."""
    report, _ = evaluate(lambda obs: np.zeros(6), SMALL, "still")
    assert report["octants_all"]["success_rate"] == 0.0 and report["heldout"]["successes"] == 0
    assert report["octants_all"]["every_step_rate"]["angles_ok"] is None
    assert dls_eval[0]["octants_all"]["success_rate"] > 0.5


def test_summary_rule_rates_count_only_successes():
    """A rule's rate is (successes with it held) / successes, ignoring failed reaches."""
    env = ReachEnv()
    planner = ReachPlanner(dls_policy(env))
    good = [planner.plan(g) for g in ((0.38, 0.45, 0.75), (-0.63, 0.55, 0.41))]
    bad = ReachPlanner(lambda obs: np.zeros(6)).plan((0.4, 0.4, 0.5))
    s = summarize([*good, bad])
    assert s["successes"] == sum(r.success for r in good) and not bad.success
    for k in HUMAN_RULES:
        assert s["every_step_rate"][k] == pytest.approx(np.mean([r.held_every_step[k] for r in good if r.success]))


def test_target_ranges_bracket_every_waypoint(dls_eval):
    """Table 3/4 ranges of G1–G4 contain the first and last joint angles and α′ stays in [0, π]."""
    report, results = dls_eval
    assert set(report["targets"]) == {"G1", "G2", "G3", "G4"} and not report["targets_rejected"]
    for name, t in report["targets"].items():
        for (lo, hi), (first, last) in zip(t["joint_range_rad"], t["joint_first_last_rad"]):
            assert lo <= first <= hi and lo <= last <= hi
        for lo, hi in (t["alpha1_range_rad"], t["alpha2_range_rad"]):
            assert 0.0 <= lo <= hi <= np.pi
        assert t["steps"] == results[name].steps


def test_markdown_lists_every_octant_target_and_rule(dls_eval):
    """The markdown report has a row per octant, held-out, G1–G4 and a column per human rule."""
    text = markdown([dls_eval[0]])
    for needle in ["| dls | 1 |", "| dls | 4 |", "| dls | all |", "| dls | held-out |", "G1", "G4", *HUMAN_RULES]:
        assert needle in text


def test_report_files_and_figures_are_written(dls_eval, tmp_path):
    """write() gives parseable JSON and markdown; figures() gives the two PNGs (Figs. 17, 18)."""
    js, md = write([dls_eval[0]], tmp_path)
    assert json.loads(js.read_text())[0]["policy"] == "dls" and md.read_text().startswith("###")
    paths = figures(dls_eval[1], tmp_path, "dls")
    assert [p.name for p in paths] == ["fig17_elbow_wrist_dls.png", "fig18_beta1_distance_dls.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_script_evaluates_the_dls_baseline_and_refuses_a_missing_policy(tmp_path, capsys):
    """evaluate_reach.main writes the report for --baseline dls (exit 0) and exits 2 on a missing policy folder."""
    spec = importlib.util.spec_from_file_location("evaluate_reach", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    main = module.main
    assert main(["--policy", str(tmp_path / "nope"), "--out", str(tmp_path)]) == 2
    out = tmp_path / "eval"
    assert main(["--baseline", "dls", "--policy", "none", "--per-octant", "1", "--heldout", "1", "--out", str(out)]) == 0
    assert (out / "reach_eval.md").is_file() and "| dls | all |" in capsys.readouterr().out


def test_script_evaluates_one_report_per_stop_rule_and_refuses_an_unknown_rule(tmp_path):
    """--stop-on all_hold,reached gives two reports; stopping at 'reached' never takes more steps."""
    spec = importlib.util.spec_from_file_location("evaluate_reach", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    args = ["--baseline", "dls", "--policy", "none", "--per-octant", "2", "--heldout", "1", "--out", str(tmp_path)]
    assert module.main([*args, "--stop-on", "all_hold,reached"]) == 0
    reports = json.loads((tmp_path / "reach_eval.json").read_text())
    assert [r["stop_on"] for r in reports] == ["all_hold", "reached"]
    assert [r["policy"] for r in reports] == ["dls/stop:all_hold", "dls/stop:reached"]
    assert reports[1]["octants_all"]["mean_steps"] <= reports[0]["octants_all"]["mean_steps"]
    assert (tmp_path / "fig18_beta1_distance_dls_stop_reached.png").is_file()
    with pytest.raises(SystemExit):
        module.main([*args, "--stop-on", "sometimes"])


def test_script_evaluates_the_policy_with_and_without_rule_refinement(tmp_path):
    """--refine on,off: one report each for the committed policy (the baseline is never refined);
    refined, at least as many successes hold every rule at the end; a bad value is refused."""
    spec = importlib.util.spec_from_file_location("evaluate_reach", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    args = ["--baseline", "dls", "--per-octant", "3", "--heldout", "4", "--no-rule-feasible", "--stop-on", "reached",
            "--out", str(tmp_path)]
    assert module.main([*args, "--refine", "on,off"]) == 0
    reports = {r["policy"]: r for r in json.loads((tmp_path / "reach_eval.json").read_text())}
    assert set(reports) == {"ddpg_her+refine", "ddpg_her", "dls"}
    assert reports["ddpg_her+refine"]["refine"] and not reports["ddpg_her"]["refine"] and not reports["dls"]["refine"]
    refined, plain = (reports[k]["octants_all"] for k in ("ddpg_her+refine", "ddpg_her"))
    held = lambda s: s["at_end_rate"]["all_hold"] * s["successes"]  # noqa: E731
    assert held(refined) >= held(plain) and refined["refined_rate"] > 0 and plain["refined_rate"] == 0
    assert (tmp_path / "fig17_elbow_wrist_ddpg_her_refine.png").is_file()
    for bad in (["--refine", "maybe"], ["--refine", "on", "--stop-on", "never"]):
        with pytest.raises(SystemExit):
            module.main([*args[:-4], "--out", str(tmp_path), *bad])
