"""One goal's motion on the control host: stream its trajectory, wait for the arm to settle, measure the reach.

The bus adapter ticks an `Execution` every 10 ms with the clock and the latest measured joint
state; the execution answers with the setpoint to send (none once the motion is over) and, once,
the outcome: the end-effector error [m] measured by forward kinematics of the measured joints
(the physics, not the plan), the duration from the first setpoint until the arm is at rest, and
whether it is within the goal's tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from services.trajectory_planning.planner import Trajectory
from services.trajectory_planning.streamer import Setpoint, setpoint_at
from shared.robots.jaco2 import Jaco2Kinematics


class MeasuredState(NamedTuple):
    """A joint state of the arm as received: when [s, monotonic clock], positions [rad], velocities [rad/s];
    accelerations [rad/s²] only where known (a setpoint in progress; Kinova does not report them)."""

    received_s: float
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray | None = None


@dataclass(frozen=True)
class SettleSettings:
    """When the motion counts as over after the last setpoint.

    Attributes:
        velocity_rad_s: at rest once every measured joint is slower than this [rad/s].
        timeout_s: stop waiting this long after the trajectory's end [s]; the error is measured then.
    """

    velocity_rad_s: float = 0.002
    timeout_s: float = 2.0

    def __post_init__(self) -> None:
        if not (self.velocity_rad_s > 0 and self.timeout_s > 0):
            raise ValueError(f"SettleSettings needs velocity_rad_s > 0 and timeout_s > 0; got {self}")


class Outcome(NamedTuple):
    """How a motion ended. error_m is None when no joint state was measured after the motion."""

    state: Literal["succeeded", "failed"]
    error_m: float | None
    duration_s: float
    reason: str


class Tick(NamedTuple):
    """What to do this period: the setpoint to send (None: send nothing), whether the motion just
    started, and the outcome once it is over."""

    setpoint: Setpoint | None
    started: bool
    outcome: Outcome | None


class Execution:
    """Follows one trajectory against the caller's clock (see module docstring)."""

    def __init__(self, goal_id: str, trajectory: Trajectory, goal_base: np.ndarray, tolerance_m: float,
                 kinematics: Jaco2Kinematics, settle: SettleSettings = SettleSettings(), first_sent: bool = False) -> None:
        """`first_sent`: the trajectory's first sample was already commanded (it continues a preempted
        motion from its last setpoint), so the first tick sends the second sample."""
        self.goal_id, self.trajectory = goal_id, trajectory
        self.first_sent = first_sent
        self.goal_base = np.asarray(goal_base, dtype=float)
        self.tolerance_m, self.kinematics, self.settle = tolerance_m, kinematics, settle
        self.start_s: float | None = None
        self.outcome: Outcome | None = None
        self.last: Setpoint | None = None

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def end_effector_error(self, positions: np.ndarray) -> float:
        """Distance [m] from the end effector at joint angles `positions` [rad] to the goal."""
        return float(np.linalg.norm(self.kinematics.points(positions).end_effector - self.goal_base))

    def tick(self, now_s: float, state: MeasuredState | None) -> Tick:
        """Advance to `now_s` [s]; `state` is the latest measured joint state (None: none yet)."""
        if self.outcome is not None:
            return Tick(None, False, None)
        started = self.start_s is None
        if started:
            self.start_s = now_s - (self.trajectory.dt_s if self.first_sent else 0.0)
        elapsed = now_s - self.start_s
        setpoint = setpoint_at(self.trajectory, elapsed)
        self.last = setpoint
        if not setpoint.finished:
            return Tick(setpoint, started, None)
        end_s = self.start_s + self.trajectory.duration_s
        fresh = state is not None and state.received_s >= end_s
        at_rest = fresh and float(np.max(np.abs(state.velocities))) < self.settle.velocity_rad_s
        if not at_rest and now_s - end_s < self.settle.timeout_s:
            return Tick(setpoint, started, None)  # hold the final setpoint while the arm settles
        self.outcome = self._measure(state if fresh else None, now_s - self.start_s, at_rest)
        return Tick(setpoint, started, self.outcome)

    def _measure(self, state: MeasuredState | None, duration_s: float, at_rest: bool) -> Outcome:
        if state is None:
            return Outcome("failed", None, duration_s,
                           f"no jaco2/state arrived after the trajectory ended; the reach was not measured "
                           f"(waited {self.settle.timeout_s} s)")
        error = self.end_effector_error(state.positions)
        rest = "at rest" if at_rest else f"still moving after {self.settle.timeout_s} s"
        if error <= self.tolerance_m:
            return Outcome("succeeded", error, duration_s, f"end effector {100 * error:.2f} cm from the goal, {rest}")
        return Outcome("failed", error, duration_s,
                       f"end effector {100 * error:.2f} cm from the goal (tolerance {100 * self.tolerance_m:.2f} cm), {rest}")
