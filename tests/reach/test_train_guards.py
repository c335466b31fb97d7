"""`mimic train reach` guards a run: no silent overwrite, Ctrl-C saves a resumable checkpoint, bad options refused up front."""

from __future__ import annotations

import os
import re
import signal

import pytest
import torch

import services.policy_inference.train as train_module
from shared.cli import main

FAST = ["--eval-every", "60", "--eval-episodes", "2", "--checkpoint-every", "60", "--no-progress"]


def train(out, steps: int, *extra: str) -> int:
    return main(["train", "reach", "--steps", str(steps), "--seed", "3", "--out", str(out), *FAST, *extra])


def actor(folder) -> dict:
    return torch.load(folder / "policy" / "actor.pt", weights_only=True)


def test_a_folder_holding_a_run_is_refused_without_resume_and_left_as_it_was(tmp_path, capsys):
    run = tmp_path / "run"
    assert train(run, 60) == 0
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    capsys.readouterr()
    assert train(run, 40) == 2
    [line] = capsys.readouterr().out.splitlines()
    assert "already holds a run" in line and "--resume" in line and "another --out" in line
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_ctrl_c_saves_a_checkpoint_at_the_step_reached_and_resume_continues_as_the_uninterrupted_run(sig, tmp_path, capsys,
                                                                                                     monkeypatch):
    """Ctrl-C, a kill or a closed terminal (SIGHUP lost everything since the last periodic checkpoint)."""
    if sig == "SIGINT":
        assert train(tmp_path / "full", 120) == 0
    calls = [0]
    real = train_module.rollout

    def interrupting(*args, **kwargs):
        calls[0] += 1
        if calls[0] == 2:  # Ctrl-C during the second training episode
            os.kill(os.getpid(), getattr(signal, sig))
        return real(*args, **kwargs)

    monkeypatch.setattr(train_module, "rollout", interrupting)
    capsys.readouterr()
    try:
        code = train(tmp_path / "part", 120)
    except KeyboardInterrupt:
        pytest.fail("Ctrl-C escaped `mimic train reach` as a KeyboardInterrupt")
    out = capsys.readouterr().out
    assert code == 130, out
    [line] = [x for x in out.splitlines() if "interrupted" in x]
    saved = torch.load(tmp_path / "part" / "checkpoint.pt", weights_only=False)
    steps = saved["loop"]["steps"]  # two whole episodes (each ends at its first reach, ≤ 20 steps)
    assert saved["loop"]["episodes"] == 2 and 2 <= steps <= 40
    assert f"interrupted at step {steps};" in line and str(tmp_path / "part" / "checkpoint.pt") in line and "--resume" in line
    assert (tmp_path / "part" / "policy" / "actor.pt").is_file()
    assert not (tmp_path / "part" / "checkpoint.pt.part").exists()
    if sig != "SIGINT":
        return  # the resume below is the same for every signal
    monkeypatch.setattr(train_module, "rollout", real)
    assert train(tmp_path / "part", 120, "--resume") == 0
    full, resumed = actor(tmp_path / "full"), actor(tmp_path / "part")
    assert all(torch.equal(full[k], resumed[k]) for k in full)


def test_an_out_that_is_a_file_is_refused_in_one_line(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    for extra in ((), ("--resume",)):
        assert train(afile, 60, *extra) == 2
        assert "--out" in capsys.readouterr().out and afile.read_text() == "not a folder"


def test_an_export_path_that_cannot_be_written_is_refused_before_training(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    for export in (afile, afile / "sub"):
        assert train(tmp_path / "run", 60, "--export", str(export)) == 2
        assert "--export" in capsys.readouterr().out
        assert not (tmp_path / "run" / "checkpoint.pt").exists()


def test_resume_says_when_steps_are_not_above_those_done_and_names_a_changed_ddpg_option(tmp_path, capsys):
    run = tmp_path / "run"
    assert train(run, 60) == 0
    capsys.readouterr()
    assert train(run, 40, "--resume") == 0
    assert re.search(r"already had \d+ steps, at least --steps 40; nothing more was trained", capsys.readouterr().out)
    assert train(run, 120, "--resume", "--bc-weight", "2") == 2
    out = capsys.readouterr().out
    assert "ddpg.bc_weight: 1.0 there, 2.0 now" in out and "'hidden'" not in out


@pytest.mark.parametrize("option, value", [("--eval-episodes", "0"), ("--eval-every", "0"), ("--eval-every", "-1"),
                                           ("--checkpoint-every", "0"), ("--demo-batch-size", "0"),
                                           ("--bc-weight", "-1"), ("--demo-episodes", "-3")])
def test_meaningless_option_values_are_refused_in_one_line_before_anything_is_written(tmp_path, capsys, option, value):
    argv = ["train", "reach", "--steps", "60", "--out", str(tmp_path / "run"), "--no-progress", option, value]
    assert main(argv) == 2
    [line] = capsys.readouterr().out.splitlines()
    assert option in line and value in line
    assert not (tmp_path / "run").exists()


def test_ignored_options_are_warned_about():
    from shared.cli import build_parser
    from shared.cli.train import check_options

    parse = build_parser().parse_args
    error, warnings = check_options(parse(["train", "reach", "--demo-episodes", "0", "--bc-weight", "3",
                                           "--q-filter", "on", "--bc-pretrain-updates", "500"]))
    assert error is None and len(warnings) == 1
    assert all(o in warnings[0] for o in ("--bc-weight", "--q-filter", "--bc-pretrain-updates", "--demo-episodes 0"))
    error, warnings = check_options(parse(["train", "reach", "--export-best"]))
    assert error is None and warnings == ["--export-best ignored: it picks what --export DIR copies, and no --export was given"]
    assert check_options(parse(["train", "reach"])) == (None, [])


@pytest.mark.parametrize("radius, words", [("1.2,1.5", "beyond the arm's reach"), ("0.01,0.02", "inside the base column")])
def test_a_region_the_arm_cannot_serve_is_refused_with_the_reason(tmp_path, capsys, radius, words):
    assert train(tmp_path / "run", 60, "--region-radius", radius) == 2
    assert words in capsys.readouterr().out
    assert not (tmp_path / "run" / "checkpoint.pt").exists()


def test_mimic_train_offers_no_bus_options_it_would_ignore():
    from shared.cli import build_parser

    parser = build_parser()
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "reach", "--router", "tcp/127.0.0.1:7447"])
    assert parser.parse_args(["replay", "x.skeleton", "--router", "tcp/1.2.3.4:7447"]).router == "tcp/1.2.3.4:7447"
