"""The balance QP's torso-tilt task (the person's lean from JointTargets.torso_tilt)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.balance_control.controller import BalanceController, BalanceSettings
from shared.errors import ModelError
from shared.robots.nao import stand_pose


def _torso_rp(ctrl: BalanceController) -> tuple[float, float, float]:
    r = ctrl.qp.data.xmat[ctrl.qp.torso].reshape(3, 3)
    return math.atan2(r[2, 1], r[2, 2]), -math.asin(r[2, 0]), math.atan2(r[1, 0], r[0, 0])


def test_the_balancer_leans_the_torso_toward_the_tilt_keeps_its_heading_and_the_feet_and_com_rows_hold() -> None:
    """A robot standing at heading 1 rad with upright joint targets, given a person's 0.2 rad forward
    lean: with the default torso_tilt_weight the QP model's torso pitches toward it (part way: the
    leg joints' targets pull back), keeps its heading and hardly rolls; the feet stay put and the
    CoM inside the polygon; with torso_tilt_weight 0 the torso stays upright."""
    results = {}
    for weight in (BalanceSettings().torso_tilt_weight, 0.0):
        ctrl = BalanceController(BalanceSettings(torso_tilt_weight=weight))
        ctrl.reset(base_quat=np.array([math.cos(0.5), 0.0, 0.0, math.sin(0.5)]))
        feet = {s: ctrl.feet.pose(ctrl.qp.data, s).position.copy() for s in ("left", "right")}
        for _ in range(400):
            out = ctrl.step(stand_pose(), "double", torso_tilt=(0.0, 0.2))
            assert not out.diagnostics.held
        assert ctrl.margins()[0] > 0.0
        for s, p in feet.items():
            assert np.linalg.norm(ctrl.feet.pose(ctrl.qp.data, s).position - p) < 1e-3
        results[weight] = _torso_rp(ctrl)
    roll, pitch, yaw = results[BalanceSettings().torso_tilt_weight]
    assert 0.05 < pitch < 0.2 and abs(roll) < 0.01
    assert yaw == pytest.approx(1.0, abs=0.01)
    roll0, pitch0, yaw0 = results[0.0]
    assert abs(pitch0) < 1e-3 and abs(roll0) < 1e-3 and yaw0 == pytest.approx(1.0, abs=1e-3)


def test_a_non_finite_tilt_is_rejected() -> None:
    with pytest.raises(ModelError, match="torso tilt"):
        BalanceController().step(None, "double", torso_tilt=(float("nan"), 0.0))


def test_legs_held_by_a_shift_move_less_with_a_larger_hold_weight_and_the_shift_still_ends() -> None:
    """BalanceSettings.hold_leg_weight: while the support machine holds the legs (the CoM shift to
    one foot, the person leaning 0.4 rad forward), their joints move the less the larger their
    weight, and the shift still brings the CoM over the foot and lifts it; weights outside (0, 1]
    are rejected."""
    moved = {}
    for weight in (0.1, 0.2, 1.0):
        ctrl = BalanceController(BalanceSettings(hold_leg_weight=weight))
        ctrl.reset()
        q0 = ctrl.stable_pose[ctrl._legs].copy()
        phases = []
        for _ in range(150):
            phases.append(ctrl.step(None, "left", torso_tilt=(0.0, 0.4)).diagnostics.phase)
            if phases[-1] != "shift":
                break
        assert phases[0] == "shift" and phases[-1] == "lift", f"weight {weight}: {phases[-1]} after {len(phases)} periods"
        moved[weight] = float(np.abs(ctrl.stable_pose[ctrl._legs] - q0).sum())
    assert moved[1.0] < moved[0.2] < moved[0.1], moved
    for bad in (0.0, 1.5):
        with pytest.raises(ModelError, match="hold_leg_weight"):
            BalanceSettings(hold_leg_weight=bad)
    with pytest.raises(ModelError, match="place_leg_weight"):
        BalanceSettings(place_leg_weight=-0.1)
