"""trajectory-planning through the bus: waypoints + state in; trajectory, 100 Hz setpoints and goal status out.

The arm is `IdealArm` (it is where it was last commanded), so the measured reach has an exact
answer; the end-to-end test with the MuJoCo simulation is tests/reach/test_reach_cli.py.
"""

from __future__ import annotations

import subprocess
import sys
import time
import uuid

import msgpack
import numpy as np
import pytest
from conftest import ROOT, Collector, ServiceProcess
from planning_cases import SPEC_LIMITS
from planning_fixtures import arm, planning  # noqa: F401 - fixtures

from shared import codec
from shared.messages import GoalStatus, JointCommand, JointTrajectory, JointWaypoints
from shared.robots.jaco2 import JACO2_JOINTS, Jaco2Kinematics

ROOT_KEY = "tp"
START = np.array([1.2, 3.0, 1.2, 0.3, 0.2, 0.1])  # rad: well inside joints 2/3's limits
DT = 0.01
KIN = Jaco2Kinematics()


@pytest.fixture(scope="module")
def pub(bus):
    p = bus.declare_publisher(f"{ROOT_KEY}/jaco2/waypoints")
    time.sleep(0.2)
    yield p
    p.undeclare()


class Watch:
    """Collectors of everything the service publishes, decoded on demand."""

    def __init__(self, bus, root: str = ROOT_KEY) -> None:
        self.status = Collector(bus, f"{root}/jaco2/goal_status")
        self.trajectory = Collector(bus, f"{root}/jaco2/trajectory")
        self.command = Collector(bus, f"{root}/jaco2/command")
        time.sleep(0.5)  # the subscriptions reach the router before the first goal (0.2 s missed 'planned' under load)

    def statuses(self, goal_id: str) -> list[GoalStatus]:
        return [m for m in (codec.decode(p, GoalStatus) for _, p, _ in self.status.samples) if m.goal_id == goal_id]

    def trajectories(self, goal_id: str) -> list[JointTrajectory]:
        return [m for m in (codec.decode(p, JointTrajectory) for _, p, _ in self.trajectory.samples) if m.goal_id == goal_id]

    def commands(self) -> list[JointCommand]:
        return [codec.decode(p, JointCommand) for _, p, _ in self.command.samples]

    def until(self, goal_id: str, states: tuple[str, ...], timeout_s: float = 20.0) -> list[GoalStatus]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            seen = self.statuses(goal_id)
            if any(s.state in states for s in seen):
                return seen
            time.sleep(0.02)
        raise TimeoutError(f"goal {goal_id}: no status in {states} within {timeout_s} s; saw {[s.state for s in self.statuses(goal_id)]}")

    def close(self) -> None:
        for c in (self.status, self.trajectory, self.command):
            c.close()


@pytest.fixture
def watch(bus):
    w = Watch(bus)
    yield w
    w.close()


def walk(start: np.ndarray, n: int, seed: int, step_rad: float = 0.12) -> np.ndarray:
    """n waypoints [rad] from `start`, each joint moving ≤ step_rad per waypoint, inside joints 2/3's limits."""
    rng = np.random.default_rng(seed)
    steps = np.clip(rng.uniform(-1, 1, 6) + rng.normal(0, 0.5, (n, 6)), -1, 1) * step_rad
    lower = np.where(np.isinf(SPEC_LIMITS.position_lower), -50, SPEC_LIMITS.position_lower + 0.05)
    upper = np.where(np.isinf(SPEC_LIMITS.position_upper), 50, SPEC_LIMITS.position_upper - 0.05)
    return np.clip(start + np.cumsum(steps, axis=0), lower, upper)


def send(pub, waypoints: np.ndarray, goal_base=None, tolerance_m: float = 0.01, names=JACO2_JOINTS) -> tuple[str, np.ndarray]:
    """Publish waypoints for a fresh goal id; the goal defaults to the end effector at the last waypoint."""
    goal_id = uuid.uuid4().hex[:8]
    goal = KIN.points(waypoints[-1]).end_effector if goal_base is None else np.asarray(goal_base)
    message = JointWaypoints.build(source="test", goal_id=goal_id, names=names, waypoints=tuple(np.ravel(waypoints).tolist()),
                                   goal_base=tuple(goal.tolist()), predicted_error_m=0.0, tolerance_m=tolerance_m,
                                   rules={"all_hold": True})
    pub.put(codec.encode(message))
    return goal_id, goal


def matrix(values, columns: int = 6) -> np.ndarray:
    return np.asarray(values).reshape(-1, columns)


def test_the_service_module_imports_no_torch():
    """The control host has no torch: importing the service must not pull it in."""
    code = "import sys, services.trajectory_planning.service; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0


def test_waypoints_are_timed_from_the_measured_state_streamed_at_100hz_and_the_reach_measured(planning, arm, pub, watch, bus):
    """planned → executing → succeeded; the trajectory starts at the arm, passes every waypoint within the
    speed limits (timed by the spline, no fallback in health); setpoints come every 10 ms, each a trajectory
    sample, with velocity = d position / dt."""
    start = arm.positions.copy()
    waypoints = walk(start, 10, seed=1)
    goal_id, _ = send(pub, waypoints)
    seen = watch.until(goal_id, ("succeeded", "failed", "rejected"))
    assert [s.state for s in seen] == ["planned", "executing", "succeeded"], [s.reason for s in seen]
    [tr] = watch.trajectories(goal_id)
    times, q, v = np.asarray(tr.times_s), matrix(tr.positions), matrix(tr.velocities)
    np.testing.assert_allclose(times, np.arange(len(times)) * DT, atol=1e-9)
    np.testing.assert_allclose(q[0], start, atol=1e-9)
    np.testing.assert_allclose(q[-1], waypoints[-1], atol=1e-9)
    assert np.all(np.abs(v) <= SPEC_LIMITS.velocity + 1e-9)
    for w in waypoints:  # every waypoint is passed exactly, on a sample
        assert np.abs(q - w).max(axis=1).min() < 1e-6
    planned, _, done = seen
    assert planned.duration_s == pytest.approx(times[-1])
    # the arm counts as at rest below 0.002 rad/s per joint, so a few µm may remain (5.6 µm seen on a
    # loaded machine); 0.1 mm is still 100x inside the goal's 1 cm tolerance
    assert done.error_m < 1e-4 and done.rules == {"all_hold": True}
    assert times[-1] <= done.duration_s <= times[-1] + 0.5
    assert planning.health(bus)["detail"]["planner_fallbacks"] == 0

    commands = watch.commands()
    assert len(commands) >= 0.9 * len(times)
    stamps = np.array([c.header.stamp_s for c in commands])
    assert 0.009 <= np.median(np.diff(stamps)) <= 0.011
    index = []
    for c in commands:
        assert c.names == JACO2_JOINTS and c.robot == "jaco2"
        k = int(np.abs(q - np.asarray(c.positions)).max(axis=1).argmin())
        np.testing.assert_allclose(c.positions, q[k], atol=1e-12)
        np.testing.assert_allclose(c.velocities, v[k] if k < len(times) - 1 else 0.0, atol=1e-12)
        index.append(k)
    steps = np.diff(index)
    assert np.all(steps >= 0) and np.mean(steps == 1) >= 0.9
    assert index[-1] == len(times) - 1
    pos = np.array([c.positions for c in commands])
    vel = np.array([c.velocities for c in commands])
    consecutive = np.flatnonzero(steps == 1)
    fd = (pos[consecutive + 1] - pos[consecutive]) / DT
    np.testing.assert_allclose(fd, (vel[consecutive] + vel[consecutive + 1]) / 2, atol=1e-3)


def test_a_reach_that_ends_away_from_the_goal_fails_with_the_measured_error(planning, arm, pub, watch):
    """Goal 5 cm from where the waypoints end: 'failed', error 5 cm (forward kinematics of the measured joints)."""
    waypoints = walk(arm.positions.copy(), 4, seed=2)
    end = KIN.points(waypoints[-1]).end_effector
    goal_id, _ = send(pub, waypoints, goal_base=end + np.array([0.0, 0.03, 0.04]), tolerance_m=0.02)
    seen = watch.until(goal_id, ("succeeded", "failed", "rejected"))
    assert seen[-1].state == "failed"
    assert seen[-1].error_m == pytest.approx(0.05, abs=1e-6)
    assert "tolerance 2.00 cm" in seen[-1].reason


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (lambda w: w.__setitem__((3, 1), 0.5), "position_limit: waypoint 3: joint_2"),  # below joint 2's 47°
        (lambda w: w.__setitem__((5, 2), 6.1), "position_limit: waypoint 5: joint_3"),  # above joint 3's 341°
        (lambda w: w.__setitem__((4, 0), w[3, 0] + 1.0), "jump: waypoint 4: joint_1"),
    ],
    ids=["joint2-low", "joint3-high", "jump"],
)
def test_waypoints_beyond_the_limits_are_refused_counted_and_never_streamed(planning, arm, pub, watch, bus, edit, reason):
    """A limit violation: 'rejected' naming waypoint and joint, a health count by reason, no trajectory, no setpoint."""
    before = planning.health(bus)
    waypoints = walk(arm.positions.copy(), 8, seed=3)
    edit(waypoints)
    goal_id, _ = send(pub, waypoints)
    [status] = watch.until(goal_id, ("rejected",), timeout_s=10.0)
    assert status.reason.startswith(reason), status.reason
    health = planning.health(bus)
    key = f"{ROOT_KEY}/jaco2/waypoints"
    code = reason.split(":")[0]
    assert health["rejected"][key] == before["rejected"].get(key, 0) + 1
    assert health["detail"]["rejected_waypoints"][code] == before["detail"]["rejected_waypoints"].get(code, 0) + 1
    time.sleep(0.3)
    assert watch.trajectories(goal_id) == [] and watch.commands() == []


def test_waypoints_that_do_not_name_the_six_arm_joints_are_refused(planning, arm, pub, watch):
    """Five joints only: rejected as 'shape', listing the joints expected."""
    waypoints = walk(arm.positions.copy(), 3, seed=4)[:, :5]
    goal_id, _ = send(pub, waypoints, goal_base=(0.3, 0.3, 0.3), names=JACO2_JOINTS[:5])
    [status] = watch.until(goal_id, ("rejected",), timeout_s=10.0)
    assert status.reason.startswith("shape") and "joint_6" in status.reason


def _raw(goal_id: str, waypoints: list) -> bytes:
    header = JointWaypoints.make_header(source="test").model_dump()
    return msgpack.packb({"header": header, "goal_id": goal_id, "names": list(JACO2_JOINTS), "waypoints": waypoints,
                          "goal_base": [0.3, 0.3, 0.3], "predicted_error_m": 0.0})


def test_garbage_wrong_schema_and_nan_waypoints_are_rejected_and_the_service_keeps_planning(planning, arm, pub, watch, bus):
    """Undecodable payloads are counted; readable goal ids get 'rejected' (malformed); a good plan follows."""
    key = f"{ROOT_KEY}/jaco2/waypoints"
    before = planning.health(bus)["rejected"].get(key, 0)
    pub.put(b"\xc1\xc1 garbage")
    pub.put(codec.encode(GoalStatus.build(goal_id="schema-wp", state="planned")))
    pub.put(_raw("nan-wp", [float("nan")] * 6))
    pub.put(_raw("ragged-wp", [1.0] * 7))
    for goal_id in ("schema-wp", "nan-wp", "ragged-wp"):
        [status] = watch.until(goal_id, ("rejected",), timeout_s=10.0)
        assert status.reason.startswith("malformed: ") and ("finite" in status.reason) == (goal_id == "nan-wp"), status.reason
    assert planning.health(bus)["rejected"][key] == before + 4
    goal_id, _ = send(pub, walk(arm.positions.copy(), 2, seed=5))
    assert watch.until(goal_id, ("succeeded", "failed"))[-1].state == "succeeded"


def test_a_new_goal_preempts_the_motion_and_continues_from_its_setpoint(planning, arm, pub, watch):
    """Goal B during goal A: A 'failed' (preempted), B's trajectory starts at A's setpoint in progress, moving
    and accelerating, with A's acceleration there (the finite-difference jerk across the switch stays
    within the limit), and the setpoint stream goes on from it without a repeated or skipped sample."""
    waypoints = walk(arm.positions.copy(), 12, seed=6)
    a, _ = send(pub, waypoints)
    watch.until(a, ("executing",))
    time.sleep(0.5)
    b, _ = send(pub, walk(waypoints[3], 3, seed=7))
    seen_a = watch.until(a, ("failed", "succeeded"))
    assert seen_a[-1].state == "failed" and f"preempted by goal {b}" in seen_a[-1].reason
    seen_b = watch.until(b, ("succeeded", "failed"))
    assert [s.state for s in seen_b] == ["planned", "executing", "succeeded"]
    assert "in progress" in seen_b[0].reason
    [tr_a], [tr_b] = watch.trajectories(a), watch.trajectories(b)
    qa, va = matrix(tr_a.positions), matrix(tr_a.velocities)
    qb0, vb0 = matrix(tr_b.positions)[0], matrix(tr_b.velocities)[0]
    k = int(np.abs(qa - qb0).max(axis=1).argmin())
    np.testing.assert_allclose(qb0, qa[k], atol=1e-9)
    np.testing.assert_allclose(vb0, va[k], atol=1e-9)
    assert 0 < k < len(qa) - 1 and np.abs(vb0).max() > 0.01
    vb1 = matrix(tr_b.velocities)[1]
    assert np.abs(va[k + 1] - va[k]).max() / DT > 0.1  # A is accelerating there: the check below can fail
    jerk = (vb1 - 2 * vb0 + va[k - 1]) / DT**2
    assert np.all(np.abs(jerk) <= SPEC_LIMITS.jerk * (1 + 1e-6) + 1e-3), jerk
    # On the wire: A's last setpoint is B's first sample, and the next setpoint is B's second (no repeat, no jump).
    sent = np.array([c.positions for c in watch.commands()])
    qb1 = matrix(tr_b.positions)[1]
    i = int(np.abs(sent - qb1).max(axis=1).argmin())
    np.testing.assert_allclose(sent[i], qb1, atol=1e-12)
    np.testing.assert_allclose(sent[i - 1], qb0, atol=1e-12)


def test_without_a_joint_state_waypoints_are_refused(router, bus):
    """No jaco2/state on the bus: 'rejected' with reason 'state', nothing streamed."""
    root = "tpnostate"
    svc = ServiceProcess(router, "services.trajectory_planning", "trajectory-planning", root=root)
    w = Watch(bus, root)
    p = bus.declare_publisher(f"{root}/jaco2/waypoints")
    try:
        svc.wait_alive(bus, 60.0)
        goal_id, _ = send(p, walk(START, 3, seed=8))
        [status] = w.until(goal_id, ("rejected",), timeout_s=10.0)
        assert status.reason.startswith("state") and "no jaco2/state" in status.reason
        assert w.commands() == []
    finally:
        p.undeclare()
        w.close()
        svc.stop()
