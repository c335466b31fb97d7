"""speed_limit.follow: the mapped targets as joints with only speed limits follow them."""

from __future__ import annotations

import numpy as np
import pytest

from services.evaluation.speed_limit import follow


def test_a_target_within_reach_is_met_and_one_beyond_is_approached_at_the_limit() -> None:
    times = np.array([0.0, 0.1, 0.2, 0.3])
    targets = np.array([[0.1, 1.0], [0.2, 1.0], [0.2, -1.0], [0.2, -1.0]])
    out = follow(times, targets, vmax=np.array([2.0, 2.0]), start=np.zeros(2))
    np.testing.assert_allclose(out[:, 0], [0.1, 0.2, 0.2, 0.2])  # 1 rad/s: within reach every frame
    np.testing.assert_allclose(out[:, 1], [0.2, 0.4, 0.2, 0.0], atol=1e-12)  # 2 rad/s x 0.1 s per frame, then back


def test_nan_keeps_the_last_target_and_limits_clip_it() -> None:
    out = follow(np.array([0.0, 0.05, 0.1]), np.array([[3.0], [np.nan], [np.nan]]), vmax=np.array([10.0]),
                 start=np.zeros(1), lower=np.array([-1.0]), upper=np.array([1.0]))
    np.testing.assert_allclose(out[:, 0], [0.5, 1.0, 1.0])  # the last frame for the median interval, 0.05 s


def test_a_fast_oscillation_is_cut_to_what_the_speed_allows() -> None:
    t = np.arange(30) / 30.0
    targets = np.where(np.arange(30) % 2 == 0, 1.0, -1.0)[:, None]  # +-1 rad frame to frame: 60 rad/s
    out = follow(t, targets, vmax=np.array([3.0]), start=np.zeros(1))
    assert np.abs(out).max() <= 0.1 + 1e-12  # 3 rad/s x 1/30 s


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="go back"):
        follow(np.array([0.0, 0.2, 0.1]), np.zeros((3, 1)), np.ones(1), np.zeros(1))
    with pytest.raises(ValueError, match="> 0"):
        follow(np.array([0.0]), np.zeros((1, 1)), np.zeros(1), np.zeros(1))
    with pytest.raises(ValueError, match="must be"):
        follow(np.array([0.0]), np.zeros((1, 2)), np.ones(1), np.zeros(1))
