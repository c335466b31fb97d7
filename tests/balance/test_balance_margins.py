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
