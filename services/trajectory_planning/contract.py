"""trajectory-planning's contract: settings and topics."""

from __future__ import annotations

from pydantic import Field

from shared.contract import Contract, Port
from shared.settings import ServiceSettings, realtime_priority


class Settings(ServiceSettings):
    """trajectory-planning settings (CLI flags or MIMIC_* env)."""

    realtime_priority: int = realtime_priority(30)  # SCHED_FIFO: streams the 100 Hz setpoints

    state_max_age_s: float = Field(0.5, gt=0, description="plan only from a jaco2/state younger than this [s]")
    max_step_rad: float = Field(0.6, gt=0, description="refuse waypoints where a joint moves more than this between two [rad]")
    settle_velocity_rad_s: float = Field(0.002, gt=0, description="the arm is at rest once every joint is slower [rad/s]")
    settle_timeout_s: float = Field(2.0, gt=0, description="wait at most this long after the trajectory for rest [s]")


CONTRACT = Contract(
    name="trajectory-planning",
    host="control",
    module="services.trajectory_planning",
    summary="times the policy's Jaco2 waypoints into a jerk-limited trajectory (Ruckig) and streams 100 Hz setpoints",
    settings=Settings,
    consumes=(
        Port("jaco2/waypoints", latest=False, doc="joint waypoints Φ per goal; a new goal preempts the motion in progress"),
        Port("jaco2/state", rate_hz=100.0, doc="measured Jaco2 joints: the start of each plan and the reach measurement"),
    ),
    produces=(
        Port("jaco2/trajectory", latest=False, doc="one JointTrajectory per accepted goal, sampled every 10 ms"),
        Port("jaco2/command", rate_hz=100.0, doc="position + velocity setpoints while a trajectory runs"),
        Port("jaco2/goal_status", latest=False, doc="planned, executing, succeeded/failed (measured error) or rejected"),
    ),
    requests={
        "cancel": "stop a goal's motion (body {\"goal_id\": ...}): the arm brakes to rest and the goal ends 'failed', "
                  "reason 'cancelled'; a goal still being planned is rejected when its waypoints arrive",
    },
)
