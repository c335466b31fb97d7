"""Reaching messages: a goal for the Jaco2, its status, the policy's waypoints, the timed trajectory."""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from shared.messages.base import FloatArray, Message, Vec3
from shared.messages.robot import _check_names


class ReachGoal(Message):
    """Reach this point with the end effector."""

    SCHEMA = "mimic.ReachGoal"
    VERSION = 1

    goal_id: str = Field(min_length=1, description="the caller's id, echoed in every reply")
    position_base: Vec3 = Field(description="target in the Jaco2 base frame [m]")
    tolerance_m: float = Field(default=0.01, gt=0, le=0.2, description="success radius [m]")


class GoalStatus(Message):
    """What happened to a goal: accepted/rejected by inference, planned, executed, finished."""

    SCHEMA = "mimic.GoalStatus"
    VERSION = 1

    goal_id: str
    state: Literal["rejected", "planned", "executing", "succeeded", "failed"]
    reason: str = ""
    error_m: float | None = Field(default=None, ge=0, description="end-effector distance to the goal [m]")
    duration_s: float | None = Field(default=None, ge=0)
    rules: dict[str, bool] = Field(default_factory=dict, description="human motion rules held")


class JointWaypoints(Message):
    """The policy's joint-angle sequence Φ for one goal (training host → control host).

    Version 3 added ``policy_steps`` (optional: without it every waypoint is the policy's), version
    4 ``notes`` (optional, none by default), so version 2 and 3 messages still decode (MIN_VERSION).
    """

    SCHEMA = "mimic.JointWaypoints"
    VERSION = 4  # 2: tolerance_m; 3: policy_steps; 4: notes
    MIN_VERSION: ClassVar[int] = 2

    goal_id: str
    names: tuple[str, ...]
    waypoints: FloatArray = Field(description="N waypoints x len(names) joint angles [rad], row-major")
    goal_base: Vec3
    predicted_error_m: float = Field(ge=0, description="policy-model distance to the goal at the end [m]")
    tolerance_m: float = Field(default=0.01, gt=0, le=0.2, description="the goal's success radius [m]")
    rules: dict[str, bool] = Field(default_factory=dict, description="human motion rules held along Φ")
    policy_steps: int | None = Field(
        default=None, ge=0, description="waypoints 1..policy_steps are the policy's, the later ones the rule "
        "planner's refinement (policy-inference --refine); None: all of them the policy's")
    notes: tuple[str, ...] = Field(
        default=(), description="what the planner wants the user to know of this plan (e.g. a goal outside the "
        "region the policy was trained on)")

    @model_validator(mode="after")
    def _consistent(self) -> "JointWaypoints":
        _check_names("jaco2", self.names)
        if not self.waypoints or len(self.waypoints) % len(self.names):
            raise ValueError(f"waypoints must hold a positive multiple of {len(self.names)} values")
        if self.policy_steps is not None and self.policy_steps >= len(self.waypoints) // len(self.names):
            raise ValueError(f"policy_steps {self.policy_steps} must be below the {len(self.waypoints) // len(self.names)} waypoints "
                             "(row 0 is the start pose)")
        return self

    def matrix(self) -> np.ndarray:
        return np.asarray(self.waypoints, dtype=np.float64).reshape(-1, len(self.names))


class JointTrajectory(Message):
    """A time-parameterised joint trajectory, sampled."""

    SCHEMA = "mimic.JointTrajectory"
    VERSION = 1

    goal_id: str
    names: tuple[str, ...]
    times_s: FloatArray = Field(description="sample times from the start [s]")
    positions: FloatArray = Field(description="N x len(names) [rad], row-major")
    velocities: FloatArray = Field(description="N x len(names) [rad/s], row-major")

    @model_validator(mode="after")
    def _consistent(self) -> "JointTrajectory":
        _check_names("jaco2", self.names)
        n = len(self.times_s) * len(self.names)
        if len(self.positions) != n or len(self.velocities) != n:
            raise ValueError(f"positions and velocities need {n} values ({len(self.times_s)} samples)")
        return self
