"""policy-inference through the bus: goals in, waypoints Φ or a rejection with its reason out, garbage survived."""

from __future__ import annotations

import math
import time
import uuid

import msgpack
import numpy as np
import pytest
import torch

from services.policy_inference.ddpg import DDPGAgent, DDPGConfig
from services.policy_inference.env import SEED_START_POSE
from services.policy_inference.policy import save_policy
from services.policy_inference.rules import OCTANT_JOINT1_ROTATION, octant
from shared import codec
from shared.messages import GoalStatus, JointWaypoints, ReachGoal
from shared.robots.jaco2 import JACO2_JOINTS, Jaco2Kinematics
from conftest import Collector, ServiceProcess

ROOT_KEY = "pi"
GOALS = {"G1": (0.38, 0.45, 0.75), "G2": (-0.63, 0.55, 0.41), "G3": (-0.4, -0.5, 0.9), "G4": (0.28, -0.61, 0.88)}


@pytest.fixture(scope="module")
def policy_dir(tmp_path_factory):
    """An untrained actor saved like a trained one: the contract does not depend on its skill."""
    agent = DDPGAgent(11, 3, 6, DDPGConfig(hidden=(64, 64)), seed=3)
    return save_policy(agent, tmp_path_factory.mktemp("policy"), -np.ones(6), np.ones(6), {"command": "test actor"})


@pytest.fixture(scope="module")
def service(router, bus, policy_dir):
    svc = ServiceProcess(router, "services.policy_inference", "policy-inference", "--policy", str(policy_dir), root=ROOT_KEY)
    try:
        svc.wait_alive(bus, 60.0)  # the token is declared once the goal subscription exists
        yield svc
    finally:
        svc.stop()


@pytest.fixture(scope="module")
def goal_pub(bus):
    pub = bus.declare_publisher(f"{ROOT_KEY}/jaco2/goal")
    time.sleep(0.2)
    yield pub
    pub.undeclare()


def _listen(bus) -> tuple[Collector, Collector]:
    return Collector(bus, f"{ROOT_KEY}/jaco2/waypoints"), Collector(bus, f"{ROOT_KEY}/jaco2/goal_status")


def _decoded(collector: Collector, model, goal_id: str | None = None) -> list:
    out = [codec.decode(payload, model) for _, payload, _ in collector.samples]
    return [m for m in out if goal_id is None or m.goal_id == goal_id]


def _wait(predicate, timeout_s: float = 15.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.02)


def _send_goal(pub, position, tolerance_m: float = 0.01) -> str:
    goal_id = uuid.uuid4().hex[:8]
    pub.put(codec.encode(ReachGoal.build(source="test", goal_id=goal_id, position_base=position, tolerance_m=tolerance_m)))
    return goal_id


def test_each_seed_goal_gets_waypoints_from_the_octant_start_that_forward_kinematics_confirms(service, bus, goal_pub):
    """One JointWaypoints per goal: row 0 the octant-turned seed start, ≤ 20 steps of ≤ 0.15 rad, predicted error = FK."""
    waypoints, statuses = _listen(bus)
    try:
        time.sleep(0.2)
        ids = {name: _send_goal(goal_pub, g, tolerance_m=0.02) for name, g in GOALS.items()}
        _wait(lambda: len(waypoints.samples) >= len(GOALS))
        kinematics = Jaco2Kinematics()
        for name, goal_id in ids.items():
            [wp] = _decoded(waypoints, JointWaypoints, goal_id)
            assert wp.names == JACO2_JOINTS and wp.goal_base == GOALS[name] and wp.tolerance_m == 0.02
            phi = wp.matrix()
            start = np.array(SEED_START_POSE)
            start[0] += OCTANT_JOINT1_ROTATION[int(octant(np.array(GOALS[name])))]
            np.testing.assert_allclose(phi[0], start, atol=1e-12)
            assert 2 <= len(phi) <= 21
            assert np.abs(np.diff(phi, axis=0)).max() <= 0.15 + 1e-9
            error = np.linalg.norm(kinematics.points(phi[-1]).end_effector - np.array(GOALS[name]))
            assert wp.predicted_error_m == pytest.approx(error, abs=1e-6)
            assert wp.rules["reached"] == (error <= 0.01)
            assert {"angles_ok_at_end", "omega_ok_kept", "order_ok_every_step", "beta_ok_at_end", "all_hold"} <= set(wp.rules)
            assert wp.header.source.startswith("policy-inference/")
            # refinement (on by default) is kept only when it ends with every rule held
            assert wp.policy_steps is not None and 0 <= wp.policy_steps <= len(phi) - 1
            if wp.policy_steps < len(phi) - 1:
                assert wp.rules["all_hold"] and wp.rules["reached"]
        assert _decoded(statuses, GoalStatus) == []  # an accepted goal gets no rejection
        refined = [wp for wp in _decoded(waypoints, JointWaypoints) if wp.policy_steps < len(wp.matrix()) - 1]
        assert refined, "the untrained actor breaks the rules; the rule planner should finish some of its reaches"
    finally:
        waypoints.close()
        statuses.close()


def test_without_refinement_every_waypoint_is_the_policys(router, bus, policy_dir):
    """--no-refine: the actor's rollout as it is (policy_steps = every step), whatever the rules say."""
    svc = ServiceProcess(router, "services.policy_inference", "policy-inference", "--policy", str(policy_dir),
                         "--no-refine", root="pinr")
    waypoints = Collector(bus, "pinr/jaco2/waypoints")
    pub = bus.declare_publisher("pinr/jaco2/goal")
    try:
        svc.wait_alive(bus, 60.0)
        time.sleep(0.2)
        ids = [_send_goal(pub, g) for g in GOALS.values()]
        _wait(lambda: len(waypoints.samples) >= len(ids))
        got = _decoded(waypoints, JointWaypoints)
        assert [wp.goal_id for wp in got] == ids
        assert all(wp.policy_steps == len(wp.matrix()) - 1 for wp in got)
        assert not all(wp.rules["all_hold"] for wp in got)
    finally:
        pub.undeclare()
        waypoints.close()
        svc.stop()


def test_every_goal_of_a_burst_is_answered_in_order(service, bus, goal_pub):
    """Goals are requests, not latest-value control inputs: ten sent at once give ten waypoint sets."""
    waypoints, statuses = _listen(bus)
    try:
        time.sleep(0.2)
        ids = [_send_goal(goal_pub, (0.3 + 0.02 * i, 0.35, 0.45)) for i in range(10)]
        _wait(lambda: len(waypoints.samples) >= 10)
        assert [w.goal_id for w in _decoded(waypoints, JointWaypoints)] == ids
    finally:
        waypoints.close()
        statuses.close()


@pytest.mark.parametrize(
    ("position", "reason"),
    [((1.5, 0.0, 0.3), "beyond_reach"), ((0.4, 0.3, -0.05), "below_table"), ((0.02, 0.01, 0.15), "inside_base_column")],
)
def test_unreachable_goals_are_rejected_with_their_reason_and_counted(service, bus, goal_pub, position, reason):
    """Outside the workspace: a 'rejected' status naming the reason, a health count, no waypoints."""
    waypoints, statuses = _listen(bus)
    try:
        time.sleep(0.2)
        before = service.health(bus)
        goal_id = _send_goal(goal_pub, position)
        _wait(lambda: len(statuses.samples) >= 1)
        [status] = _decoded(statuses, GoalStatus, goal_id)
        assert status.state == "rejected" and status.reason.startswith(reason)
        health = service.health(bus)
        key = f"{ROOT_KEY}/jaco2/goal"
        assert health["rejected"][key] == before["rejected"].get(key, 0) + 1
        assert health["detail"]["rejected_goals"][reason] == before["detail"]["rejected_goals"].get(reason, 0) + 1
        assert health["status"] == "ok"
        time.sleep(0.3)
        assert waypoints.samples == []
    finally:
        waypoints.close()
        statuses.close()


def _raw_goal(**fields) -> bytes:
    header = ReachGoal.make_header(source="test").model_dump()
    return msgpack.packb({"header": header, **fields})


def test_garbage_wrong_schema_and_nan_goals_are_rejected_and_the_service_keeps_planning(service, bus, goal_pub):
    """Each bad payload is counted; those with a readable goal_id get a 'malformed' status; a good goal still plans."""
    waypoints, statuses = _listen(bus)
    try:
        time.sleep(0.2)
        key = f"{ROOT_KEY}/jaco2/goal"
        before = service.health(bus)["rejected"].get(key, 0)
        wrong_schema = codec.encode(GoalStatus.build(goal_id="schema-goal", state="succeeded"))
        goal_pub.put(b"\x00\xff not msgpack at all")
        goal_pub.put(wrong_schema)
        goal_pub.put(_raw_goal(goal_id="nan-goal", position_base=[math.nan, 0.2, 0.3]))
        goal_pub.put(_raw_goal(goal_id="short-goal", position_base=[0.3, 0.2]))
        _wait(lambda: len(statuses.samples) >= 3)
        rejected = {s.goal_id: s for s in _decoded(statuses, GoalStatus)}
        assert set(rejected) == {"schema-goal", "nan-goal", "short-goal"}
        assert all(s.state == "rejected" and s.reason.startswith("malformed") for s in rejected.values())
        assert "finite" in rejected["nan-goal"].reason and "mimic.ReachGoal" in rejected["schema-goal"].reason
        health = service.health(bus)
        assert health["rejected"][key] == before + 4
        goal_id = _send_goal(goal_pub, GOALS["G1"])
        _wait(lambda: len(waypoints.samples) >= 1)
        assert [w.goal_id for w in _decoded(waypoints, JointWaypoints)] == [goal_id]
    finally:
        waypoints.close()
        statuses.close()


def test_without_a_policy_the_service_is_degraded_and_rejects_every_goal_saying_why(router, bus, tmp_path):
    """A missing policy folder: status 'degraded' with the path in last_error, goals rejected 'no_policy'."""
    root = "pinone"
    svc = ServiceProcess(router, "services.policy_inference", "policy-inference", "--policy", str(tmp_path / "absent"), root=root)
    statuses = Collector(bus, f"{root}/jaco2/goal_status")
    pub = bus.declare_publisher(f"{root}/jaco2/goal")
    try:
        svc.wait_alive(bus, 60.0)
        _wait(lambda: svc.health(bus)["status"] != "ok", 5.0)  # ready() lists it, then the load error degrades it
        health = svc.health(bus)
        assert health["status"] == "degraded" and str(tmp_path / "absent") in health["last_error"]
        goal_id = _send_goal(pub, GOALS["G1"])
        _wait(lambda: len(statuses.samples) >= 1)
        [status] = _decoded(statuses, GoalStatus, goal_id)
        assert status.state == "rejected" and status.reason.startswith("no_policy")
    finally:
        pub.undeclare()
        statuses.close()
        svc.stop()


def test_a_rollout_that_collides_is_rejected_and_no_waypoints_are_sent(router, bus, tmp_path):
    """An actor that always turns joint 2 by +0.15 rad folds the arm into the table by step 6: 'rejected' (collision)."""
    agent = DDPGAgent(11, 3, 6, DDPGConfig(hidden=(64, 64)), seed=0)
    last = agent.actor[-2]  # the output Linear, before the Tanh
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor([0.0, 8.0, 0.0, 0.0, 0.0, 0.0]))  # tanh(8) = 1: full joint-2 step every time
    folder = save_policy(agent, tmp_path / "fold", -np.ones(6), np.ones(6), {"command": "test: joint 2 only"})
    root = "picoll"
    svc = ServiceProcess(router, "services.policy_inference", "policy-inference", "--policy", str(folder), root=root)
    statuses, waypoints = Collector(bus, f"{root}/jaco2/goal_status"), Collector(bus, f"{root}/jaco2/waypoints")
    pub = bus.declare_publisher(f"{root}/jaco2/goal")
    try:
        svc.wait_alive(bus, 60.0)
        time.sleep(0.2)
        goal_id = _send_goal(pub, (0.35, 0.40, 0.30))
        _wait(lambda: len(statuses.samples) >= 1)
        [status] = _decoded(statuses, GoalStatus, goal_id)
        assert status.state == "rejected" and status.reason.startswith("collision") and "step 6" in status.reason
        assert svc.health(bus)["detail"]["rejected_goals"] == {"collision": 1}
        time.sleep(0.3)
        assert waypoints.samples == []
    finally:
        pub.undeclare()
        statuses.close()
        waypoints.close()
        svc.stop()


def test_a_goal_outside_the_region_the_policy_learned_is_planned_with_a_note_saying_so(service, bus, goal_pub):
    """Before, such a goal ran 10 s of motion and ended 'not reached' with no hint why. This policy
    records no region, so it has the default one (radius 0.45-0.78 m, elevation +-0.35 rad)."""
    waypoints, statuses = _listen(bus)
    try:
        time.sleep(0.2)
        inside, outside = _send_goal(goal_pub, (0.35, 0.40, 0.30)), _send_goal(goal_pub, (0.6, 0.0, 0.8))
        _wait(lambda: len(waypoints.samples) >= 2)
        [near] = _decoded(waypoints, JointWaypoints, inside)
        [far] = _decoded(waypoints, JointWaypoints, outside)
        assert near.notes == ()
        [note] = far.notes
        assert "outside the region the policy was trained on" in note and "0.45–0.78 m" in note
        assert service.health(bus)["detail"]["policy_region"]["radius_m"] == [0.45, 0.78]
    finally:
        waypoints.close()
        statuses.close()
