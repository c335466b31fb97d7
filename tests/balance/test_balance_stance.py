"""The person's stance from the mapped leg targets, clamped to a step the NAO can land, and a stopped
walk that sets its last foot there (BalanceSettings.walk_stop_at_targets): kinematic and in physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from balance_sim import Period, run, stand_with, start_walk
from services.balance_control.controller import BalanceController, BalanceSettings
from services.balance_control.footsteps import FootstepSettings, Stance, WalkCommand, clamp_stance, wrap
from services.simulation.support import signed_distance_inside
from shared.errors import ModelError
from shared.robots.nao import joint_vector

# a stance off side by side: the left foot 28 mm ahead and 111 mm out, flat (the ankle makes up the hip)
STAGGERED = stand_with(LHipPitch=-0.15, LHipRoll=0.06, LAnkleRoll=-0.06, LAnklePitch=0.15)


def _soles() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    ctrl = BalanceController()
    g = ctrl.feet.sole["left"]
    return ctrl.model.geom_size[g, :2].copy(), {s: ctrl.feet.sole_offset(s) for s in ("left", "right")}


def _box_distance(points: np.ndarray, centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Distance [m] of points (k, 2) to an axis-aligned rectangle (0 inside)."""
    gap = np.maximum(np.abs(points - centre) - half, 0.0)
    return np.linalg.norm(gap, axis=1)


def _corners(centre: np.ndarray, yaw: float, half: np.ndarray) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return centre + (np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * half) @ np.array([[c, -s], [s, c]]).T


@pytest.mark.parametrize("side, stance", [
    ("left", Stance(-0.17, 0.066, -0.1)),  # the walk clip's person at a pass start: far behind, narrow, toe in
    ("left", Stance(0.18, 0.073, 0.05)),
    ("left", Stance(0.0, 0.1, -0.3)),  # toe turned far in
    ("right", Stance(0.01, -0.3, 0.3)),  # far out, toe in
    ("right", Stance(-0.02, -0.105, -0.15)),  # inside every limit: kept
])
def test_clamped_stance_lies_within_the_step_limits_and_keeps_the_soles_apart(side: str, stance: Stance) -> None:
    half, offsets = _soles()
    fs = FootstepSettings()
    got = clamp_stance(stance, side, half, offsets, fs)
    sign = 1.0 if side == "left" else -1.0
    assert abs(got.dx_m) <= fs.max_step_x_m / 2 + 1e-12
    assert fs.min_width_m - 1e-12 <= sign * got.dy_m <= fs.stance_width_m + fs.max_step_y_m / 2 + 1e-12
    assert abs(got.dyaw_rad) <= fs.max_step_yaw_rad / 2 + 1e-12
    # the soles' least distance, exactly: vertex-to-rectangle both ways (each box in its own frame)
    other = "right" if side == "left" else "left"
    c, s = math.cos(got.dyaw_rad), math.sin(got.dyaw_rad)
    rot = np.array([[c, -s], [s, c]])
    free_centre = np.array([got.dx_m, got.dy_m]) + rot @ offsets[side]
    free = _corners(free_centre, got.dyaw_rad, half)
    d1 = _box_distance(free, offsets[other], half).min()
    stance_in_free = (_corners(offsets[other], 0.0, half) - free_centre) @ rot  # into the free sole's frame
    d2 = _box_distance(stance_in_free, np.zeros(2), half).min()
    assert min(d1, d2) >= fs.sole_clearance_m - 1e-9, f"soles {min(d1, d2) * 1e3:.1f} mm apart"
    inside = (abs(stance.dx_m) <= fs.max_step_x_m / 2 and abs(stance.dyaw_rad) <= fs.max_step_yaw_rad / 2
              and fs.min_width_m <= sign * stance.dy_m <= fs.stance_width_m + fs.max_step_y_m / 2)
    if inside and min(d1, d2) > fs.sole_clearance_m:
        assert got == pytest.approx(stance), "a stance inside every limit was changed"


def test_clamp_stance_rejects_a_non_finite_stance_or_an_unknown_side() -> None:
    half, offsets = _soles()
    with pytest.raises(ModelError):
        clamp_stance(Stance(math.nan, 0.1, 0.0), "left", half, offsets)
    with pytest.raises(ModelError):
        clamp_stance(Stance(0.0, 0.1, 0.0), "middle", half, offsets)


def test_target_stance_reads_the_persons_stance_from_the_leg_targets() -> None:
    ctrl = BalanceController()
    ctrl.reset()
    assert ctrl.target_stance("left") == pytest.approx(Stance(0.0, 0.1, 0.0), abs=1e-6), "stand pose: side by side"
    ctrl.step(STAGGERED, "double")
    left, right = ctrl.target_stance("left", clamp=False), ctrl.target_stance("right", clamp=False)
    assert left.dx_m > 0.02 and left.dy_m > 0.105, f"left foot not ahead and out: {left}"
    assert right.dx_m == pytest.approx(-left.dx_m, abs=1e-6) and right.dy_m == pytest.approx(-left.dy_m, abs=1e-6)
    ctrl.step(stand_with(LHipPitch=-0.5, LAnklePitch=0.5), "double")  # ~0.1 m ahead: beyond one step
    assert ctrl.target_stance("left", clamp=False).dx_m > 0.06
    assert ctrl.target_stance("left").dx_m == pytest.approx(FootstepSettings().max_step_x_m / 2)


@pytest.mark.parametrize("at_targets", [True, False])
def test_a_stopped_walk_sets_its_last_foot_at_the_targets_stance_or_beside(at_targets: bool) -> None:
    """Kinematic: with walk_stop_at_targets the closing step puts the last foot at target_stance
    relative to the foot landed before it; without, side by side at stance width."""
    ctrl = BalanceController(BalanceSettings(walk_stop_at_targets=at_targets))
    ctrl.reset()
    ctrl.targets = joint_vector(STAGGERED)  # the legs are held while walking: only the stop reads them
    gait = start_walk(ctrl, WalkCommand(0.3, 0.0, 0.0), "walking")
    swings = [k for k in range(gait.length) if gait.swing_side[k] is not None and (k == 0 or gait.swing_side[k - 1] is None)]
    while ctrl._k < swings[1] + 10:
        ctrl.step(None, "walking")
    ctrl.step(None, "right")
    assert gait.stopped_at is not None
    last = gait.steps[-1]
    before = gait.final["left" if last.side == "right" else "right"]
    c, s = math.cos(before.yaw), math.sin(before.yaw)
    rel = np.array([[c, s], [-s, c]]) @ np.array([last.x - before.x, last.y - before.y])
    want = ctrl.target_stance(last.side) if at_targets else Stance(0.0, (1 if last.side == "left" else -1) * 0.1, 0.0)
    assert rel == pytest.approx([want.dx_m, want.dy_m], abs=1e-9)
    assert wrap(last.yaw - before.yaw) == pytest.approx(want.dyaw_rad, abs=1e-9)
    if at_targets:
        assert abs(want.dx_m) > 0.02, "the test's stance is not off side by side"


def test_a_walk_stopped_with_the_targets_in_a_staggered_stance_lands_there_in_physics_without_falling() -> None:
    """A 1 m walk told "walking", then "right" 1.5 s in: in physics the walk stops, the last foot lands
    at the targets' stance (left foot 28 mm ahead, 111 mm out) within 8 mm and 0.03 rad (the servos
    land a physical step 1-4 mm short of the QP model's), the physical CoM stays inside the contacts
    from the landing on, and the robot then stands on its right foot as asked."""
    t_stop = 1.5
    ctrl_ref = BalanceController()
    ctrl_ref.reset()
    ctrl_ref.targets = joint_vector(STAGGERED)
    want = ctrl_ref.target_stance("left")

    def until(p: Period) -> bool:
        return p.t > t_stop and p.out.diagnostics.phase == "single"

    periods, _, _ = run(8.0, targets=lambda t: STAGGERED, mode=lambda t: "walking" if t < t_stop else "right",
                        walk=WalkCommand(1.0, 0.0, 0.0), until=until)
    assert not any(p.snap.fallen for p in periods), f"fell at t = {periods[-1].t:.2f} s"
    walking = [p.t for p in periods if p.out.diagnostics.phase == "walk"]
    assert walking and max(walking) - t_stop <= 0.5 + 0.2 + 0.5 + 1.0 + 0.05, f"walked until {max(walking):.2f} s"
    assert periods[-1].out.diagnostics.phase == "single", "no single support after the stop"
    i = next(k for k, p in enumerate(periods) if p.t > max(walking))
    p = periods[i]
    yaw_r = p.yaw["right"]
    c, s = math.cos(yaw_r), math.sin(yaw_r)
    rel = np.array([[c, s], [-s, c]]) @ (p.feet["left"] - p.feet["right"])[:2]
    assert np.linalg.norm(rel - [want.dx_m, want.dy_m]) <= 0.008, f"left foot at {rel.round(4)} of the right, want {want}"
    assert abs(wrap(p.yaw["left"] - yaw_r - want.dyaw_rad)) <= 0.03
    # from the landing to single support on the right foot (shift, lift): the physical CoM inside the contacts
    inside = min(signed_distance_inside(q.snap.support_polygon_world, q.snap.com_world) for q in periods[i:])
    assert inside > 0.0, f"physical CoM {-inside * 1e3:.1f} mm outside the contacts after the stop"
