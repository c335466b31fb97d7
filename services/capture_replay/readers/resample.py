"""Resample a SkeletonSequence onto a uniform time grid (for writers and replays at a fixed rate)."""

from __future__ import annotations

import numpy as np

from shared.errors import RecordingError
from shared.skeleton import SkeletonSequence


def resample(seq: SkeletonSequence, rate_hz: float) -> SkeletonSequence:
    """The sequence at times t0 + k / rate_hz over its duration.

    Positions are interpolated linearly in time (across gaps too); tracking states, hand states and
    contacts are held from the latest original frame at or before each new time.

    Raises:
        RecordingError: when rate_hz is not a positive number.
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise RecordingError(seq.source, "all frames", f"resampling rate must be a positive number of Hz, got {rate_hz}")
    t0 = seq.times[0]
    times = t0 + np.arange(int(np.floor(seq.duration_s * rate_hz + 1e-6)) + 1) / rate_hz
    flat = seq.positions.reshape(len(seq), -1)
    positions = np.stack([np.interp(times, seq.times, flat[:, c]) for c in range(flat.shape[1])], axis=1)
    held = np.clip(np.searchsorted(seq.times, times + 1e-9, side="right") - 1, 0, len(seq) - 1)
    out = SkeletonSequence(
        positions=positions.reshape(len(times), *seq.positions.shape[1:]),
        tracking=seq.tracking[held],
        times=times - t0,
        hand_left=seq.hand_left[held],
        hand_right=seq.hand_right[held],
        hand_left_confidence=seq.hand_left_confidence[held],
        hand_right_confidence=seq.hand_right_confidence[held],
        contacts=None if seq.contacts is None else seq.contacts[held],
        body_id=seq.body_id,
        source=seq.source,
        extras={k: v for k, v in seq.extras.items() if k != "frame_index"},
    )
    out.extras["resampled_hz"] = float(rate_hz)
    return out
