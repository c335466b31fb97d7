"""A damaged or mismatched policy is refused at load with a reason, and policy-inference stays up answering goals."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
import torch
import zenoh

from services.policy_inference.contract import Settings
from services.policy_inference.ddpg import DDPGAgent, DDPGConfig
from services.policy_inference.env import ReachEnv
from services.policy_inference.policy import Policy, save_policy
from services.policy_inference.service import PolicyInference
from shared import codec
from shared.bus import zenoh_config
from shared.errors import ModelError
from shared.keys import Keys
from shared.messages import GoalStatus, ReachGoal
from conftest import ROOT, Collector, ServiceProcess


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """An untrained actor of the reach env's sizes (11 obs, 3 goal, 6 actions)."""
    agent = DDPGAgent(11, 3, 6, DDPGConfig(hidden=(32, 32)), seed=1)
    return save_policy(agent, tmp_path_factory.mktemp("good"), -np.ones(6), np.ones(6), {"command": "test actor"})


def damaged(good: Path, tmp_path: Path, how: str) -> Path:
    """A copy of the good policy with one fault a user can make."""
    folder = tmp_path / how
    shutil.copytree(good, folder)
    stats = json.loads((folder / "policy.json").read_text())
    if how == "random_actor":
        (folder / "actor.pt").write_bytes(np.random.default_rng(0).bytes(1000))
    elif how == "checkpoint_as_actor":  # a checkpoint.pt pickles numpy state next to the tensors
        torch.save({"agent": {}, "rng": {"state": np.arange(3)}, "loop": {"steps": 1}}, folder / "actor.pt")
    elif how == "missing_field":
        del stats["obs_mean"]
    elif how == "not_an_object":
        stats = [1, 2, 3]
    elif how == "obs_dim_13":  # two extra observation entries; actor.pt unchanged
        stats["obs_dim"] = 13
        stats["obs_mean"] += [0.0, 0.0]
        stats["obs_std"] += [1.0, 1.0]
    elif how == "short_std":
        stats["goal_std"] = stats["goal_std"][:2]
    elif how == "layers_do_not_chain":
        state = torch.load(folder / "actor.pt", weights_only=True)
        state["2.weight"] = torch.zeros(32, 31)
        torch.save(state, folder / "actor.pt")
    if how in ("missing_field", "not_an_object", "obs_dim_13", "short_std"):
        (folder / "policy.json").write_text(json.dumps(stats))
    return folder


CASES = {  # fault -> words the reason must hold
    "random_actor": ["actor.pt", "not an actor state_dict"],
    "checkpoint_as_actor": ["actor.pt", "not an actor state_dict"],
    "missing_field": ["policy.json", "missing field", "obs_mean"],
    "not_an_object": ["policy.json", "JSON object", "list"],
    "obs_dim_13": ["actor.pt", "layer 0", "expected 19 inputs"],
    "short_std": ["policy.json", "goal_std has 2 entries, expected 3"],
    "layers_do_not_chain": ["actor.pt", "layer 1"],
}


@pytest.mark.parametrize("how", list(CASES))
def test_a_damaged_policy_is_refused_with_a_model_error_naming_the_file_and_the_fault(good, tmp_path, how):
    with pytest.raises(ModelError) as caught:
        Policy.load(damaged(good, tmp_path, how))
    for word in CASES[how]:
        assert word in str(caught.value), (word, str(caught.value))
    # torch's own text is cut to the fact: no terminal colours, no advice to load it unsafely
    assert "\x1b[" not in str(caught.value) and "weights_only" not in str(caught.value)


def test_a_missing_actor_is_called_missing(good, tmp_path):
    folder = damaged(good, tmp_path, "missing_field")
    (folder / "policy.json").write_text((good / "policy.json").read_text())
    (folder / "actor.pt").unlink()
    with pytest.raises(ModelError, match="actor.pt: missing"):
        Policy.load(folder)


def test_a_consistent_policy_of_other_sizes_than_the_env_is_refused_naming_the_size(tmp_path):
    """obs_dim 13 with its network built for 13: consistent in itself, but not the reach env's 11."""
    agent = DDPGAgent(13, 3, 6, DDPGConfig(hidden=(32, 32)), seed=1)
    folder = save_policy(agent, tmp_path / "p13", -np.ones(6), np.ones(6), {})
    assert Policy.load(folder) is not None
    with pytest.raises(ModelError, match=r"obs_dim 13 \(the env's is 11\)"):
        Policy.load(folder, env=ReachEnv())


def test_the_good_policy_still_loads_and_fits_the_env(good):
    assert Policy.load(good, env=ReachEnv()).act(ReachEnv().reset(seed=0)[0]).shape == (6,)


class _FakeNode:
    """What PolicyInference uses of a Node, recording what it would publish."""

    def __init__(self) -> None:
        self.keys, self.detail, self.sent, self.errors, self.rejects = Keys("fake"), {}, [], [], []

    def publisher(self, topic: str):
        node = self

        class _Pub:
            def send(self, **fields) -> None:
                node.sent.append((topic, fields))
        return _Pub()

    def reject(self, key: str, reason: str) -> None:
        self.rejects.append(reason)

    def error(self, what: str) -> None:
        self.errors.append(what)

    def ready(self) -> None:
        pass


def test_an_unexpected_planner_fault_answers_the_goal_rejected_with_the_reason_and_is_counted(good):
    node = _FakeNode()
    service = PolicyInference(node, Settings(policy=good))
    assert service.planner is not None

    def broken(goal, start_pose=None):
        raise ValueError("operands could not be broadcast together with shapes (17,) (19,)")
    service.planner.plan = broken
    service.on_goal(ReachGoal.build(source="test", goal_id="g1", position_base=(0.4, 0.1, 0.3)))
    [(topic, status)] = node.sent
    assert topic == "jaco2/goal_status" and status["goal_id"] == "g1" and status["state"] == "rejected"
    assert status["reason"].startswith("internal") and "broadcast" in status["reason"]
    assert node.detail["rejected_goals"] == {"internal": 1} and "broadcast" in node.errors[0]


def test_the_service_with_a_damaged_policy_is_degraded_saying_why_and_rejects_goals(router, good, tmp_path):
    """The random-bytes actor.pt: listed, degraded with the file in last_error, every goal 'no_policy', no crash loop."""
    folder = damaged(good, tmp_path, "random_actor")
    root = "pibad"
    bus = zenoh.open(zenoh_config(router))
    svc = ServiceProcess(router, "services.policy_inference", "policy-inference", "--policy", str(folder), root=root)
    statuses = Collector(bus, f"{root}/jaco2/goal_status")
    pub = bus.declare_publisher(f"{root}/jaco2/goal")
    try:
        svc.wait_alive(bus, 60.0)
        deadline = time.monotonic() + 5
        while svc.health(bus)["status"] == "ok" and time.monotonic() < deadline:
            time.sleep(0.05)
        health = svc.health(bus)
        assert health["status"] == "degraded" and str(folder / "actor.pt") in health["last_error"]
        goal_id = uuid.uuid4().hex[:8]
        pub.put(codec.encode(ReachGoal.build(source="test", goal_id=goal_id, position_base=(0.4, 0.1, 0.3))))
        deadline = time.monotonic() + 10
        while not statuses.samples and time.monotonic() < deadline:
            time.sleep(0.02)
        [status] = [m for m in (codec.decode(p, GoalStatus) for _, p, _ in statuses.samples) if m.goal_id == goal_id]
        assert status.state == "rejected" and status.reason.startswith("no_policy") and "actor.pt" in status.reason
        assert svc.proc.poll() is None
    finally:
        pub.undeclare()
        statuses.close()
        svc.stop()
        bus.close()


@pytest.mark.parametrize("how", ["checkpoint_as_actor", "not_an_object", "obs_dim_13"])
def test_evaluate_reach_refuses_a_damaged_policy_in_one_line_naming_the_file(good, tmp_path, how):
    folder = damaged(good, tmp_path, how)
    done = subprocess.run([sys.executable, "scripts/evaluate_reach.py", "--policy", str(folder), "--per-octant", "1",
                           "--heldout", "1", "--no-rule-feasible", "--out", str(tmp_path / "ev")],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(errors) == 1 and errors[0].startswith("error: ") and str(folder) in errors[0], done.stderr
    assert not (tmp_path / "ev" / "reach_eval.json").exists()
