"""balance-control's contract: settings, request verbs and topics."""

from __future__ import annotations

from pydantic import Field

from shared.contract import Contract, Port
from shared.settings import ServiceSettings, realtime_priority


class Settings(ServiceSettings):
    """balance-control settings (CLI flags or MIMIC_* env)."""

    realtime_priority: int = realtime_priority(30)  # SCHED_FIFO: the control loop

    rate_hz: float = Field(100.0, ge=10, le=1000, description="control rate [Hz]; the controller's period is 1 / rate_hz")
    bypass: bool = Field(False, description="baseline: send the mapped targets directly (the simulator only clamps them), no balance QP")
    stale_s: float = Field(0.1, gt=0, description="targets older than this (by receive time) are stale: hold the stable pose [s]")
    state_wait_s: float = Field(2.0, ge=0, description="wait this long for a first robot state before starting from the stand pose [s]")
    reset_settle_s: float = Field(0.2, ge=0, description="after a reset request, re-initialise from the first state received this much later [s]")
    qp_dump_dir: str | None = Field(
        None, description="write the first failed balance QP of each failing streak to this folder as .npz "
        "(qp.load_problem reads it back: the problem, the QP model's qpos, the error), at most 20 per run"
    )
    relax_failed_qp: bool = Field(
        True, description="when the balance QP has no solution, solve its relaxed problem (the feet's drift correction "
        "cut to what the joints can give) instead of holding the last stable pose; false: hold, as seed 2 prescribes"
    )
    event_driven: bool = Field(
        True, description="step at once when new targets arrive (outside walking), not only on the period's tick, "
        "so a command answers its targets without waiting for the next tick"
    )


CONTRACT = Contract(
    name="balance-control",
    host="control",
    module="services.balance_control",
    summary="makes mapped NAO joint targets stable (velocity QP, CoM in the support polygon, feet fixed, walking) "
    "and sends them as joint commands",
    settings=Settings,
    consumes=(
        Port("nao/targets", rate_hz=30.0, doc="joint targets Θ_T from motion-mapping; latest value; > stale_s old -> hold"),
        Port("nao/mode", latest=False, doc="requested support mode (double, left, right, walking)"),
        Port("nao/walk", latest=False, doc="locomotion commands, walked from double support; beyond the planner's limits cut "
             "into walks that add up to them; composed (SE(2)) with the one waiting while the robot walks"),
        Port("nao/state", rate_hz=100.0, doc="the robot's state: initialises the controller and gives the measured CoM margin"),
    ),
    produces=(
        Port("nao/command", rate_hz=100.0, doc="JointCommand (robot nao): the stable pose Θ_S and θ̇_S at the control rate; "
             "origin stamp = the targets it answers"),
    ),
    requests={
        "reset": "re-initialise the controller from the robot's next state (body {}): pauses commands until then, "
                 "forgets targets, mode and walk commands",
    },
)
