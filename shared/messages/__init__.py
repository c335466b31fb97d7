"""Typed bus messages, grouped by domain; every model is frozen and carries a header."""

from shared.messages.base import FloatArray, Frozen, Header, Message, Vec3
from shared.messages.health import Health
from shared.messages.jaco2 import GoalStatus, JointTrajectory, JointWaypoints, ReachGoal
from shared.messages.robot import (
    JointCommand,
    JointTargets,
    LocomotionCommand,
    Pose,
    RobotState,
    SimilarityReport,
    SupportMode,
)
from shared.messages.skeleton import FootContacts, ReplayStatus, SkeletonFrame

#: Every bus message model, by schema name.
MESSAGES: dict[str, type[Message]] = {
    m.SCHEMA: m
    for m in (
        SkeletonFrame,
        FootContacts,
        ReplayStatus,
        JointTargets,
        JointCommand,
        SupportMode,
        LocomotionCommand,
        RobotState,
        SimilarityReport,
        ReachGoal,
        GoalStatus,
        JointWaypoints,
        JointTrajectory,
    )
}

__all__ = [
    "MESSAGES",
    "FloatArray",
    "FootContacts",
    "Frozen",
    "GoalStatus",
    "Header",
    "Health",
    "JointCommand",
    "JointTargets",
    "JointTrajectory",
    "JointWaypoints",
    "LocomotionCommand",
    "Message",
    "Pose",
    "ReachGoal",
    "ReplayStatus",
    "RobotState",
    "SimilarityReport",
    "SkeletonFrame",
    "SupportMode",
    "Vec3",
]
