"""Planner properties on seeded random waypoint sets: limits, consistency, waypoints, start and end."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from planning_cases import DEG, SPEC_LIMITS, random_case, wrap_error

from services.trajectory_planning.limits import jaco2_limits
from services.trajectory_planning.planner import PlannerSettings, TrajectoryPlanner, plan_trajectory
from services.trajectory_planning.validate import WaypointError

SEEDS = range(300)
DT = 0.01
TOL = 1e-9


@pytest.fixture(scope="module", params=["spline", "ruckig"])
def planner(request) -> TrajectoryPlanner:
    """Both ways of timing the sections: spline interior with Ruckig ends (default), Ruckig throughout."""
    return TrajectoryPlanner(SPEC_LIMITS, PlannerSettings(sections=request.param))


@pytest.fixture(scope="module")
def plans(planner):
    """(case, trajectory) for every seed, planned once for the whole module."""
    out = []
    for seed in SEEDS:
        waypoints, q0, v0 = random_case(seed)
        out.append(((waypoints, q0, v0), planner.plan(waypoints, q0, v0)))
    return out


def test_samples_are_100hz_from_zero(plans):
    """Sample k is at k·10 ms, and arrays have one row per sample."""
    for _, tr in plans:
        np.testing.assert_allclose(tr.times_s, np.arange(len(tr.times_s)) * DT, atol=1e-12)
        assert tr.positions.shape == tr.velocities.shape == (len(tr.times_s), 6)
        assert tr.dt_s == DT


def test_every_sampled_velocity_is_within_the_speed_limits(plans):
    """|v| ≤ 36°/s (joints 1–3) and 48°/s (joints 4–6) at every sample of every seed."""
    for _, tr in plans:
        assert np.all(np.abs(tr.velocities) <= SPEC_LIMITS.velocity + TOL)


def test_finite_difference_acceleration_is_within_limits(plans):
    """(v[k+1] − v[k]) / dt — the mean acceleration over each period — never exceeds 1.4 rad/s²."""
    for _, tr in plans:
        accel = np.diff(tr.velocities, axis=0) / DT
        assert np.all(np.abs(accel) <= SPEC_LIMITS.acceleration * (1 + 1e-6) + 1e-6)


def test_finite_difference_jerk_is_within_limits(plans):
    """The second difference of velocity / dt² — a jerk average — never exceeds 7 rad/s³."""
    for _, tr in plans:
        jerk = np.diff(tr.velocities, n=2, axis=0) / DT**2
        assert np.all(np.abs(jerk) <= SPEC_LIMITS.jerk * (1 + 1e-6) + 1e-4)


def test_velocity_is_the_derivative_of_position(plans):
    """(p[k+1] − p[k]) / dt equals the trapezoid mean of v within j_max·dt²/12 (+1e-6 for Ruckig's 1e-8 rad).

    For piecewise-constant jerk, ∫v − dt·(v0 + v1)/2 = −∫ s(dt − s)/2 · j(s) ds, so the bound is sharp.
    """
    bound = SPEC_LIMITS.jerk * DT**2 / 12.0 + 1e-6
    for _, tr in plans:
        slope = np.diff(tr.positions, axis=0) / DT
        mean_v = 0.5 * (tr.velocities[1:] + tr.velocities[:-1])
        assert np.all(np.abs(slope - mean_v) <= bound)


def test_passes_through_every_waypoint_in_order(plans):
    """Each waypoint is hit exactly (1e-7 rad, modulo 2π for continuous joints) at non-decreasing samples."""
    for (waypoints, _, _), tr in plans:
        assert tr.waypoint_index.shape == (len(waypoints),)
        assert np.all(np.diff(tr.waypoint_index) >= 0)
        assert np.all(wrap_error(tr.positions[tr.waypoint_index], waypoints) < 1e-7)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_short_waypoint_sets_are_planned_through_every_waypoint_within_the_speed_limits(planner, n):
    """One to three waypoints (one interior spline knot at two) plan like twenty: every waypoint hit, at rest at the end."""
    for seed in range(30):
        waypoints, q0, v0 = random_case(seed, n=n)
        tr = planner.plan(waypoints, q0, v0)
        assert np.all(wrap_error(tr.positions[tr.waypoint_index], waypoints) < 1e-7)
        assert np.all(np.abs(tr.velocities) <= SPEC_LIMITS.velocity + TOL)
        assert np.all(tr.velocities[-1] == 0.0)


def test_starts_at_the_current_state(plans):
    """The first sample is the measured position and velocity."""
    for (_, q0, v0), tr in plans:
        np.testing.assert_allclose(tr.positions[0], q0, atol=1e-9)
        np.testing.assert_allclose(tr.velocities[0], v0, atol=1e-9)


def test_ends_at_rest_on_the_final_waypoint(plans):
    """The last sample is the last waypoint with zero velocity, and the last waypoint is the last sample."""
    for (waypoints, _, _), tr in plans:
        assert wrap_error(tr.positions[-1], waypoints[-1]).max() < 1e-9
        assert np.all(tr.velocities[-1] == 0.0)
        assert np.abs(tr.velocities[-2]).max() < SPEC_LIMITS.acceleration.max() * DT
        assert tr.waypoint_index[-1] == len(tr.times_s) - 1


def test_limited_joints_stay_within_their_ranges(plans):
    """Joints 2 and 3 never leave 47°–313° and 19°–341° between waypoints either."""
    for _, tr in plans:
        assert np.all(tr.positions[:, 1:3] >= SPEC_LIMITS.position_lower[1:3] - 1e-9)
        assert np.all(tr.positions[:, 1:3] <= SPEC_LIMITS.position_upper[1:3] + 1e-9)


def test_waypoints_at_a_joint_limit_are_reached_without_overshoot(planner):
    """A path that runs joint 2 onto its 47° stop and back never goes below 47°."""
    q0 = np.array([1.0, 60 * DEG, 180 * DEG, 1.0, 1.0, 1.0])
    j2 = np.concatenate([np.linspace(56, 47, 7), np.linspace(50, 60, 4)]) * DEG
    waypoints = np.tile(q0, (len(j2), 1))
    waypoints[:, 1] = j2
    waypoints[:, 0] += np.linspace(0.05, 0.5, len(j2))
    tr = planner.plan(waypoints, q0)
    assert tr.positions[:, 1].min() >= 47 * DEG - 1e-9
    assert np.all(np.abs(tr.positions[tr.waypoint_index] - waypoints) < 1e-7)


def test_continuous_joint_takes_the_short_way_across_zero(planner):
    """From 350° to 10° joint 1 moves +20° (never −340°), monotonically; the wrapped end equals 10°."""
    q0 = np.array([350 * DEG, 180 * DEG, 180 * DEG, 0.0, 0.0, 0.0])
    waypoints = np.array([[355, 180, 180, 0, 0, 0], [0, 180, 180, 0, 0, 0], [10, 180, 180, 0, 0, 0]]) * DEG
    tr = planner.plan(waypoints, q0)
    travel = tr.positions[:, 0] - q0[0]
    assert travel[-1] == pytest.approx(20 * DEG, abs=1e-9)
    assert np.all(np.diff(tr.positions[:, 0]) >= -1e-12)
    assert np.mod(tr.positions[-1, 0], 2 * np.pi) == pytest.approx(10 * DEG, abs=1e-9)


@pytest.fixture(scope="module")
def wound_planner() -> TrajectoryPlanner:
    """The planner on the Jaco2 model's own limits: continuous joints wind at most ±2π (the actuators' range)."""
    limits = jaco2_limits()
    assert limits.winding_rad == pytest.approx(2 * np.pi, abs=1e-6)
    return TrajectoryPlanner(limits)


def test_a_continuous_joint_goes_the_long_way_when_the_short_one_would_wind_it_past_two_pi(wound_planner):
    """Joint 1 from 275° via 80° to 90°: the short way (+165°) would end at 450° > 360°, so it turns −195°
    instead and stays inside ±2π."""
    q0 = np.array([275 * DEG, 180 * DEG, 180 * DEG, 0.0, 0.0, 0.0])
    waypoints = np.array([[80, 180, 180, 0, 0, 0], [90, 180, 180, 0, 0, 0]]) * DEG
    tr = wound_planner.plan(waypoints, q0)
    assert tr.positions[-1, 0] == pytest.approx(90 * DEG, abs=1e-9)
    assert np.abs(tr.positions[:, 0]).max() <= 2 * np.pi + 1e-9
    short = TrajectoryPlanner(SPEC_LIMITS).plan(waypoints, q0)  # unbounded winding: the short way
    assert short.positions[-1, 0] == pytest.approx(450 * DEG, abs=1e-9)


def test_a_continuous_joint_that_fits_keeps_the_short_way(wound_planner):
    """Joint 4 from 10° to 350° turns −20° (ending at −10°, inside ±2π), never +340°."""
    q0 = np.array([0.0, 180 * DEG, 180 * DEG, 10 * DEG, 0.0, 0.0])
    tr = wound_planner.plan(np.array([[0, 180, 180, 350, 0, 0]]) * DEG, q0)
    assert tr.positions[-1, 3] == pytest.approx(-10 * DEG, abs=1e-9)
    assert np.all(np.diff(tr.positions[:, 3]) <= 1e-12)


def test_waypoints_sweeping_more_than_the_winding_range_or_a_wound_state_are_refused(wound_planner):
    """Joint 1 swept over 4.3π cannot fit in ±2π ('position_limit'); a measured joint 1 at 7 rad is refused ('state')."""
    q0 = np.array([0.0, 180 * DEG, 180 * DEG, 0.0, 0.0, 0.0])
    sweep = np.tile(q0, (30, 1))
    sweep[:, 0] = np.linspace(0.1, 4.3 * np.pi, 30)  # 0.46 rad per waypoint, sent wrapped to [0, 2π)
    with pytest.raises(WaypointError) as sweep_error:
        wound_planner.plan(np.mod(sweep, 2 * np.pi), q0)
    assert sweep_error.value.reason == "position_limit" and sweep_error.value.joint == "joint_1"
    with pytest.raises(WaypointError) as state_error:
        wound_planner.plan(q0[None, :], np.array([7.0, 180 * DEG, 180 * DEG, 0.0, 0.0, 0.0]))
    assert state_error.value.reason == "state" and "joint_1" in str(state_error.value)


def test_repeated_waypoints_are_passed_at_the_same_sample(planner):
    """A waypoint sent twice in a row maps to one sample, and the motion still ends on the last one."""
    waypoints, q0, _ = random_case(7, n=6)
    doubled = np.repeat(waypoints, 2, axis=0)
    tr = planner.plan(doubled, q0)
    assert np.all(tr.waypoint_index[0::2] == tr.waypoint_index[1::2])
    assert wrap_error(tr.positions[tr.waypoint_index], doubled).max() < 1e-7


def test_waypoint_at_rest_on_the_current_state_gives_a_single_held_sample(planner):
    """Asking to go where the arm already rests plans one sample: the current position, velocity zero."""
    q0 = np.array([1.0, 2.0, 3.0, 1.0, 1.0, 1.0])
    tr = planner.plan(q0[None, :], q0)
    assert len(tr.times_s) == 1 and tr.duration_s == 0.0
    np.testing.assert_array_equal(tr.positions[0], q0)
    np.testing.assert_array_equal(tr.velocities[0], 0.0)


def test_moving_arm_sent_to_its_own_position_stops_and_returns(planner):
    """Moving at 20°/s on joint 1, a single waypoint at the current position: start at that speed, end there at rest."""
    q0 = np.array([1.0, 2.0, 3.0, 1.0, 1.0, 1.0])
    v0 = np.array([20 * DEG, 0, 0, 0, 0, 0])
    tr = planner.plan(q0[None, :], q0, v0)
    np.testing.assert_allclose(tr.velocities[0], v0, atol=1e-12)
    np.testing.assert_allclose(tr.positions[-1], q0, atol=1e-9)
    assert np.all(np.abs(tr.velocities) <= SPEC_LIMITS.velocity + TOL)


def test_faster_than_allowed_measured_speed_is_braked_into_the_limits(planner):
    """A measured joint 4 speed 10 % above its limit is brought within the limit, and the plan stays consistent."""
    q0 = np.array([1.0, 2.0, 3.0, 1.0, 1.0, 1.0])
    v0 = np.array([0, 0, 0, 1.1 * SPEC_LIMITS.velocity[3], 0, 0])
    waypoints = q0 + np.outer(np.arange(1, 6), [0.05, 0.05, 0.05, 0.1, 0.05, 0.05])
    tr = planner.plan(waypoints, q0, v0)
    np.testing.assert_allclose(tr.velocities[0], v0, atol=1e-12)
    assert np.all(np.abs(tr.velocities[100:]) <= SPEC_LIMITS.velocity + TOL)
    slope = np.diff(tr.positions, axis=0) / DT
    assert np.all(np.abs(slope - 0.5 * (tr.velocities[1:] + tr.velocities[:-1])) <= 1e-4)
    assert np.all(np.abs(tr.positions[tr.waypoint_index] - waypoints) < 1e-7)


def test_planner_refuses_bad_waypoints_with_a_typed_reason(planner):
    """A NaN, a 5-column row and a joint-2 angle below 47° each raise WaypointError naming why."""
    q0 = np.array([1.0, 2.0, 3.0, 1.0, 1.0, 1.0])
    bad_nan = np.array([[1.0, 2.0, np.nan, 1.0, 1.0, 1.0]])
    with pytest.raises(WaypointError) as nan_error:
        planner.plan(bad_nan, q0)
    assert nan_error.value.reason == "non_finite" and nan_error.value.joint == "joint_3"
    with pytest.raises(WaypointError) as shape_error:
        planner.plan(np.ones((3, 5)), q0)
    assert shape_error.value.reason == "shape"
    with pytest.raises(WaypointError) as limit_error:
        planner.plan(np.array([[1.0, 40 * DEG, 3.0, 1.0, 1.0, 1.0]]), q0)
    assert limit_error.value.reason == "position_limit" and limit_error.value.joint == "joint_2"


def test_slower_settings_give_longer_but_still_valid_trajectories():
    """Halving the pass-through spline's speed fraction (Ruckig sections) makes the same reach last longer
    and still hit every waypoint; with the spline sections, limits slowed by 2 in time (speed / 2,
    acceleration / 4, jerk / 8) make it last about twice as long."""
    waypoints, q0, _ = random_case(11)
    fast = plan_trajectory(waypoints, q0, limits=SPEC_LIMITS, settings=PlannerSettings(sections="ruckig"))
    slow = plan_trajectory(waypoints, q0, limits=SPEC_LIMITS, settings=PlannerSettings(sections="ruckig", velocity_fraction=0.4))
    assert slow.duration_s > fast.duration_s
    assert wrap_error(slow.positions[slow.waypoint_index], waypoints).max() < 1e-7
    half = dataclasses.replace(SPEC_LIMITS, velocity=SPEC_LIMITS.velocity / 2, acceleration=SPEC_LIMITS.acceleration / 4,
                               jerk=SPEC_LIMITS.jerk / 8)
    spline = plan_trajectory(waypoints, q0, limits=SPEC_LIMITS)
    slow_spline = plan_trajectory(waypoints, q0, limits=half)
    assert 1.8 * spline.duration_s < slow_spline.duration_s < 2.2 * spline.duration_s
    assert np.all(np.abs(slow_spline.velocities) <= half.velocity + TOL)
    assert wrap_error(slow_spline.positions[slow_spline.waypoint_index], waypoints).max() < 1e-7


def test_spline_sections_plan_nearly_every_set_and_take_no_longer_than_ruckig_sections():
    """The default (spline interior, Ruckig ends) serves ≥ 98 % of the seeded sets without falling back to
    Ruckig throughout, and its trajectories last at most 2 % longer (median) than Ruckig's
    time-optimal sections between the fractional pass-through states."""
    spline, ruckig_only = TrajectoryPlanner(SPEC_LIMITS), TrajectoryPlanner(SPEC_LIMITS, PlannerSettings(sections="ruckig"))
    ratios = []
    for seed in SEEDS:
        case = random_case(seed)
        ratios.append(spline.plan(*case).duration_s / ruckig_only.plan(*case).duration_s)
    assert spline.plans == len(SEEDS) and spline.fallbacks <= 0.02 * len(SEEDS)
    assert ruckig_only.fallbacks == 0
    assert np.median(ratios) <= 1.02


def _solves(points: np.ndarray, v0: np.ndarray, power: float) -> int:
    """Spline solves spline_sections needs for `points` (9: more than the default cap of 8)."""
    from services.trajectory_planning.planner import spline_sections

    for cap in range(1, 9):
        if spline_sections(points, v0, SPEC_LIMITS, PlannerSettings(spline_iterations=cap, spline_restretch_power=power)) is not None:
            return cap
    return 9


def test_restretching_by_the_squared_ratio_takes_fewer_solves_and_barely_longer_trajectories():
    """PlannerSettings.spline_restretch_power 2 against the plain ratio (1) on the seeded sets: fewer
    spline solves on average, none over 5 (the plain ratio needs up to 7 or fails to converge), and
    trajectories at most 1.5 % longer (0.2 % at the median)."""
    from services.trajectory_planning.validate import validated_path

    plain, squared = (TrajectoryPlanner(SPEC_LIMITS, PlannerSettings(spline_restretch_power=p)) for p in (1.0, 2.0))
    solves = {1.0: [], 2.0: []}
    ratios = []
    for seed in range(300):
        waypoints, q0, v0 = random_case(seed)
        path, step = validated_path(waypoints, q0, SPEC_LIMITS, squared.validation)
        points, _ = squared._merge_duplicates(path, step, v0)
        for power in solves:
            solves[power].append(_solves(points, v0, power))
        ratios.append(squared.plan(waypoints, q0, v0).duration_s / plain.plan(waypoints, q0, v0).duration_s)
    assert np.mean(solves[2.0]) < np.mean(solves[1.0]) - 0.05, (np.mean(solves[2.0]), np.mean(solves[1.0]))
    assert max(solves[2.0]) <= 5 < max(solves[1.0]), (max(solves[2.0]), max(solves[1.0]))
    assert np.median(ratios) <= 1.002 and max(ratios) <= 1.015, (np.median(ratios), max(ratios))
    assert min(ratios) >= 0.999, "overshooting only lengthens sections"


def test_a_spline_section_that_would_cross_a_position_limit_falls_back_to_ruckig_sections():
    """Joint 2 dropping fast onto 47.1° and creeping on beside its 47° limit: the spline through those
    waypoints (within every other limit) dips to 46.93°, so the plan is made with Ruckig sections,
    which stay within the limit, and counted."""
    planner = TrajectoryPlanner(SPEC_LIMITS)
    q0 = np.array([1.0, 52.0 * DEG, 3.0, 1.0, 1.0, 1.0])
    waypoints = np.tile(q0, (8, 1))
    waypoints[:, 1] = np.array([56.0, 47.1, 47.3, 47.3, 56.0, 47.1, 47.3, 50.0]) * DEG
    tr = planner.plan(waypoints, q0)
    assert planner.fallbacks == 1
    assert tr.positions[:, 1].min() >= 47 * DEG - 1e-9
    assert np.all(np.abs(tr.positions[tr.waypoint_index] - waypoints) < 1e-7)


def test_trajectory_planning_core_imports_no_torch():
    """The control-host modules import without pulling in torch (nor zenoh)."""
    code = (
        "import sys\n"
        "import services.trajectory_planning.limits, services.trajectory_planning.validate\n"
        "import services.trajectory_planning.planner, services.trajectory_planning.streamer\n"
        "bad = [m for m in ('torch', 'zenoh') if m in sys.modules]\n"
        "sys.exit(f'imported {bad}' if bad else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr + result.stdout
