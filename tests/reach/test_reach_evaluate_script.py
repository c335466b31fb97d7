"""scripts/evaluate_reach.py refuses meaningless counts up front, never mixes two evaluations in one folder, labels honestly."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "evaluate_reach.py"
DLS = ["--baseline", "dls", "--policy", "none", "--no-rule-feasible"]


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("evaluate_reach", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("per_octant, heldout", [("-2", "5"), ("5", "-1"), ("0", "0")])
def test_negative_or_all_zero_counts_are_refused_before_anything_runs(script, tmp_path, capsys, per_octant, heldout):
    with pytest.raises(SystemExit) as exit_:
        script.main([*DLS, "--per-octant", per_octant, "--heldout", heldout, "--out", str(tmp_path / "ev")])
    assert exit_.value.code == 2
    assert "--per-octant and --heldout" in capsys.readouterr().err
    assert not (tmp_path / "ev").exists()


def test_held_out_only_evaluates_with_empty_octant_cells(script, tmp_path, capsys):
    out = tmp_path / "ev"
    assert script.main([*DLS, "--per-octant", "0", "--heldout", "2", "--out", str(out)]) == 0
    report = json.loads((out / "reach_eval.json").read_text())[0]
    assert report["octants_all"]["n"] == 0 and report["heldout"]["n"] == 2
    assert "| dls | octants | " in (out / "reach_eval.md").read_text()


def test_an_earlier_evaluations_report_and_figures_do_not_survive_a_new_one(script, tmp_path):
    out = tmp_path / "ev"
    assert script.main([*DLS, "--per-octant", "1", "--heldout", "1", "--out", str(out)]) == 0
    (out / "fig17_elbow_wrist_other.png").write_bytes(b"an earlier run's figure")
    (out / "notes.txt").write_text("the user's own file")
    with pytest.raises(SystemExit):  # refused after the old files were looked at: nothing may be half-replaced
        script.main([*DLS, "--stop-on", "sometimes", "--out", str(out)])
    assert (out / "reach_eval.md").is_file()  # a refused run touches nothing
    before = (out / "reach_eval.json").stat().st_mtime_ns
    assert script.main([*DLS, "--per-octant", "1", "--heldout", "1", "--stop-on", "reached", "--out", str(out)]) == 0
    assert not (out / "fig17_elbow_wrist_other.png").exists() and (out / "notes.txt").is_file()
    assert (out / "reach_eval.json").stat().st_mtime_ns > before
    assert {p.name for p in out.glob("fig*.png")} == {"fig17_elbow_wrist_dls.png", "fig18_beta1_distance_dls.png"}


def test_the_error_and_refined_columns_say_they_count_every_reach(script, tmp_path):
    out = tmp_path / "ev"
    assert script.main([*DLS, "--per-octant", "1", "--heldout", "1", "--out", str(out)]) == 0
    text = (out / "reach_eval.md").read_text()
    assert "median error (all reaches) | p95 error (all reaches) | refined (all reaches) |" in text


def test_policy_none_without_a_baseline_says_so(script, tmp_path, capsys):
    assert script.main(["--policy", "none", "--out", str(tmp_path / "ev")]) == 2
    assert "error: --policy none and no --baseline; nothing to evaluate" in capsys.readouterr().err


def test_the_help_states_the_defaults(script, capsys):
    with pytest.raises(SystemExit):
        script.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for default in ("default 200", "default 1000", "default runs/reach_eval", "default all_hold", "default on"):
        assert default in text, default
