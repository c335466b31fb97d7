"""Capture-side messages: one Kinect v2 skeleton frame, the FSR foot-contact pair, replay status."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from shared.messages.base import FloatArray, Message
from shared.skeleton import KINECT_JOINTS, N_JOINTS, HandConfidence, HandState, TrackingState

TrackingName = Literal["not_tracked", "inferred", "tracked"]
HandStateName = Literal["unknown", "not_tracked", "open", "closed", "lasso"]
ConfidenceName = Literal["low", "high"]
_TRACKING_VALUE = {s.name.lower(): s.value for s in TrackingState}


def tracking_name(state: int) -> TrackingName:
    return TrackingState(state).name.lower()  # type: ignore[return-value]


def hand_state_name(state: int) -> HandStateName:
    return HandState(state).name.lower()  # type: ignore[return-value]


def confidence_name(state: int) -> ConfidenceName:
    return HandConfidence(state).name.lower()  # type: ignore[return-value]


class SkeletonFrame(Message):
    """One body's 25 Kinect v2 joints at one capture instant."""

    SCHEMA = "mimic.SkeletonFrame"
    VERSION = 1

    body_id: int = Field(description="the sensor's tracking id of the body")
    frame_index: int = Field(ge=0, description="index of the frame in its recording")
    positions_camera: FloatArray = Field(
        min_length=3 * N_JOINTS, max_length=3 * N_JOINTS,
        description="25 joints x (x, y, z) in the Kinect camera frame [m] (x to the sensor's left, y up, "
        "z away from it), flattened, in Kinect v2 JointType order: " + ", ".join(KINECT_JOINTS)
    )
    tracking: tuple[TrackingName, ...] = Field(
        min_length=N_JOINTS, max_length=N_JOINTS, description="per joint tracking state, same order")
    hand_left: HandStateName = "unknown"
    hand_left_confidence: ConfidenceName = "low"
    hand_right: HandStateName = "unknown"
    hand_right_confidence: ConfidenceName = "low"

    def positions(self) -> np.ndarray:
        """(25, 3) joint positions in the camera frame [m]."""
        return np.asarray(self.positions_camera, dtype=np.float64).reshape(N_JOINTS, 3)

    def tracking_states(self) -> np.ndarray:
        """(25,) TrackingState values."""
        return np.array([_TRACKING_VALUE[s] for s in self.tracking], dtype=np.int8)


class FootContacts(Message):
    """The FSR binary pair of seed 1 Table 2: is each foot loaded."""

    SCHEMA = "mimic.FootContacts"
    VERSION = 1

    frame_index: int = Field(ge=0)
    left: bool = Field(description="left foot in contact with the ground")
    right: bool = Field(description="right foot in contact with the ground")


class ReplayStatus(Message):
    """Progress of one replay, published by capture-replay on start, every second, and at the end."""

    SCHEMA = "mimic.ReplayStatus"
    VERSION = 1

    replay_id: str
    state: Literal["started", "playing", "finished", "failed", "stopped"]
    path: str
    frames_sent: int = Field(ge=0)
    frames_total: int = Field(ge=0)
    detail: str = ""
