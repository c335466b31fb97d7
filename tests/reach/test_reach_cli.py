"""`mimic reach` end to end: router + simulation-jaco2 (MuJoCo physics) + policy-inference (the committed
policy) + trajectory-planning, as `mimic up` runs them; the CLI's verdict is checked against the physics."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, ServiceProcess

from services.policy_inference.contract import DEFAULT_POLICY
from shared import codec
from shared.messages import RobotState
from shared.robots.jaco2 import JACO2_JOINTS, Jaco2Kinematics

ROOT_KEY = "reach"
TARGET = (0.35, 0.40, 0.30)  # [m] in {B}: octant I, 0.53 m from the shoulder, inside the training region
SERVICES = (
    ("services.simulation", "simulation-jaco2", ("--robot", "jaco2")),
    ("services.policy_inference", "policy-inference", ()),
    ("services.trajectory_planning", "trajectory-planning", ()),
)


@pytest.fixture(scope="module", params=["policy", "dls"], ids=["learned-policy", "dls-baseline"])
def stack(request, router, bus):
    """The reach services, planning with the committed policy (as `mimic up`) or the DLS baseline.

    The baseline run checks the chain bus → planning → physics → CLI without depending on how
    well the policy was trained; the policy run checks the committed policy on the same target.
    """
    planner = request.param
    policy = Path(os.environ.get("MIMIC_POLICY", DEFAULT_POLICY))  # what the stack's policy-inference loads
    if planner == "policy" and not (policy / "policy.json").is_file():
        pytest.fail(f"the reach policy is missing: {policy} (the committed one, or train it with `mimic train reach`)")
    started = []
    try:
        for module, name, args in SERVICES:
            if module == "services.policy_inference":
                args = ("--planner", planner)
            svc = ServiceProcess(router, module, name, *args, root=ROOT_KEY)
            started.append(svc)
            svc.wait_alive(bus, 60.0)  # listed once its subscriptions exist
        yield router
    finally:
        for svc in started:
            svc.stop()


class LastState:
    def __init__(self, bus) -> None:
        self.state: RobotState | None = None
        self._lock = threading.Lock()
        self._sub = bus.declare_subscriber(f"{ROOT_KEY}/jaco2/state", self._on)

    def _on(self, sample) -> None:
        with self._lock:
            self.state = codec.decode(sample.payload.to_bytes(), RobotState)

    def close(self) -> None:
        self._sub.undeclare()


def reach(router: str, *args: str, root: str = ROOT_KEY, timeout_s: float = 90.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shared.cli", "reach", *args, "--router", router, "--root", root],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)


def test_mimic_reach_moves_the_simulated_arm_to_the_target_and_reports_the_measured_error(stack, bus):
    """Exit 0; the printed final error is forward kinematics of the simulated joints, within 1 cm."""
    last = LastState(bus)
    try:
        result = reach(stack, *map(str, TARGET), "--timeout", "60")
        state = last.state
    finally:
        last.close()
    out = result.stdout
    assert result.returncode == 0, out + result.stderr[-3000:]
    split = r"(\d+ policy steps|(?P<n>\d+) steps \((?P<own>\d+) policy, (?P<ref>\d+) rule refinement\))"
    planned = re.search(rf"planned by policy-inference/\S+: {split}, predicted error [\d.]+ cm", out)
    assert planned, out
    if planned["n"]:  # a refined plan says how its waypoints split
        assert int(planned["own"]) + int(planned["ref"]) == int(planned["n"]) and int(planned["ref"]) > 0
    assert "timed by trajectory-planning" in out and "executing" in out
    printed = float(re.search(r"executed in physics: final end-effector error ([\d.]+) cm", out).group(1))
    assert state is not None and state.header.source.startswith("simulation-jaco2/")
    q = np.array([dict(zip(state.names, state.positions))[n] for n in JACO2_JOINTS])
    measured = np.linalg.norm(Jaco2Kinematics().points(q).end_effector - np.array(TARGET))
    assert printed == pytest.approx(100 * measured, abs=0.05)  # [cm]; the arm may still creep after the CLI measured
    assert measured <= 0.01
    assert out.rstrip().endswith("reached")


def test_mimic_reach_of_an_unreachable_target_exits_2_with_the_reason(stack):
    """Two metres away: policy-inference rejects it, the CLI prints why and exits 2, nothing moves."""
    result = reach(stack, "2.0", "0.0", "0.3", "--timeout", "20")
    assert result.returncode == 2, result.stdout + result.stderr[-2000:]
    assert "rejected by policy-inference" in result.stdout and "beyond_reach" in result.stdout


def test_mimic_reach_without_a_stack_exits_3_naming_the_missing_services(router):
    """No service under the root: exit 3, the missing services named."""
    result = reach(router, *map(str, TARGET), root="nostack", timeout_s=30.0)
    assert result.returncode == 3
    assert "policy-inference" in result.stdout and "trajectory-planning" in result.stdout
