"""Kinect v2 noise model, deterministic given a seed: jitter, single-frame leaping errors, tracking drop-outs.

- jitter: independent Gaussian noise of std ``jitter_m`` on every coordinate of every joint [m];
- leaping errors (seed 2 §4.1: "occasional leaping errors caused by the RGB-D camera", which its
  filter rejects by requiring three consecutive threshold checks): with probability ``leap_rate``
  per frame one joint, chosen uniformly, is displaced by ``leap_distance_m`` (uniform in the range)
  in a uniformly random direction for that frame only;
- drop-outs: each tracked joint starts one with probability ``dropout_rate`` per frame, lasting a
  geometric number of frames of mean ``dropout_frames``; the SDK then reports the joint INFERRED
  (or NOT_TRACKED for a ``dropout_not_tracked`` share of drop-outs) and its position stops
  following the body: we hold the last position emitted before the drop (no jitter), the SDK's
  stale estimate, rather than zeros, so that a consumer ignoring states sees a stuck joint, not a
  jump to the sensor.

Every frame draws the same amount of randomness, so streaming frame by frame (``KinectNoise``)
and noising a whole sequence (``apply_noise``) give identical output for one seed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from shared.skeleton import N_JOINTS, SkeletonSequence, TrackingState


class NoiseSettings(BaseModel):
    """Parameters of the Kinect noise model (defaults: the 6 mm / 0.5 % of the balance issue)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)  # a misspelt option is refused, not ignored

    jitter_m: float = Field(0.006, ge=0.0, le=0.1, description="std of per-coordinate Gaussian jitter [m]")
    leap_rate: float = Field(0.005, ge=0.0, le=1.0, description="probability per frame of one leaping joint")
    leap_distance_m: tuple[float, float] = Field((0.10, 0.30), description="range of a leap's displacement [m]")
    dropout_rate: float = Field(0.001, ge=0.0, le=1.0, description="probability per joint and frame that a drop-out starts")
    dropout_frames: float = Field(10.0, ge=1.0, description="mean drop-out length [frames]")
    dropout_not_tracked: float = Field(0.3, ge=0.0, le=1.0, description="share of drop-outs reported NOT_TRACKED (else INFERRED)")

    @model_validator(mode="after")
    def _leap_range(self) -> "NoiseSettings":
        lo, hi = self.leap_distance_m
        if not 0.0 <= lo <= hi <= 5.0:
            raise ValueError(f"leap_distance_m must be (low, high) with 0 <= low <= high <= 5 m, got {self.leap_distance_m}")
        return self


class NoisyFrame(NamedTuple):
    """One noised frame: positions (25, 3) [m], tracking (25,), and the joint that leapt (-1: none)."""

    positions: np.ndarray
    tracking: np.ndarray
    leap_joint: int


class KinectNoise:
    """Streaming noise: call ``frame`` once per frame, in order; state carries drop-outs across frames."""

    def __init__(self, settings: NoiseSettings = NoiseSettings(), seed: int = 0) -> None:
        self.settings = settings
        self._rng = np.random.default_rng(seed)
        self._remaining = np.zeros(N_JOINTS, dtype=np.int64)
        self._state = np.full(N_JOINTS, TrackingState.TRACKED, dtype=np.int8)
        self._held = np.zeros((N_JOINTS, 3))
        self._last: np.ndarray | None = None

    def frame(self, positions: np.ndarray, tracking: np.ndarray) -> NoisyFrame:
        """Noise one frame of clean (25, 3) positions [m] with its (25,) tracking states."""
        s, rng = self.settings, self._rng
        jitter = rng.normal(0.0, 1.0, (N_JOINTS, 3)) * s.jitter_m
        leap_u, leap_joint = rng.random(), int(rng.integers(N_JOINTS))
        direction, leap_size = rng.normal(size=3), rng.uniform(*s.leap_distance_m)
        start_u, lengths, kind_u = rng.random(N_JOINTS), rng.geometric(1.0 / s.dropout_frames, N_JOINTS), rng.random(N_JOINTS)

        out = np.asarray(positions, dtype=np.float64) + jitter
        state = np.asarray(tracking, dtype=np.int8).copy()
        starting = (self._remaining == 0) & (start_u < s.dropout_rate) & (self._last is not None)
        if starting.any():
            self._remaining[starting] = lengths[starting]
            self._held[starting] = self._last[starting]
            self._state[starting] = np.where(kind_u[starting] < s.dropout_not_tracked, TrackingState.NOT_TRACKED, TrackingState.INFERRED)
        dropped = self._remaining > 0
        out[dropped] = self._held[dropped]
        state[dropped] = np.minimum(state[dropped], self._state[dropped])
        self._remaining[dropped] -= 1
        leapt = -1
        if leap_u < s.leap_rate and not dropped[leap_joint]:
            out[leap_joint] += leap_size * direction / max(np.linalg.norm(direction), 1e-12)
            leapt = leap_joint
        # A leap lasts one frame: what a later drop-out holds is the frame's position without it.
        self._last = out.copy()
        if leapt >= 0:
            self._last[leapt] = np.asarray(positions, dtype=np.float64)[leapt] + jitter[leapt]
        return NoisyFrame(out, state, leapt)


def apply_noise(seq: SkeletonSequence, settings: NoiseSettings = NoiseSettings(), seed: int = 0) -> SkeletonSequence:
    """The sequence with Kinect noise; extras['noise_leaps'] lists the (frame, joint) leaps injected."""
    noise = KinectNoise(settings, seed)
    frames = [noise.frame(seq.positions[k], seq.tracking[k]) for k in range(len(seq))]
    out = SkeletonSequence(
        positions=np.stack([f.positions for f in frames]),
        tracking=np.stack([f.tracking for f in frames]),
        times=seq.times,
        hand_left=seq.hand_left,
        hand_right=seq.hand_right,
        hand_left_confidence=seq.hand_left_confidence,
        hand_right_confidence=seq.hand_right_confidence,
        contacts=seq.contacts,
        body_id=seq.body_id,
        source=seq.source,
        extras=dict(seq.extras),
    )
    out.extras.update({"noise_seed": seed, "noise_leaps": [(k, f.leap_joint) for k, f in enumerate(frames) if f.leap_joint >= 0]})
    return out
