"""``mimic train reach`` on the real Jaco2 reach env: files, export, resume = uninterrupted, refusals."""

from __future__ import annotations

import json

import torch

from shared.cli import main

FAST = ["--eval-every", "60", "--eval-episodes", "2", "--checkpoint-every", "60", "--no-progress"]


def train(out, steps: int, *extra: str) -> int:
    return main(["train", "reach", "--steps", str(steps), "--seed", "3", "--out", str(out), *FAST, *extra])


def actor(folder) -> dict:
    return torch.load(folder / "policy" / "actor.pt", weights_only=True)


def test_resumed_cli_run_equals_the_uninterrupted_one_and_exports_a_policy(tmp_path):
    assert train(tmp_path / "full", 120, "--export", str(tmp_path / "export")) == 0
    assert train(tmp_path / "part", 60) == 0
    assert train(tmp_path / "part", 120, "--resume") == 0
    full, resumed = actor(tmp_path / "full"), actor(tmp_path / "part")
    assert full.keys() == resumed.keys() and all(torch.equal(full[k], resumed[k]) for k in full)
    rows = lambda d: json.loads((tmp_path / d / "log.json").read_text())["rows"]  # noqa: E731
    assert [r["critic_loss"] for r in rows("full")] == [r["critic_loss"] for r in rows("part")]
    steps = [r["step"] for r in rows("full")]
    assert steps == [r["step"] for r in rows("part")] and len(steps) == 2 and steps[-1] >= 120
    export = tmp_path / "export"
    assert {p.name for p in export.iterdir()} == {"actor.pt", "policy.json", "log.csv", "log.json", "metadata.json"}
    meta = json.loads((export / "metadata.json").read_text())
    assert meta["seed"] == 3 and meta["steps"] == steps[-1] and meta["config"]["seed"] == 3
    assert "--steps 120 --seed 3" in meta["command"] and meta["train_s"] > 0
    assert [c["step"] for c in meta["curve"]] == steps
    exported = torch.load(export / "actor.pt", weights_only=True)
    assert all(torch.equal(exported[k], full[k]) for k in full)


def test_resume_refuses_a_missing_checkpoint_and_changed_settings(tmp_path, capsys):
    assert train(tmp_path / "none", 60, "--resume") == 2
    assert "no checkpoint" in capsys.readouterr().out
    assert train(tmp_path / "run", 60, "--export", str(tmp_path / "best"), "--export-best") == 0
    best = torch.load(tmp_path / "best" / "actor.pt", weights_only=True)
    saved = torch.load(tmp_path / "run" / "best" / "actor.pt", weights_only=True)
    assert all(torch.equal(best[k], saved[k]) for k in saved)
    assert json.loads((tmp_path / "best" / "metadata.json").read_text())["exported"] == "best"
    other_seed = ["train", "reach", "--steps", "120", "--seed", "4", "--out", str(tmp_path / "run"), *FAST, "--resume"]
    assert main(other_seed) == 2
    out = capsys.readouterr().out
    assert "other settings" in out and "seed" in out


def test_a_short_seeded_reach_run_beats_a_random_policy_by_a_clear_margin(tmp_path):
    """2 400 steps of the default reach config bring the arm much closer than random actions do.

    Same 50 fixed evaluation episodes for both; a random policy ends a median ~52 cm from the
    goal (the arm barely leaves the start pose on average), the trained one well under 60 % of it.
    """
    import numpy as np

    from services.policy_inference.train import make_reach_env, rollout, train_reach

    result = train_reach(2_400, seed=0, out_dir=tmp_path, progress=False, eval_every=2_400, eval_episodes=50,
                         checkpoint_every=0)
    env, rng = make_reach_env(), np.random.default_rng(1)
    random_dist = [np.linalg.norm(ep["ag"][-1] - ep["goal"]) for ep in
                   (rollout(env, lambda ob: rng.uniform(-1, 1, 6), 10_000_000 + i, 20) for i in range(50))]
    baseline = float(np.median(random_dist))
    trained = result.rows[-1]["final_dist_median_m"]
    assert baseline > 0.4
    assert trained < 0.6 * baseline, (trained, baseline)
