"""evaluation's contract: settings and topics."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from shared.contract import Contract, Port
from shared.settings import ServiceSettings


class Settings(ServiceSettings):
    """evaluation settings (CLI flags or MIMIC_* env)."""

    against: Literal["auto", "state", "targets"] = Field(
        "auto", description="robot pose from the simulated state, the mapped targets, or auto (state when one is fresh)"
    )
    state_max_age_s: float = Field(0.5, gt=0, description="a robot state older than this is not used [s]")


CONTRACT = Contract(
    name="evaluation",
    host="control",
    module="services.evaluation",
    summary="WBF/LLF similarity (seed 2 §6) of the robot's pose against the person's, per frame",
    settings=Settings,
    consumes=(
        Port("capture/skeleton", rate_hz=30.0, doc="the person"),
        Port("nao/state", rate_hz=100.0, doc="the robot as simulated"),
        Port("nao/targets", rate_hz=30.0, doc="the robot as mapped (mapping-only runs)"),
        Port("nao/mode", latest=False, doc="support mode, to tag each report"),
    ),
    produces=(Port("nao/similarity", rate_hz=30.0, doc="one report per skeleton frame"),),
)
