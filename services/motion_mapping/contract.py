"""motion-mapping's contract: settings and topics."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from shared.contract import Contract, Port
from shared.settings import ServiceSettings, realtime_priority


class Settings(ServiceSettings):
    """motion-mapping settings (CLI flags or MIMIC_* env)."""

    realtime_priority: int = realtime_priority(30)  # SCHED_FIFO: every skeleton frame is on the capture -> command path

    method: Literal["ga_lvvj", "euler"] = Field("ga_lvvj", description="mapping method: seed 2's GA-LVVJ or seed 1's Euler mapping")
    upper_frame_blend: float = Field(
        1.0, ge=0.0, le=1.0,
        description="GA-LVVJ: read the arms and the head in a frame this far from the person's lower torso (0: arm "
                    "directions as seen from the ground, best WBF) to the upper torso (1: seed 2, best LLF)")
    heading_window_s: float = Field(
        0.0, ge=0.0, le=5.0,
        description="locomotion: a loop start's heading is the mean hip-line angle over this many seconds before it "
                    "(0: the hip line of that frame, seed 2 eq. 24; 1 s takes the gait's hip swing out of each loop's turn)")
    use_contacts: bool = Field(True, description="drive the support mode by FSR foot contacts when the recording has them")
    contacts_max_age_s: float = Field(0.2, gt=0, description="foot contacts older than this are ignored [s]")
    mode_period_s: float = Field(1.0, gt=0, description="republish the current mode at least this often [s]")
    restart_gap_s: float = Field(1.0, gt=0, description="a capture gap this long (or a frame index going back) restarts the mapper [s]")


CONTRACT = Contract(
    name="motion-mapping",
    host="control",
    module="services.motion_mapping",
    summary="maps Kinect skeleton frames onto NAO joint targets, support mode and locomotion commands",
    settings=Settings,
    consumes=(
        Port("capture/skeleton", rate_hz=30.0, doc="skeleton frames; latest value"),
        Port("capture/contacts", rate_hz=30.0, doc="FSR foot contacts, when the recording has them"),
    ),
    produces=(
        Port("nao/targets", rate_hz=30.0, doc="one JointTargets per skeleton frame"),
        Port("nao/mode", rate_hz=1.0, latest=False, doc="on every change (with its reason) and every mode_period_s"),
        Port("nao/walk", latest=False, doc="one LocomotionCommand per locomotion loop that meets d0 or ω0"),
    ),
)
