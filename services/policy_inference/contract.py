"""policy-inference's contract: settings and topics."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field

from shared.contract import Contract, Port
from shared.settings import ServiceSettings

DEFAULT_POLICY = Path(__file__).resolve().parents[2] / "models" / "policies" / "jaco2_reach"


class Settings(ServiceSettings):
    """policy-inference settings (CLI flags or MIMIC_* env)."""

    planner: Literal["policy", "dls"] = Field(
        "policy", description="policy: the trained DDPG+HER actor; dls: the rule-blind damped-least-squares baseline "
        "in the same action space (for comparison, or before a policy is trained)")
    policy: Path = Field(DEFAULT_POLICY, description="folder of the trained actor (actor.pt + policy.json)")
    stop_on: Literal["all_hold", "reached", "never"] = Field(
        "all_hold", description="end the policy's rollout at the first waypoint where this holds: 'all_hold' reached "
        "with every human rule held there (else it runs on, and the rule refinement finishes it), 'reached' within "
        "1 cm in the policy's model, 'never' always T steps. 'all_hold' by default: with the refinement it reaches "
        "99.3 % of the held-out targets with every rule held in 99.2 % of them, against 100 % and 98.5 % for "
        "'reached' (models/policies/jaco2_reach/eval)")
    refine: bool = Field(
        True, description="finish a rollout that ends with a human rule broken with the rule planner "
        "(rollout.refine: a human-like pose within the steps left, reached along a straight joint-space line; the waypoints' "
        "policy_steps says where the policy's part ends); --no-refine: the policy's waypoints alone")


CONTRACT = Contract(
    name="policy-inference",
    host="training",
    module="services.policy_inference",
    summary="rolls the DDPG+HER reach policy out in its kinematic Jaco2 model: a reach goal in, joint waypoints Φ out",
    settings=Settings,
    consumes=(
        Port("jaco2/goal", latest=False, doc="reach goals; every goal is answered (waypoints or a rejection)"),
    ),
    produces=(
        Port("jaco2/waypoints", latest=False, doc="one JointWaypoints per accepted goal: the policy's start pose, then Φ "
             "(the policy's steps, then any rule refinement's)"),
        Port("jaco2/goal_status", latest=False, doc="'rejected' with the reason for a goal it cannot plan"),
    ),
)
