"""One valid instance of every bus message, for round-trip and contract tests."""

from __future__ import annotations

from shared.messages import (
    MESSAGES,
    FootContacts,
    GoalStatus,
    JointCommand,
    JointTargets,
    JointTrajectory,
    JointWaypoints,
    LocomotionCommand,
    Message,
    Pose,
    ReachGoal,
    ReplayStatus,
    RobotState,
    SimilarityReport,
    SkeletonFrame,
    SupportMode,
)
from shared.keys import TOPICS
from shared.robots.jaco2 import JACO2_JOINTS
from shared.robots.nao import NAO_JOINTS


def topic_samples() -> list[tuple[str, Message]]:
    """(topic, message) for every topic of the bus."""
    pose = Pose(position=(0.0, 0.1, 0.3), quaternion=(1.0, 0.0, 0.0, 0.0))
    made = [  # (topic, message)
        SkeletonFrame.build(body_id=7, frame_index=3, positions_camera=tuple(0.01 * i for i in range(75)),
                            tracking=("tracked",) * 24 + ("inferred",), hand_left="open", hand_right="closed", hand_right_confidence="high"),
        FootContacts.build(frame_index=3, left=True, right=False),
        ReplayStatus.build(replay_id="r1", state="playing", path="/x.skeleton", frames_sent=10, frames_total=20),
        JointTargets.build(frame_index=3, names=NAO_JOINTS[:4], positions=(0.1, -0.2, 0.3, 1.5), held_chains=("left_leg: KneeLeft not tracked",)),
        JointCommand.build(robot="nao", names=NAO_JOINTS, positions=tuple(0.0 for _ in NAO_JOINTS)),
        JointCommand.build(robot="jaco2", names=JACO2_JOINTS, positions=(3.1, 3.0, 2.0, 1.0, 0.5, 0.0), velocities=(0.1,) * 6),
        SupportMode.build(frame_index=9, mode="left", previous="double", changed=True, reason="right foot 6 cm up for 3 loops"),
        LocomotionCommand.build(frame_index=9, dx_m=0.05, dy_m=-0.01, dtheta_rad=0.1),
        RobotState.build(robot="nao", sim_time_s=1.5, names=NAO_JOINTS[:2], positions=(0.1, 0.2), velocities=(0.0, 0.0), base=pose,
                         com_world=(0.0, 0.0, 0.3), support_polygon_world=(0.0, 0.0, 0.1, 0.0, 0.1, 0.1, 0.0, 0.1),
                         contact_left=True, contact_right=True, links={"torso": pose}),
        RobotState.build(robot="jaco2", sim_time_s=0.5, names=JACO2_JOINTS, positions=(3.1, 3.0, 2.0, 1.0, 0.5, 0.0), velocities=(0.0,) * 6),
        SimilarityReport.build(frame_index=3, against="state", wbf=0.97, llf=0.99, wbf_links={"torso": 0.99}, llf_links={"torso": 1.0}),
        ReachGoal.build(goal_id="g1", position_base=(0.4, 0.1, 0.3)),
        GoalStatus.build(goal_id="g1", state="succeeded", error_m=0.004, duration_s=2.1, rules={"r2": True}),
        JointWaypoints.build(goal_id="g1", names=JACO2_JOINTS, waypoints=tuple(float(i) * 0.01 for i in range(12)), goal_base=(0.4, 0.1, 0.3), predicted_error_m=0.003),
        JointTrajectory.build(goal_id="g1", names=JACO2_JOINTS, times_s=(0.0, 0.01), positions=(0.0,) * 12, velocities=(0.0,) * 12),
    ]
    pairs = []
    for topic, model in TOPICS.items():
        robot = topic.split("/")[0]
        pairs.append((topic, next(m for m in made if type(m) is model and getattr(m, "robot", robot) == robot)))
    return pairs


def samples() -> dict[str, Message]:
    """One sample per schema."""
    by_schema: dict[str, Message] = {}
    for _, m in topic_samples():
        by_schema.setdefault(m.SCHEMA, m)
    missing = set(MESSAGES) - set(by_schema)
    if missing:
        raise RuntimeError(f"samples lack {missing}")
    return by_schema
