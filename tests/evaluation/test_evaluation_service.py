"""evaluation contract: publishes WBF/LLF per skeleton frame against the targets (or state); rejects garbage."""

from __future__ import annotations

import time

from services.evaluation.nao_links import NaoSkeleton, to_camera
from shared import codec
from shared.messages import JointTargets, SimilarityReport, SkeletonFrame

SERVICE = ("services.evaluation", "evaluation")
POSE = {"LShoulderPitch": 0.4, "LShoulderRoll": 0.5, "LElbowRoll": -0.9, "RShoulderPitch": 1.0, "RElbowRoll": 0.8}


def _targets(pose: dict) -> bytes:
    return codec.encode(JointTargets.build(frame_index=0, names=tuple(pose), positions=tuple(pose.values())))


def _skeleton(i: int, pose: dict) -> bytes:
    points = to_camera(NaoSkeleton.default().pose(pose))
    return codec.encode(SkeletonFrame.build(body_id=1, frame_index=i, positions_camera=tuple(points.ravel().tolist()), tracking=("tracked",) * 25))


def test_similarity_is_one_for_the_robots_own_pose_and_drops_for_another(session, start_service, collect):
    svc = start_service(*SERVICE)
    reports = collect("mimic/nao/similarity")
    targets = session.declare_publisher("mimic/nao/targets")
    skeleton = session.declare_publisher("mimic/capture/skeleton")
    time.sleep(0.3)
    targets.put(_targets(POSE))
    time.sleep(0.1)
    skeleton.put(_skeleton(0, POSE))
    time.sleep(0.1)
    skeleton.put(_skeleton(1, {**POSE, "LShoulderPitch": -0.8, "RElbowRoll": 0.1}))
    got = [codec.decode(p, SimilarityReport) for _, p, _ in reports.wait_for(2)]
    assert [r.frame_index for r in got] == [0, 1]
    assert got[0].against == "targets"
    assert got[0].wbf > 0.999999 and got[0].llf > 0.999999
    assert got[1].wbf < 0.98 and got[1].llf < 0.98
    assert got[1].llf_links["upper_arm_left"] < 0.9 and got[1].llf_links["thigh_left"] > 0.999999
    skeleton.put(b"\x92\x01\x02")
    time.sleep(0.3)
    assert svc.health(session)["rejected"]["mimic/capture/skeleton"] == 1


def test_a_jaco2_state_on_the_naos_topic_is_rejected_not_judged(session, start_service, collect):
    """Before, evaluation kept it as the robot's pose and scored the next frame against it."""
    from shared.messages import RobotState
    from shared.robots.jaco2 import JACO2_JOINTS

    svc = start_service(*SERVICE, "--against", "auto")
    reports = collect("mimic/nao/similarity")
    state = session.declare_publisher("mimic/nao/state")
    targets = session.declare_publisher("mimic/nao/targets")
    skeleton = session.declare_publisher("mimic/capture/skeleton")
    time.sleep(0.3)
    targets.put(_targets(POSE))
    state.put(codec.encode(RobotState.build(robot="jaco2", sim_time_s=0.5, names=JACO2_JOINTS,
                                            positions=(3.1, 3.0, 2.0, 1.0, 0.5, 0.0), velocities=(0.0,) * 6)))
    time.sleep(0.2)
    skeleton.put(_skeleton(0, POSE))
    got = [codec.decode(p, SimilarityReport) for _, p, _ in reports.wait_for(1)]
    assert got and got[0].against == "targets" and got[0].wbf > 0.999999
    health = svc.health(session)
    assert health["rejected"]["mimic/nao/state"] == 1
    assert any("'jaco2'" in r for r in health["last_rejections"])
    assert svc.proc.poll() is None
