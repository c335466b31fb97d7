"""The working region as a training option: bounds honoured by sampling, the env, demos, training's
record and the evaluation; bad bounds refused with a clear error; the default unchanged."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from services.policy_inference.env import SHOULDER_M, ReachEnv, ReachSettings, WorkingRegion
from services.policy_inference.evaluate import SEED_TARGETS, EvalSettings, sample_targets
from services.policy_inference.train import reach_region
from shared.cli import main
from shared.errors import MimicError

WIDE = WorkingRegion(radius_m=(0.45, 0.92), elevation_rad=(-0.35, 0.85))
SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "evaluate_reach.py"
FAST = ["--eval-every", "60", "--eval-episodes", "2", "--checkpoint-every", "60", "--no-progress"]


def radius_elevation(goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = np.asarray(goals, float).reshape(-1, 3) - SHOULDER_M
    r = np.linalg.norm(d, axis=1)
    return r, np.arcsin(d[:, 2] / r)


def test_the_default_region_is_the_one_the_committed_policy_was_trained_on():
    region = WorkingRegion()
    assert region.radius_m == (0.45, 0.78) and region.elevation_rad == (-0.35, 0.35)
    assert reach_region(None, None) == (region, "")
    # G1–G4: three outside the default region, all four inside the wide one
    assert [region.contains(g) for g in SEED_TARGETS.values()] == [False, False, False, False]
    assert all(WIDE.contains(g) for g in SEED_TARGETS.values())


@pytest.mark.parametrize("octant", [1, 2, 3, 4])
def test_sampled_targets_lie_within_the_given_bounds(octant):
    rng = np.random.default_rng(octant)
    goals = np.array([WIDE.sample(rng, octant) for _ in range(400)])
    r, el = radius_elevation(goals)
    assert r.min() >= 0.45 - 1e-9 and r.max() <= 0.92 + 1e-9
    assert el.min() >= -0.35 - 1e-9 and el.max() <= 0.85 + 1e-9
    assert goals[:, 2].min() >= WIDE.min_height_m and all(WIDE.contains(g) for g in goals)
    # the wider bounds are used, not the default's: many targets beyond 0.78 m or above 0.35 rad
    assert (r > 0.78).mean() > 0.3 and (el > 0.35).mean() > 0.2
    assert not all(WorkingRegion().contains(g) for g in goals)


def test_env_resets_and_the_evaluation_draw_from_the_settings_region():
    env = ReachEnv(ReachSettings(region=WIDE))
    goals = np.array([env.reset(seed=s)[0]["desired_goal"] for s in range(60)])
    assert all(WIDE.contains(g) for g in goals)
    settings = EvalSettings(per_octant=30, heldout=60)
    from dataclasses import replace

    wide = replace(settings, rollout=replace(settings.rollout, env=replace(settings.rollout.env, region=WIDE)))
    per, held = sample_targets(wide)
    every = np.concatenate([*per.values(), held])
    assert all(WIDE.contains(g) for g in every)
    assert not all(WorkingRegion().contains(g) for g in every)
    # the default settings still draw the default region's targets
    per0, held0 = sample_targets(settings)
    assert all(WorkingRegion().contains(g) for g in np.concatenate([*per0.values(), held0]))


@pytest.mark.parametrize("radius, elevation, words", [
    ((0.9, 0.5), (-0.35, 0.35), "radius"),  # out of order
    ((0.0, 0.5), (-0.35, 0.35), "radius"),  # from the shoulder itself
    ((0.45, 2.0), (-0.35, 0.35), "radius"),  # beyond any reach
    ((0.45, float("nan")), (-0.35, 0.35), "radius"),
    ((0.45, 0.78), (0.5, 0.5), "elevation"),  # empty
    ((0.45, 0.78), (-0.35, 1.7), "elevation"),  # past the zenith
    ((0.45, 0.5), (-1.5, -1.2), "below"),  # wholly under the table clearance
])
def test_bad_bounds_are_refused_with_a_clear_error(radius, elevation, words):
    with pytest.raises(MimicError, match=words):
        WorkingRegion(radius_m=radius, elevation_rad=elevation)
    with pytest.raises(MimicError, match=words):
        reach_region(radius, elevation)


def test_the_cli_refuses_bad_bounds(tmp_path, capsys):
    out = str(tmp_path / "run")
    assert main(["train", "reach", "--steps", "60", "--out", out, "--region-radius", "0.9,0.5", *FAST]) == 2
    assert "working region radius must be MIN,MAX" in capsys.readouterr().out
    assert not (tmp_path / "run").exists()
    with pytest.raises(SystemExit):
        main(["train", "reach", "--steps", "60", "--out", out, "--region-radius", "near,far", *FAST])
    assert "expected MIN,MAX" in capsys.readouterr().err


def test_a_region_run_records_its_region_and_resume_refuses_another(tmp_path, capsys):
    """Training's env, its evaluation and its demos use the region; policy.json, metadata.json and the
    exported command carry it; a resume on other bounds is refused."""
    run, export = tmp_path / "run", tmp_path / "export"
    region_args = ["--region-radius", "0.45,0.92", "--region-elevation=-0.35,0.85"]
    args = ["train", "reach", "--steps", "60", "--seed", "3", "--out", str(run), *FAST]
    assert main([*args, *region_args, "--export", str(export)]) == 0
    recorded = json.loads((run / "policy" / "policy.json").read_text())["region"]
    assert WorkingRegion.from_json(recorded) == WIDE
    meta = json.loads((export / "metadata.json").read_text())
    assert WorkingRegion.from_json(meta["region"]) == WIDE
    assert "--region-radius=0.45,0.92 --region-elevation=-0.35,0.85" in meta["command"]
    capsys.readouterr()
    assert main([*args[:3], "120", *args[4:], "--resume"]) == 2  # default region now
    assert "working region" in capsys.readouterr().out
    assert main([*args[:3], "120", *args[4:], *region_args, "--resume"]) == 0


def test_demonstrations_take_their_targets_from_the_region():
    from services.policy_inference.train import make_reach_demos

    demos = make_reach_demos(6, seed=1, region=WIDE)
    goals = np.array([ep["goal"] for ep in demos.episodes])
    assert all(WIDE.contains(g) for g in goals)
    assert all(WIDE.contains(g) for g in demos.unsolved)


def load_script():
    spec = importlib.util.spec_from_file_location("evaluate_reach", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_evaluation_script_uses_the_policys_region_unless_told_otherwise(tmp_path):
    module = load_script()
    policy = tmp_path / "policy"
    policy.mkdir()
    (policy / "policy.json").write_text(json.dumps({"region": WIDE.to_json()}))
    assert module.eval_region(str(policy), None, None) == WIDE
    assert module.eval_region(None, None, None) == WorkingRegion()  # --region default
    assert module.eval_region(str(policy), (0.5, 0.6), None) == WorkingRegion((0.5, 0.6), (-0.35, 0.85))
    (policy / "policy.json").write_text(json.dumps({}))  # a policy from before the record
    assert module.eval_region(str(policy), None, None) == WorkingRegion()
    with pytest.raises(MimicError):
        module.eval_region(None, (0.6, 0.5), None)
    out = tmp_path / "eval"
    dls = ["--baseline", "dls", "--policy", "none", "--per-octant", "2", "--heldout", "3", "--no-rule-feasible",
           "--out", str(out)]
    assert module.main([*dls, "--region-radius", "0.8,0.9", "--region-elevation=0.5,0.8"]) == 0
    report = json.loads((out / "reach_eval.json").read_text())[0]
    assert report["region"]["radius_m"] == [0.8, 0.9] and report["region"]["elevation_rad"] == [0.5, 0.8]
    assert "radius [0.80, 0.90] m" in (out / "reach_eval.md").read_text()
    assert module.main([*dls, "--region-radius", "0.9,0.8"]) == 2
