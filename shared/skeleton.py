"""The Kinect v2 skeleton: the 25 joints by their SDK names, tracking/hand states, and a recording.

`SkeletonSequence` is the one in-memory form every reader produces and every batch consumer
(mapping, evaluation, skill learning) takes: positions in the Kinect camera frame [m]
(x to the sensor's left, y up, z away from the sensor), per-joint tracking states, hand states.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from shared.errors import RecordingError

#: Kinect v2 ``JointType`` order (the SDK's enum values 0..24); NTU RGB+D files use the same order.
KINECT_JOINTS: tuple[str, ...] = (
    "SpineBase",
    "SpineMid",
    "Neck",
    "Head",
    "ShoulderLeft",
    "ElbowLeft",
    "WristLeft",
    "HandLeft",
    "ShoulderRight",
    "ElbowRight",
    "WristRight",
    "HandRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "FootLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
    "FootRight",
    "SpineShoulder",
    "HandTipLeft",
    "ThumbLeft",
    "HandTipRight",
    "ThumbRight",
)
N_JOINTS = len(KINECT_JOINTS)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(KINECT_JOINTS)}


def joint_index(name: str) -> int:
    """Index of a Kinect v2 joint by SDK name.

    Raises:
        KeyError: with the list of valid names when ``name`` is not one.
    """
    try:
        return JOINT_INDEX[name]
    except KeyError:
        raise KeyError(f"unknown Kinect joint {name!r}; Kinect v2 joints are: {', '.join(KINECT_JOINTS)}") from None


class TrackingState(enum.IntEnum):
    """Kinect v2 ``TrackingState`` (SDK values)."""

    NOT_TRACKED = 0
    INFERRED = 1
    TRACKED = 2


class HandState(enum.IntEnum):
    """Kinect v2 ``HandState`` (SDK values)."""

    UNKNOWN = 0
    NOT_TRACKED = 1
    OPEN = 2
    CLOSED = 3
    LASSO = 4


class HandConfidence(enum.IntEnum):
    """Kinect v2 ``TrackingConfidence`` of a hand state (SDK values)."""

    LOW = 0
    HIGH = 1


BODY_SIZE_M = (0.3, 3.0)
"""A person's ankles-to-head distance lies in this range [m] (SkeletonSequence.plausibility_warnings)."""


@dataclass(frozen=True)
class SkeletonSequence:
    """One body's skeleton over time, as recorded.

    Attributes:
        positions: (T, 25, 3) joint positions in the Kinect camera frame [m], KINECT_JOINTS order.
        tracking: (T, 25) TrackingState values.
        times: (T,) capture stamps relative to the first frame [s], strictly increasing.
        hand_left, hand_right: (T,) HandState values.
        hand_left_confidence, hand_right_confidence: (T,) HandConfidence values.
        contacts: optional (T, 2) bool foot contacts (left, right), the FSR pair of seed 1 Table 2.
        body_id: the sensor's tracking id of the body.
        source: the file (or generator) the sequence came from, for error messages.
    """

    positions: np.ndarray
    tracking: np.ndarray
    times: np.ndarray
    hand_left: np.ndarray
    hand_right: np.ndarray
    hand_left_confidence: np.ndarray
    hand_right_confidence: np.ndarray
    contacts: np.ndarray | None = None
    body_id: int = 0
    source: str = "<memory>"
    extras: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        positions = np.asarray(self.positions, dtype=np.float64)
        n = positions.shape[0] if positions.ndim == 3 else -1
        if positions.ndim != 3 or positions.shape[1:] != (N_JOINTS, 3):
            raise RecordingError(self.source, "all frames", f"positions must be (T, 25, 3), got {positions.shape}")
        if n == 0:
            raise RecordingError(self.source, "all frames", "the recording holds no frame")
        bad = ~np.isfinite(positions).all(axis=(1, 2))
        if bad.any():
            raise RecordingError(self.source, f"frame {int(np.argmax(bad))}", "joint position is NaN or infinite")
        times = np.asarray(self.times, dtype=np.float64)
        if times.shape != (n,) or not np.isfinite(times).all():
            raise RecordingError(self.source, "all frames", f"times must be {n} finite stamps, got shape {times.shape}")
        if n > 1 and not (np.diff(times) > 0).all():
            i = int(np.argmax(np.diff(times) <= 0)) + 1
            raise RecordingError(self.source, f"frame {i}", "time stamps must increase strictly")
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "times", times)
        for name, shape, valid in (
            ("tracking", (n, N_JOINTS), TrackingState),
            ("hand_left", (n,), HandState),
            ("hand_right", (n,), HandState),
            ("hand_left_confidence", (n,), HandConfidence),
            ("hand_right_confidence", (n,), HandConfidence),
        ):
            arr = np.asarray(getattr(self, name), dtype=np.int8)
            if arr.shape != shape:
                raise RecordingError(self.source, "all frames", f"{name} must have shape {shape}, got {arr.shape}")
            allowed = np.array([v.value for v in valid], dtype=np.int8)
            bad = ~np.isin(arr, allowed)
            if bad.any():
                frame = int(np.argwhere(bad)[0][0])
                raise RecordingError(self.source, f"frame {frame}", f"{name} value {int(arr[bad][0])} is not a {valid.__name__}")
            object.__setattr__(self, name, arr)
        if self.contacts is not None:
            contacts = np.asarray(self.contacts, dtype=bool)
            if contacts.shape != (n, 2):
                raise RecordingError(self.source, "all frames", f"contacts must be (T, 2), got {contacts.shape}")
            object.__setattr__(self, "contacts", contacts)

    def __len__(self) -> int:
        return self.positions.shape[0]

    @property
    def duration_s(self) -> float:
        """Time from the first to the last frame [s]."""
        return float(self.times[-1] - self.times[0])

    @property
    def rate_hz(self) -> float:
        """Median frame rate [Hz] (0 for a single frame)."""
        if len(self) < 2:
            return 0.0
        return float(1.0 / np.median(np.diff(self.times)))

    def body_size_m(self) -> float:
        """Median distance from the ankles' midpoint to the head [m] (a standing person: ~1.3-1.7)."""
        ankles = 0.5 * (self.joint("AnkleLeft") + self.joint("AnkleRight"))
        return float(np.median(np.linalg.norm(self.joint("Head") - ankles, axis=1)))

    def plausibility_warnings(self) -> list[str]:
        """What makes this recording look like no person in metres (wrong units, a broken export): the
        head at the ankles (all joints at one point), a body outside BODY_SIZE_M from ankles to head, or
        a joint farther than its upper bound from SpineBase (named by the file's frame number where the
        reader kept it). Warnings, not errors: a crouching or partly tracked person can be small."""
        size = self.body_size_m()
        lo, hi = BODY_SIZE_M
        if size < 1e-6:
            return ["in most frames the head is at the ankles (all joints at one point?): the robot has nothing to follow"]
        if not lo <= size <= hi:
            return [f"the body measures {size:.4g} m from ankles to head (a person: {lo}-{hi} m): wrong units?"]
        reach = np.linalg.norm(self.positions - self.positions[:, JOINT_INDEX["SpineBase"]][:, None], axis=2)  # (T, 25)
        far = np.argwhere(reach > hi)
        if len(far):
            f, j = far[0]
            n = len(np.unique(far[:, 0]))
            numbers = self.extras.get("frame_index")
            frame = int(numbers[f]) if numbers is not None and len(numbers) == len(self) else int(f)
            return [f"frame {frame}: {KINECT_JOINTS[j]} is {reach[f, j]:.4g} m from SpineBase (a person: < {hi} m); "
                    f"{n} such frame{'s' if n != 1 else ''}"]
        return []

    def joint(self, name: str) -> np.ndarray:
        """(T, 3) trajectory of one joint by SDK name [m]."""
        return self.positions[:, joint_index(name)]

    def slice(self, start: int, stop: int | None = None) -> "SkeletonSequence":
        """Frames ``start:stop``, times kept as recorded (not re-zeroed)."""
        sl = slice(start, stop)
        return SkeletonSequence(
            positions=self.positions[sl],
            tracking=self.tracking[sl],
            times=self.times[sl],
            hand_left=self.hand_left[sl],
            hand_right=self.hand_right[sl],
            hand_left_confidence=self.hand_left_confidence[sl],
            hand_right_confidence=self.hand_right_confidence[sl],
            contacts=None if self.contacts is None else self.contacts[sl],
            body_id=self.body_id,
            source=self.source,
            extras=dict(self.extras),
        )

    @classmethod
    def from_positions(
        cls, positions: np.ndarray, rate_hz: float, *, source: str = "<memory>", contacts: np.ndarray | None = None
    ) -> "SkeletonSequence":
        """A fully tracked sequence from positions alone (hands unknown), sampled at ``rate_hz``."""
        positions = np.asarray(positions, dtype=np.float64)
        n = positions.shape[0]
        return cls(
            positions=positions,
            tracking=np.full((n, N_JOINTS), TrackingState.TRACKED, dtype=np.int8),
            times=np.arange(n, dtype=np.float64) / rate_hz,
            hand_left=np.full(n, HandState.UNKNOWN, dtype=np.int8),
            hand_right=np.full(n, HandState.UNKNOWN, dtype=np.int8),
            hand_left_confidence=np.zeros(n, dtype=np.int8),
            hand_right_confidence=np.zeros(n, dtype=np.int8),
            contacts=contacts,
            source=source,
        )
