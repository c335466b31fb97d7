"""Execution of one planned goal against a scripted clock: setpoint per tick, settling, the measured reach."""

from __future__ import annotations

import numpy as np
import pytest

from services.trajectory_planning.execution import Execution, MeasuredState, SettleSettings
from services.trajectory_planning.planner import TrajectoryPlanner
from shared.robots.jaco2 import Jaco2Kinematics

DT = 0.01
KIN = Jaco2Kinematics()
Q0 = np.array([1.0, 3.0, 1.5, 0.2, 0.1, 0.0])


@pytest.fixture(scope="module")
def trajectory():
    waypoints = Q0 + np.outer(np.arange(1, 6), [0.1, -0.08, 0.1, 0.05, -0.1, 0.1])
    return TrajectoryPlanner().plan(waypoints, Q0)


def execution(trajectory, goal=None, tolerance=0.01, settle=SettleSettings(0.01, 0.5)) -> Execution:
    goal = KIN.points(trajectory.positions[-1]).end_effector if goal is None else goal
    return Execution("g", trajectory, goal, tolerance, KIN, settle)


def at(q, t, v=None) -> MeasuredState:
    return MeasuredState(t, np.asarray(q, float), np.zeros(6) if v is None else np.asarray(v, float))


def test_the_kth_tick_sends_the_kth_sample_and_only_the_first_tick_starts(trajectory):
    ex = execution(trajectory)
    start = 100.0
    for k in range(len(trajectory.times_s) - 1):
        tick = ex.tick(start + k * DT, None)
        assert tick.started == (k == 0) and tick.outcome is None
        np.testing.assert_array_equal(tick.setpoint.position, trajectory.positions[k])
        np.testing.assert_array_equal(tick.setpoint.velocity, trajectory.velocities[k])


def test_the_final_setpoint_is_held_at_rest_until_a_measured_state_at_rest_ends_it_with_the_fk_error(trajectory):
    """After the end: hold (zero velocity) while nothing fresh is measured; a resting state after the end gives
    the outcome, its error the forward kinematics of that state (here 2 cm off along z → failed at 1 cm)."""
    end = trajectory.positions[-1]
    ex = execution(trajectory, goal=KIN.points(end).end_effector + [0.0, 0.0, 0.02])
    ex.tick(0.0, None)
    t_end = trajectory.duration_s
    held = ex.tick(t_end + 0.05, at(end, t_end - 0.01))  # the state predates the end: not the final pose
    assert held.outcome is None and held.setpoint.finished and np.all(held.setpoint.velocity == 0.0)
    moving = ex.tick(t_end + 0.1, at(end, t_end + 0.09, v=[0.0, 0.05, 0, 0, 0, 0]))
    assert moving.outcome is None
    done = ex.tick(t_end + 0.2, at(end, t_end + 0.19))
    assert done.outcome.state == "failed" and done.outcome.error_m == pytest.approx(0.02, abs=1e-9)
    assert done.outcome.duration_s == pytest.approx(t_end + 0.2)
    assert ex.tick(t_end + 0.3, at(end, t_end + 0.29)) == (None, False, None)  # over: nothing more is sent


def test_a_state_at_the_goal_succeeds_and_a_silent_arm_fails_unmeasured_after_the_timeout(trajectory):
    ok = execution(trajectory)
    ok.tick(0.0, None)
    t_end = trajectory.duration_s
    out = ok.tick(t_end + 0.02, at(trajectory.positions[-1], t_end + 0.01)).outcome
    assert out.state == "succeeded" and out.error_m < 1e-9
    silent = execution(trajectory)
    silent.tick(0.0, None)
    assert silent.tick(t_end + 0.4, None).outcome is None
    out = silent.tick(t_end + 0.5, None).outcome
    assert out.state == "failed" and out.error_m is None and "no jaco2/state" in out.reason


def test_an_arm_still_moving_at_the_timeout_is_measured_where_it_is(trajectory):
    ex = execution(trajectory, tolerance=0.05)
    ex.tick(0.0, None)
    t_end = trajectory.duration_s
    q = trajectory.positions[-1] + [0.0, 0.0, 0.0, 0.0, 0.3, 0.0]
    out = ex.tick(t_end + 0.5, at(q, t_end + 0.49, v=[0.2, 0, 0, 0, 0, 0])).outcome
    assert out is not None and "still moving" in out.reason and out.error_m > 0.01
    assert out.error_m == pytest.approx(np.linalg.norm(KIN.points(q).end_effector - KIN.points(trajectory.positions[-1]).end_effector))
