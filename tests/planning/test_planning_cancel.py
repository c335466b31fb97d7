"""Cancelling a goal: trajectory-planning brakes the arm to rest, and `mimic reach` cancels on Ctrl-C and at its timeout.

The arm is `IdealArm` (it is where it was last commanded); policy-inference plans with the DLS
baseline, so the chain does not depend on a trained policy.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
import uuid

import numpy as np
import pytest
from conftest import ROOT, Collector, ServiceProcess, query_json
from planning_cases import SPEC_LIMITS
from planning_fixtures import arm, planning  # noqa: F401 - fixtures

from services.trajectory_planning.planner import TrajectoryPlanner
from shared import codec
from shared.cli import build_parser
from shared.cli import reach as reach_cli
from shared.messages import GoalStatus, JointCommand, JointWaypoints
from shared.robots.jaco2 import JACO2_JOINTS, Jaco2Kinematics

ROOT_KEY = "tpcancel"
START = np.array([1.2, 3.0, 1.2, 0.3, 0.2, 0.1])
KIN = Jaco2Kinematics()
DT = 0.01


def test_a_stop_brakes_a_moving_state_to_rest_within_the_limits():
    """From 0.5 rad/s and an acceleration on every joint: the first sample is the state, the last at rest, never over the limits."""
    planner = TrajectoryPlanner(SPEC_LIMITS)
    v0 = np.array([0.5, -0.4, 0.3, 0.6, -0.2, 0.1])
    a0 = np.array([0.5, 0.3, -0.2, 0.0, 0.4, -0.6])
    stop = planner.stop(START, v0, a0)
    np.testing.assert_allclose(stop.positions[0], START, atol=1e-12)
    np.testing.assert_allclose(stop.velocities[0], v0, atol=1e-9)
    np.testing.assert_allclose(stop.velocities[-1], 0.0, atol=1e-12)
    assert 0.2 < stop.duration_s < 2.0
    assert np.all(np.abs(stop.velocities) <= SPEC_LIMITS.velocity + 1e-9)
    assert np.all(np.abs(stop.accelerations) <= SPEC_LIMITS.acceleration + 1e-9)
    jerk = np.diff(stop.accelerations, axis=0) / DT
    assert np.all(np.abs(jerk) <= SPEC_LIMITS.jerk * 1.01 + 1e-6)
    # it brakes along the motion: each joint ends on the side it was moving to
    assert np.all(np.sign(stop.positions[-1] - START)[v0 != 0] == np.sign(v0[v0 != 0]))


def _statuses(collector: Collector, goal_id: str) -> list[GoalStatus]:
    return [m for m in (codec.decode(p, GoalStatus) for _, p, _ in collector.samples) if m.goal_id == goal_id]


def _until(collector: Collector, goal_id: str, states: tuple[str, ...], timeout_s: float = 20.0) -> list[GoalStatus]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        seen = _statuses(collector, goal_id)
        if any(s.state in states for s in seen):
            return seen
        time.sleep(0.02)
    raise TimeoutError(f"goal {goal_id}: no status in {states}; saw {[s.state for s in _statuses(collector, goal_id)]}")


def _cancel(bus, goal_id: str) -> dict:
    return query_json(bus, f"{ROOT_KEY}/service/trajectory-planning/cancel", {"goal_id": goal_id})


def _send(bus, goal_id: str, waypoints: np.ndarray) -> None:
    pub = bus.declare_publisher(f"{ROOT_KEY}/jaco2/waypoints")
    time.sleep(0.2)
    goal = KIN.points(waypoints[-1]).end_effector
    pub.put(codec.encode(JointWaypoints.build(
        source="test", goal_id=goal_id, names=JACO2_JOINTS, waypoints=tuple(np.ravel(waypoints).tolist()),
        goal_base=tuple(goal.tolist()), predicted_error_m=0.0, rules={})))
    pub.undeclare()


def test_cancel_brakes_the_motion_in_progress_to_rest_and_ends_the_goal_cancelled(planning, arm, bus):
    """A ~6 s move cancelled after 1 s: 'failed' (cancelled), the commands stop well before the plan's end, at rest."""
    statuses, commands = Collector(bus, f"{ROOT_KEY}/jaco2/goal_status"), Collector(bus, f"{ROOT_KEY}/jaco2/command")
    try:
        time.sleep(0.3)
        start = arm.positions.copy()
        waypoints = start + np.linspace(0.0, 1.0, 11)[1:, None] * np.array([2.4, 1.0, 1.0, 2.0, 2.0, 2.0])
        goal_id = uuid.uuid4().hex[:8]
        _send(bus, goal_id, waypoints)
        planned = _until(statuses, goal_id, ("executing",))[0]
        assert planned.duration_s > 4.0
        time.sleep(1.0)
        answer = _cancel(bus, goal_id)
        assert answer["ok"] and answer["result"]["was"] == "executing" and 0 < answer["result"]["stop_s"] < 2.0
        final = _until(statuses, goal_id, ("succeeded", "failed"))[-1]
        assert final.state == "failed" and final.reason.startswith("cancelled"), final.reason
        sent = [codec.decode(p, JointCommand) for _, p, _ in commands.samples]
        assert len(sent) < 0.6 * planned.duration_s / DT
        np.testing.assert_allclose(sent[-1].velocities, 0.0, atol=1e-12)
        assert np.abs(arm.positions - waypoints[-1]).max() > 0.3  # it stopped on the way, not at the end
        count = len(commands.samples)
        time.sleep(0.3)
        assert len(commands.samples) == count  # nothing streamed after the goal ended
    finally:
        statuses.close()
        commands.close()


def test_a_goal_cancelled_before_its_waypoints_arrive_is_rejected_and_never_moves(planning, arm, bus):
    statuses, trajectories = Collector(bus, f"{ROOT_KEY}/jaco2/goal_status"), Collector(bus, f"{ROOT_KEY}/jaco2/trajectory")
    try:
        time.sleep(0.3)
        goal_id = uuid.uuid4().hex[:8]
        before = planning.health(bus)
        assert _cancel(bus, goal_id)["result"]["was"] == "pending"
        _send(bus, goal_id, arm.positions + np.linspace(0.0, 0.5, 5)[1:, None])
        [status] = _until(statuses, goal_id, ("rejected",))
        assert status.reason.startswith("cancelled")
        assert trajectories.samples == []
        after = planning.health(bus)
        # valid waypoints refused at their sender's request are not bad input: health's rejected count stays
        assert after["rejected"] == before["rejected"]
        assert after["detail"]["rejected_waypoints"].get("cancelled", 0) == before["detail"]["rejected_waypoints"].get("cancelled", 0) + 1
    finally:
        statuses.close()
        trajectories.close()


def test_a_late_cancel_blocks_nothing_and_a_pending_one_refuses_its_waypoints_once(planning, arm, bus):
    """Cancelling a goal that has ended (the README's fixed id g1, reused) refused every later goal of
    that id until the service restarted; a cancel before the waypoints refuses those waypoints only."""
    statuses = Collector(bus, f"{ROOT_KEY}/jaco2/goal_status")
    try:
        time.sleep(0.3)
        goal_id = uuid.uuid4().hex[:8]
        _send(bus, goal_id, arm.positions + np.linspace(0.0, 0.2, 5)[1:, None])
        assert _until(statuses, goal_id, ("succeeded", "failed"))[-1].state == "succeeded"
        assert _cancel(bus, goal_id)["result"]["was"] == "ended"
        statuses.samples.clear()
        _send(bus, goal_id, arm.positions - np.linspace(0.0, 0.2, 5)[1:, None])  # the same id, a new goal
        assert _until(statuses, goal_id, ("succeeded", "failed", "rejected"))[-1].state == "succeeded"

        pending = uuid.uuid4().hex[:8]
        assert _cancel(bus, pending)["result"]["was"] == "pending"
        _send(bus, pending, arm.positions + np.linspace(0.0, 0.2, 5)[1:, None])
        assert _until(statuses, pending, ("rejected",))[-1].reason.startswith("cancelled")
        statuses.samples.clear()
        _send(bus, pending, arm.positions + np.linspace(0.0, 0.2, 5)[1:, None])  # sent again: a goal again
        assert _until(statuses, pending, ("succeeded", "failed", "rejected"))[-1].state == "succeeded"
    finally:
        statuses.close()


def test_cancel_without_a_goal_id_is_refused(planning, bus):
    answer = _cancel(bus, "")
    assert not answer["ok"] and "goal_id" in answer["error"]


@pytest.fixture(scope="module")
def inference(router, bus, planning):
    svc = ServiceProcess(router, "services.policy_inference", "policy-inference", "--planner", "dls", root=ROOT_KEY)
    try:
        svc.wait_alive(bus, 60.0)
        yield svc
    finally:
        svc.stop()


class _Reach:
    """`mimic reach` as a child process whose output is read as it comes."""

    def __init__(self, router: str, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "shared.cli", "reach", *args, "--router", router, "--root", ROOT_KEY], cwd=ROOT,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.out: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.out.append(line)

    def wait_for(self, text: str, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not any(text in line for line in self.out) and time.monotonic() < deadline:
            time.sleep(0.02)
        if not any(text in line for line in self.out):
            self.proc.kill()
            raise AssertionError("".join(self.out) + self.proc.stderr.read())

    def finish(self, timeout_s: float = 30.0) -> tuple[int, str, str]:
        code = self.proc.wait(timeout_s)
        self._reader.join(5.0)
        return code, "".join(self.out), self.proc.stderr.read()


def _signalled_mid_motion(router: str, goal_id: str, sig: int) -> _Reach:
    """`mimic reach` to a goal, sent ``sig`` 0.5 s into the motion."""
    reach = _Reach(router, "0.35", "-0.40", "0.30", "--goal-id", goal_id, "--timeout", "60")
    reach.wait_for("executing")
    time.sleep(0.5)
    reach.proc.send_signal(sig)
    return reach


def test_ctrl_c_in_mimic_reach_cancels_the_goal_stops_the_arm_and_exits_130_in_one_line(router, inference, arm, bus):
    statuses = Collector(bus, f"{ROOT_KEY}/jaco2/goal_status")
    try:
        code, out, err = _signalled_mid_motion(router, "ctrlc1", signal.SIGINT).finish()
        assert code == 130, out + err
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
        [line] = [x for x in out.splitlines() if "interrupted" in x]
        assert "goal ctrlc1 cancelled, the arm brakes to rest" in line
        final = _until(statuses, "ctrlc1", ("succeeded", "failed"))[-1]
        assert final.state == "failed" and final.reason.startswith("cancelled")
    finally:
        statuses.close()


def test_mimic_reach_cancels_its_goal_when_the_timeout_passes(router, inference, arm, bus):
    statuses = Collector(bus, f"{ROOT_KEY}/jaco2/goal_status")
    try:
        reach = _Reach(router, "0.35", "0.40", "0.30", "--goal-id", "tmo1", "--timeout", "2.5")
        code, out, err = reach.finish()
        assert code == 3, out + err
        assert "no final status within 2.5 s; goal tmo1 cancelled" in out
        final = _until(statuses, "tmo1", ("succeeded", "failed", "rejected"))[-1]
        assert final.reason.startswith("cancelled")
    finally:
        statuses.close()


def test_a_goal_whose_mimic_reach_is_killed_is_cancelled_and_one_put_without_a_client_runs_on(router, inference, arm, bus):
    """kill -9 leaves mimic reach no clean-up: its liveliness token mimic/client/reach/<id> goes with its
    session, and trajectory-planning cancels the goal (before, the arm finished a motion nobody followed)."""
    statuses = Collector(bus, f"{ROOT_KEY}/jaco2/goal_status")
    try:
        _signalled_mid_motion(router, "kill9", signal.SIGKILL).proc.wait(10)
        final = _until(statuses, "kill9", ("succeeded", "failed"))[-1]
        assert final.state == "failed" and final.reason.startswith("cancelled"), final.reason
        # a goal with no client token (put with the zenoh CLI, a script) is nobody's to cancel
        _send(bus, "nobody1", arm.positions + np.linspace(0.0, 0.2, 5)[1:, None])
        assert _until(statuses, "nobody1", ("succeeded", "failed"))[-1].state == "succeeded"
    finally:
        statuses.close()


def _reach_args(router: str, *args: str) -> argparse.Namespace:
    return build_parser("reach").parse_args(["reach", *args, "--router", router, "--root", ROOT_KEY])


def _interrupted_while_closing(monkeypatch) -> None:
    """A (second) Ctrl-C while mimic reach closes its subscriptions, after it printed the outcome."""
    close = reach_cli._Follower.close

    def close_then_interrupt(self) -> None:
        close(self)
        raise KeyboardInterrupt

    monkeypatch.setattr(reach_cli._Follower, "close", close_then_interrupt)


def test_a_ctrl_c_while_mimic_reach_closes_keeps_its_outcome(router, inference, arm, bus, monkeypatch, capsys):
    """It printed 'interrupted; no goal was sent' after a goal had been sent (and cancelled), and lost the exit code."""
    _interrupted_while_closing(monkeypatch)
    assert reach_cli.run(_reach_args(router, "0.35", "0.40", "0.30", "--goal-id", "close1", "--timeout", "1.5")) == 3
    out = capsys.readouterr().out
    assert "no final status within 1.5 s; goal close1 cancelled" in out
    assert "interrupted" not in out and "no goal was sent" not in out

    def first_ctrl_c(*_args):
        time.sleep(0.5)
        raise KeyboardInterrupt

    monkeypatch.setattr(reach_cli, "_follow", first_ctrl_c)
    assert reach_cli.run(_reach_args(router, "0.35", "0.40", "0.30", "--goal-id", "close2")) == 130
    out = capsys.readouterr().out
    [line] = [x for x in out.splitlines() if "interrupted" in x]
    assert "goal close2" in line and "cancel" in line
    assert "no goal was sent" not in out
