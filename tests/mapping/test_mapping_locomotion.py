"""Locomotion mapping (seed 2 eqs. 24-33) on a scripted walk and turn seen by a Kinect."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.motion_mapping.locomotion import LocomotionLoop, LocomotionSettings, locomotion_step
from shared.skeleton import JOINT_INDEX as J


def body(x_fwd: float, y_left: float, heading: float, feet=None) -> np.ndarray:
    """A skeleton standing at (x_fwd, y_left) of a ground frame, facing ``heading`` (CCW) [rad],
    in the Kinect camera frame (ground X forward = -z camera, Y left = -x camera)."""
    p = np.zeros((25, 3))
    fwd = np.array([math.cos(heading), math.sin(heading)])
    left = np.array([-math.sin(heading), math.cos(heading)])
    local = {"SpineBase": (0, 0, 0.9), "HipLeft": (0, 0.1, 0.88), "HipRight": (0, -0.1, 0.88),
             "FootLeft": (0.1, 0.1, 0.05), "FootRight": (0.1, -0.1, 0.05)}
    for name, (a, b, h) in local.items():
        g = np.array([x_fwd, y_left]) + a * fwd + b * left
        if feet and name in feet:
            g = g + np.asarray(feet[name])
        p[J[name]] = (-g[1], h, 3.0 - g[0])
    return p


def test_a_step_forward_and_left_gives_dx_dy_in_the_previous_base_frame():
    """Facing 30 deg, walking 0.4 m along the body's forward and 0.1 m left: Δx 0.4, Δy 0.1, ω 0."""
    h = math.radians(30)
    fwd, left = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
    d = 0.4 * fwd + 0.1 * left
    s = locomotion_step(body(0, 0, h), body(d[0], d[1], h))
    assert s.dx_m == pytest.approx(0.4, abs=1e-9) and s.dy_m == pytest.approx(0.1, abs=1e-9)
    assert s.omega_rad == pytest.approx(0.0, abs=1e-9)
    assert s.move and not s.turn


def test_a_turn_counterclockwise_is_positive_and_clockwise_negative():
    """Turning +0.5 rad (CCW from above) on the spot gives ω = +0.5; turning -0.5 gives -0.5."""
    for turn in (0.5, -0.5):
        s = locomotion_step(body(0, 0, 0.2), body(0, 0, 0.2 + turn))
        assert s.omega_rad == pytest.approx(turn, abs=1e-9)
        assert s.turn and abs(s.dx_m) < 1e-9


def test_walking_backward_and_right_gives_negative_dx_and_dy():
    """0.2 m back and 0.3 m right of a body facing the sensor: Δx -0.2, Δy -0.3."""
    s = locomotion_step(body(0, 0, 0), body(-0.2, -0.3, 0))
    assert s.dx_m == pytest.approx(-0.2, abs=1e-9) and s.dy_m == pytest.approx(-0.3, abs=1e-9)


def test_vertical_bobbing_is_not_displacement():
    """SpineBase 5 cm lower (knees bent) in the same place: no displacement, no turn."""
    prev = body(0, 0, 0)
    cur = prev.copy()
    cur[:, 1] -= 0.05
    s = locomotion_step(prev, cur)
    assert math.hypot(s.dx_m, s.dy_m) < 1e-12 and not s.move and not s.turn


def test_one_foot_reaching_out_is_not_a_move():
    """Only the left foot moves 0.3 m: d_left >= d0 but d_right = 0, so no move."""
    s = locomotion_step(body(0, 0, 0), body(0, 0, 0, feet={"FootLeft": (0.3, 0.0)}))
    assert s.d_left_m == pytest.approx(0.3) and s.d_right_m == pytest.approx(0.0) and not s.move


def test_the_loop_reports_once_per_period_over_a_scripted_walk_and_turn():
    """30 Hz walk at 0.3 m/s for 2 s, then a 0.6 rad/s turn for 1 s: steps at 1 s, 2 s, 3 s as scripted."""
    loop = LocomotionLoop(LocomotionSettings(loop_period_s=1.0))
    steps = []
    for k in range(91):
        t = k / 30
        x = 0.3 * min(t, 2.0)
        heading = 0.6 * max(0.0, t - 2.0)
        out = loop.step(body(x, 0.0, heading), t)
        if out is not None:
            steps.append((round(t, 3), out))
    assert [t for t, _ in steps] == [1.0, 2.0, 3.0]
    (_, a), (_, b), (_, c) = steps
    assert a.dx_m == pytest.approx(0.3, abs=1e-9) and a.move and not a.turn
    assert b.dx_m == pytest.approx(0.3, abs=1e-9)
    assert c.omega_rad == pytest.approx(0.6, abs=1e-9) and c.turn


def test_given_the_frames_own_hip_angles_the_heading_path_is_the_seeds_step():
    """locomotion_step(headings=) with each frame's hip_angle gives eqs. 24-33's step (the sign conventions agree)."""
    from services.motion_mapping.locomotion import hip_angle

    up = np.array([0.0, 1.0, 0.0])
    for a, b in [(body(0, 0, 0.2), body(0.3, 0.1, 0.9)), (body(0.5, -0.2, -1.0), body(0.1, 0.4, -2.5)), (body(0, 0, 3.0), body(0.2, 0, -3.0))]:
        seed = locomotion_step(a, b)
        given = locomotion_step(a, b, headings=(hip_angle(a, up), hip_angle(b, up)))
        assert math.remainder(given.omega_rad - seed.omega_rad, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)  # angles, not unwrapped
        np.testing.assert_allclose(given[1:5], seed[1:5], atol=1e-9)


def _spin(turn_per_s: float, seconds: float = 1.0, rate: float = 30.0) -> list[tuple[np.ndarray, float]]:
    """A body turning on the spot at ``turn_per_s`` [rad/s], sampled at ``rate``."""
    return [(body(0, 0, turn_per_s * k / rate), k / rate) for k in range(int(seconds * rate) + 1)]


def _steps(frames, window: float):
    loop = LocomotionLoop(LocomotionSettings(heading_window_s=window))
    return [s for s in (loop.step(p, t) for p, t in frames) if s is not None]


def test_a_heading_window_takes_a_sway_out_of_each_loops_turn():
    """A walker facing one way whose hips sway ±7° at 0.79 Hz (a 1.27 s gait cycle): the seed's
    single-frame hip lines give loop turns of up to ~0.15 rad, a 1 s window less than a third of that
    (the window is not a whole gait cycle, so some sway is left)."""
    frames = []
    for k in range(int(6 * 30) + 1):
        t = k / 30
        frames.append((body(1.0 * t, 0.0, math.radians(7) * math.sin(2 * math.pi * t / 1.27)), t))
    seed, windowed = _steps(frames, 0.0), _steps(frames, 1.0)
    assert len(seed) == len(windowed) == 6
    worst_seed = max(abs(s.omega_rad) for s in seed)
    assert worst_seed > 0.12
    assert max(abs(s.omega_rad) for s in windowed) < worst_seed / 3
    assert all(s.dx_m == pytest.approx(1.0, abs=0.02) for s in windowed)


def test_a_heading_window_sees_a_fast_spin_the_way_it_turns():
    """A spin of -300° in 1 s: the seed's atan2 folds it into +60° (the robot would turn the other
    way); the window's unwrapped mean turns the right way."""
    frames = _spin(math.radians(-300))
    (seed,), (windowed,) = _steps(frames, 0.0), _steps(frames, 1.0)
    assert seed.omega_rad == pytest.approx(math.radians(60), abs=1e-6)
    assert windowed.omega_rad < -math.pi / 2
    with pytest.raises(ValueError, match="heading_window_s"):
        LocomotionSettings(heading_window_s=-1.0)
