"""CircleLimits: full-circle GA-LVVJ angles limited without flips at the ±π seam."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.motion_mapping.circle_limits import CircleLimits
from services.motion_mapping.mapper import CIRCLE_JOINTS, MotionMapper
from shared.robots import nao

HI = 2.0857
LIM = CircleLimits([-HI], [HI])


def _run(values):
    LIM.reset()
    return [LIM([v])[0] for v in values]


def test_an_arm_swung_back_across_the_seam_stays_at_the_limit_it_left_through():
    # back past +hi, across ±π (wrapped -3.0, -2.6), then back into range from the same side
    out = _run([1.8, 2.3, 2.9, -3.0, -2.6, 2.8, 2.0])
    assert out == pytest.approx([1.8, HI, HI, HI, HI, HI, 2.0])
    # a plain clip flips to the other limit at -3.0: 4.2 rad in one frame
    assert np.clip(-3.0, -HI, HI) == pytest.approx(-HI)


def test_over_the_top_the_lower_limit_is_kept():
    assert _run([-1.8, -2.3, -3.0, 3.0, 2.5]) == pytest.approx([-1.8, -HI, -HI, -HI, -HI])


def test_a_full_turn_through_the_gap_re_enters_on_the_far_side():
    # a real circular motion: up through the back and round to the front (re-entry through -hi)
    out = _run([2.0, 2.6, -2.9, -2.3, -1.9])
    assert out == pytest.approx([2.0, HI, HI, HI, -1.9])


def test_any_branch_of_an_angle_inside_the_range_is_that_angle():
    LIM.reset()
    assert LIM([-math.pi / 2 + 2 * math.pi])[0] == pytest.approx(-math.pi / 2)
    LIM.reset()
    assert LIM([1.0 - 4 * math.pi])[0] == pytest.approx(1.0)


def test_first_frame_in_the_gap_takes_the_circularly_nearer_limit():
    LIM.reset()
    assert LIM([3.0])[0] == pytest.approx(HI)
    LIM.reset()
    assert LIM([-3.0])[0] == pytest.approx(-HI)


def test_nan_passes_through_and_is_not_remembered():
    LIM.reset()
    assert LIM([2.5])[0] == pytest.approx(HI)
    assert math.isnan(LIM([float("nan")])[0])
    assert LIM([-2.9])[0] == pytest.approx(HI)  # still "in the gap since +hi"


def test_ranges_of_2pi_or_more_are_refused():
    with pytest.raises(ValueError, match="2π"):
        CircleLimits([-4.0], [4.0])


def test_noise_at_the_seam_does_not_chatter_between_the_limits():
    """An arm held straight back (pitch ≈ π) with 6 mm-like noise: the mapper holds one limit."""
    rng = np.random.default_rng(0)
    lim = nao.joint_limits()
    mapper = MotionMapper(lim)
    circle = mapper._circle
    col = list(CIRCLE_JOINTS).index("LShoulderPitch")
    raw = math.pi + rng.normal(0, 0.05, 200)  # wraps to both sides of ±π
    lo, hi = lim["LShoulderPitch"]
    outs = [circle([*(0.0,) * col, float(v), *(0.0,) * (len(CIRCLE_JOINTS) - col - 1)])[col] for v in raw]
    assert len(set(np.round(outs, 6))) == 1 and abs(abs(outs[0]) - hi) < 1e-9  # one limit, held
    plain = np.clip(np.angle(np.exp(1j * raw)), lo, hi)
    assert (np.abs(np.diff(plain)) > 4).sum() > 20  # the clip chatters
