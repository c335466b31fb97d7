"""Every key expression of the bus, built in one place from a configurable root (default ``mimic``)."""

from __future__ import annotations

from dataclasses import dataclass

from shared.messages import (
    FootContacts,
    GoalStatus,
    JointCommand,
    JointTargets,
    JointTrajectory,
    JointWaypoints,
    LocomotionCommand,
    Message,
    ReachGoal,
    ReplayStatus,
    RobotState,
    SimilarityReport,
    SkeletonFrame,
    SupportMode,
)

#: Topic (the key below the root) -> the message model published on it.
TOPICS: dict[str, type[Message]] = {
    "capture/skeleton": SkeletonFrame,
    "capture/contacts": FootContacts,
    "capture/status": ReplayStatus,
    "nao/targets": JointTargets,
    "nao/mode": SupportMode,
    "nao/walk": LocomotionCommand,
    "nao/command": JointCommand,
    "nao/state": RobotState,
    "nao/similarity": SimilarityReport,
    "jaco2/goal": ReachGoal,
    "jaco2/goal_status": GoalStatus,
    "jaco2/waypoints": JointWaypoints,
    "jaco2/trajectory": JointTrajectory,
    "jaco2/command": JointCommand,
    "jaco2/state": RobotState,
}


@dataclass(frozen=True)
class Keys:
    """Key expressions under one root, so two stacks can share a network."""

    root: str = "mimic"

    def __post_init__(self) -> None:
        if not self.root or any(c in self.root for c in "*$?#/ ") or self.root != self.root.lower():
            raise ValueError(f"bus root {self.root!r} must be one lower-case chunk without '/', '*', '$', '?', '#'")

    def topic(self, topic: str) -> str:
        """``<root>/<topic>`` for a registered topic."""
        if topic not in TOPICS:
            raise KeyError(f"unknown topic {topic!r}; topics are: {', '.join(TOPICS)}")
        return f"{self.root}/{topic}"

    def model_for(self, key: str) -> type[Message] | None:
        """The message model published on a concrete key, or None if the key is not a mimic topic."""
        prefix = self.root + "/"
        return TOPICS.get(key[len(prefix):]) if key.startswith(prefix) else None

    def service_token(self, service: str, instance: str) -> str:
        return f"{self.root}/service/{service}/{instance}"

    def client_token(self, kind: str, client: str) -> str:
        """A user command's liveliness token, e.g. ``mimic/client/replay/<id>``: a service that works
        for that command (a replay ``mimic replay`` follows) stops when the token goes away."""
        return f"{self.root}/client/{kind}/{client}"

    def service_health(self, service: str) -> str:
        return f"{self.root}/service/{service}/health"

    def service_schema(self, service: str) -> str:
        return f"{self.root}/service/{service}/schema"

    def service_request(self, service: str, verb: str) -> str:
        """A service's request queryable, e.g. ``mimic/service/simulation-nao/reset``."""
        return f"{self.root}/service/{service}/{verb}"

    @property
    def all(self) -> str:
        return f"{self.root}/**"
