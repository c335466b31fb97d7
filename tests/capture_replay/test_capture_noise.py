"""Kinect noise model: jitter statistics, leap rate and shape, drop-outs, determinism by seed."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from services.capture_replay.noise import KinectNoise, NoiseSettings, apply_noise
from services.capture_replay.readers.deepmimic import read_deepmimic
from shared.skeleton import SkeletonSequence, TrackingState

QUIET = dict(leap_rate=0.0, dropout_rate=0.0)


def _still(frames: int) -> SkeletonSequence:
    pose = np.column_stack([np.linspace(-0.3, 0.3, 25), np.linspace(-0.8, 0.7, 25), np.full(25, 2.5)])
    return SkeletonSequence.from_positions(np.repeat(pose[None], frames, axis=0), 30.0)


def test_jitter_has_the_configured_standard_deviation():
    """6 mm jitter: the std of 150 000 coordinate errors is 6 mm within 2 %, their mean 0 within 0.1 mm."""
    seq = _still(2000)
    err = apply_noise(seq, NoiseSettings(**QUIET), seed=1).positions - seq.positions
    assert abs(err.std() - 0.006) < 0.02 * 0.006
    assert abs(err.mean()) < 1e-4


def test_leaps_occur_at_the_configured_rate_and_last_one_frame():
    """0.5 % leap rate over 20 000 frames: 70-130 frames hold one joint > 8 cm off, back the next frame."""
    seq = _still(20000)
    noisy = apply_noise(seq, NoiseSettings(jitter_m=0.002, leap_rate=0.005, dropout_rate=0.0), seed=3)
    off = np.linalg.norm(noisy.positions - seq.positions, axis=2) > 0.08  # jitter alone: > 10 sigma
    leap_frames = np.flatnonzero(off.any(axis=1))
    assert 70 <= len(leap_frames) <= 130
    assert (off[leap_frames].sum(axis=1) == 1).all()
    size = np.linalg.norm(noisy.positions - seq.positions, axis=2)[off]
    assert (size > 0.09).all() and (size < 0.31).all()
    assert [(int(k), int(np.argmax(off[k]))) for k in leap_frames] == noisy.extras["noise_leaps"]
    consecutive = [(a, b) for a, b in zip(leap_frames[:-1], leap_frames[1:]) if b == a + 1 and (off[a] & off[b]).any()]
    assert len(consecutive) <= 2  # a joint leaping twice in a row only by chance (expected ~0.02)


def test_dropouts_hold_the_joint_and_downgrade_its_state():
    """During a drop-out the joint is INFERRED or NOT_TRACKED and frozen; drop-out share near rate x mean length."""
    seq = read_deepmimic("walk")
    long = SkeletonSequence.from_positions(np.tile(seq.positions, (50, 1, 1)), 30.0)
    s = NoiseSettings(jitter_m=0.0, leap_rate=0.0, dropout_rate=0.002, dropout_frames=10)
    noisy = apply_noise(long, s, seed=5)
    dropped = noisy.tracking != TrackingState.TRACKED
    share = dropped.mean()
    assert 0.01 < share < 0.03  # ~ 0.002 x 10 / (1 + 0.002 x 10)
    assert set(np.unique(noisy.tracking[dropped])) == {TrackingState.INFERRED, TrackingState.NOT_TRACKED}
    k, j = np.nonzero(dropped[1:] & dropped[:-1])
    np.testing.assert_array_equal(noisy.positions[k + 1, j], noisy.positions[k, j])
    clean = ~dropped
    np.testing.assert_array_equal(noisy.positions[clean], long.positions[clean])


def test_same_seed_same_noise_and_streaming_equals_batch():
    seq = read_deepmimic("kick")
    s = NoiseSettings(leap_rate=0.05, dropout_rate=0.01)
    a, b = apply_noise(seq, s, seed=42), apply_noise(seq, s, seed=42)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.tracking, b.tracking)
    stream = KinectNoise(s, seed=42)
    frames = [stream.frame(seq.positions[k], seq.tracking[k]) for k in range(len(seq))]
    np.testing.assert_array_equal(np.stack([f.positions for f in frames]), a.positions)
    c = apply_noise(seq, s, seed=43)
    assert not np.array_equal(a.positions, c.positions)


def test_input_tracking_states_are_never_upgraded():
    seq = _still(50)
    tracking = seq.tracking.copy()
    tracking[:, 3] = TrackingState.NOT_TRACKED
    seq = SkeletonSequence(seq.positions, tracking, seq.times, seq.hand_left, seq.hand_right,
                           seq.hand_left_confidence, seq.hand_right_confidence)
    noisy = apply_noise(seq, NoiseSettings(dropout_rate=0.05), seed=0)
    assert (noisy.tracking[:, 3] == TrackingState.NOT_TRACKED).all()


@pytest.mark.parametrize("bad", [dict(jitter_m=-0.001), dict(leap_rate=1.5), dict(leap_distance_m=(0.3, 0.1)), dict(dropout_frames=0.5)])
def test_invalid_settings_are_rejected(bad):
    with pytest.raises(ValidationError):
        NoiseSettings(**bad)
