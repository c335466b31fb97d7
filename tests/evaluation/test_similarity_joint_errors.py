"""The joint error table in seed 2 Table 1's form."""

from __future__ import annotations

import numpy as np
import pytest

from services.evaluation.joint_errors import KEY_JOINTS, format_table, joint_error_table


def test_table_gives_mean_and_max_abs_error_and_the_phase_of_the_max():
    """Errors 0.1 (D), -0.3 (*), 0.2 (S) on one joint: mean 0.2, max 0.3 tagged '*'."""
    joints = list(KEY_JOINTS)
    human = np.zeros((3, len(joints)))
    robot = np.zeros_like(human)
    robot[:, 0] = [0.1, -0.3, 0.2]
    rows = joint_error_table(human, robot, joints, ["D", "*", "S"])
    assert [r.joint for r in rows] == joints
    assert rows[0].mean_rad == pytest.approx(0.2) and rows[0].max_rad == pytest.approx(0.3) and rows[0].phase == "*"
    assert rows[1].max_rad == 0.0
    text = format_table(rows)
    assert "LShoulderPitch" in text and "3.0000e-01 (*)" in text


def test_table_refuses_an_unknown_phase_and_a_missing_key_joint():
    """A phase 'X' and a joint list without RKneePitch are refused, naming what was expected."""
    joints = list(KEY_JOINTS)
    z = np.zeros((2, len(joints)))
    with pytest.raises(ValueError, match="phases"):
        joint_error_table(z, z, joints, ["D", "X"])
    with pytest.raises(ValueError, match="RKneePitch"):
        joint_error_table(z[:, :-1], z[:, :-1], joints[:-1], ["D", "S"])


def test_phases_follow_the_mapper_modes_and_the_leg_filter():
    """single_* -> S; double with legs imitated -> D; double with legs held by the filter -> *."""
    from services.evaluation.joint_errors import phases_from_modes
    from services.motion_mapping.mode_switch import SupportMode

    modes = [SupportMode.DOUBLE, SupportMode.DOUBLE, SupportMode.SINGLE_RIGHT, "walking"]
    assert phases_from_modes(modes, [True, False, True, False]) == ["D", "*", "S", "*"]
