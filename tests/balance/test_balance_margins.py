"""Deferred CoM margins: balance-control sends the command first and asks for the margins afterwards."""

from __future__ import annotations

import math

import numpy as np

from services.balance_control.controller import BalanceController
from shared.robots.nao import stand_pose


def test_margins_asked_after_the_step_equal_the_step_s_own_and_the_command_is_the_same():
    """Two controllers, the same 40 periods (arms swung, then a shift to the left foot): margins=False gives
    NaN in the diagnostics, the same command, and margins() returns what margins=True reported."""
    now, later = BalanceController(), BalanceController()
    now.reset(), later.reset()
    assert math.isnan(later.margins()[0])  # no step yet
    for k in range(40):
        targets = dict(stand_pose(), LShoulderPitch=1.5 - 0.05 * k, RShoulderRoll=-0.02 * k)
        mode = "double" if k < 10 else "left"
        a = now.step(targets, mode)
        b = later.step(targets, mode, margins=False)
        assert np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities)
        assert math.isnan(b.diagnostics.com_margin_m) and math.isnan(b.diagnostics.measured_com_margin_m)
        model_m, measured_m = later.margins()
        assert model_m == a.diagnostics.com_margin_m
        assert math.isnan(measured_m) and math.isnan(a.diagnostics.measured_com_margin_m)  # no measured state given
    assert now.machine.phase.value == later.machine.phase.value != "double"


def test_the_measured_margin_is_over_the_feet_the_step_stood_on_also_while_walking():
    """margins(): measured as the model (the QP model's own state given as the measured one), the
    measured margin equals the model's in every period, the walk's one-foot stances included (it
    was taken over the support machine's mode, double while walking, so a foot in the air counted)."""
    from services.balance_control.controller import MeasuredState
    from services.balance_control.footsteps import WalkCommand
    from shared.robots.nao import NAO_JOINTS

    ctrl = BalanceController()
    ctrl.reset()
    ctrl.step(None, "double", WalkCommand(0.1, 0.0, 0.0))
    one_foot = 0
    for _ in range(300):
        d = ctrl.qp.data
        measured = MeasuredState(dict(zip(NAO_JOINTS, ctrl.qp.joints)), d.qpos[:3].copy(), d.qpos[3:7].copy())
        out = ctrl.step(None, "double", None, measured)
        ctrl._last_measured = MeasuredState(dict(zip(NAO_JOINTS, ctrl.qp.joints)), d.qpos[:3].copy(), d.qpos[3:7].copy())
        model_m, measured_m = ctrl.margins()
        assert abs(model_m - measured_m) < 1e-9, (out.diagnostics.phase, model_m, measured_m)
        one_foot += len(ctrl._last_sides) == 1
    assert one_foot > 50, "the walk stood on one foot"
