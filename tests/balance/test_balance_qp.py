"""The whole-body balance QP (seed 2 eqs. 34-36 with a floating base): kinematics, constraints, back ends, failure path."""

from __future__ import annotations

import numpy as np
import pytest

from services.balance_control.controller import BalanceController, BalanceSettings
from services.balance_control.footsteps import WalkCommand
from services.balance_control.qp import Problem, QpSettings, WholeBodyQp, relax, rotation_error
from services.balance_control.solver import SOLVERS
from services.balance_control.support import polygon_from_points
from services.balance_control.transitions import TransitionSettings
from shared.errors import SolverError
from shared.robots.nao import ACTUATED_JOINTS, NAO_JOINTS, joint_limits, stand_pose


def controller_problem(targets: dict[str, float], periods: int = 1) -> tuple[BalanceController, Problem]:
    """A controller stepped `periods` times toward targets; returns it and the last Problem it built."""
    ctrl = BalanceController()
    for _ in range(periods):
        ctrl.step(targets, "double")
    return ctrl, ctrl.last_problem


def test_com_and_foot_jacobians_predict_the_motion_integrate_makes() -> None:
    """J v dt matches the finite change of CoM and sole position after mj_integratePos (base twist included)."""
    ctrl = BalanceController()
    ctrl.reset()
    qp = ctrl.qp
    rng = np.random.default_rng(3)
    v = rng.normal(scale=0.2, size=qp.nv)
    site = ctrl.feet.site["left"]
    com0, foot0 = qp.com(), qp.data.site_xpos[site].copy()
    jcom, jfoot = qp.com_jacobian(), qp.site_jacobian(site)
    h = 1e-3
    qpos = qp.data.qpos.copy()
    qp.settings = QpSettings(dt_s=h)
    qp.integrate(v)
    np.testing.assert_allclose(qp.com() - com0, jcom @ v * h, atol=1e-6)
    np.testing.assert_allclose(qp.data.site_xpos[site] - foot0, jfoot[:3] @ v * h, atol=1e-6)
    qp.set_qpos(qpos)


def test_without_active_constraints_the_qp_returns_the_target_rates() -> None:
    """A small arm target: the arm joints' rates equal theta_dot_T = gain (Theta_T - Theta_S) / dt."""
    st = stand_pose()
    targets = {**st, "LElbowRoll": st["LElbowRoll"] - 0.01, "RShoulderPitch": st["RShoulderPitch"] + 0.01}
    ctrl = BalanceController()
    out = ctrl.step(targets, "double")
    idx = [list(out.names).index(n) for n in ("LElbowRoll", "RShoulderPitch")]
    expected = ctrl.settings.target_gain * np.array([-0.01, 0.01]) / ctrl.settings.dt_s
    np.testing.assert_allclose(out.velocities[idx], expected, rtol=1e-3)


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_back_end_satisfies_feet_polygon_and_limit_constraints_on_a_pushing_target(solver: str) -> None:
    """Ankles pitched back push the CoM forward onto the shrunk polygon's edge; each solution meets every row."""
    st = stand_pose()
    targets = {**st, "LAnklePitch": st["LAnklePitch"] - 0.6, "RAnklePitch": st["RAnklePitch"] - 0.6}
    ctrl, problem = controller_problem(targets, periods=320)
    qp = WholeBodyQp(ctrl.model, QpSettings(solver=solver))
    v = qp.solve(problem).v
    assert np.abs(problem.A @ v - problem.b).max() < 1e-6
    slack = problem.G @ v - problem.h
    assert slack.max() < 1e-4
    polygon = problem.soft.G @ v - problem.soft.h  # the soft CoM-polygon rows hold without giving
    assert polygon.max() < 1e-4
    assert polygon.max() > -1e-3, "a CoM polygon row should be active (the target pushes past the edge)"
    joints = qp.dof
    assert (v[joints] - problem.ub[joints]).max() < 1e-4 and (problem.lb[joints] - v[joints]).max() < 1e-4
    exact = WholeBodyQp(ctrl.model, QpSettings(solver="daqp")).solve(problem).v

    def cost(x: np.ndarray) -> float:
        return 0.5 * x @ problem.P @ x + problem.q @ x

    assert cost(v) <= cost(exact) + 1e-3 * max(1.0, abs(cost(exact)))


def test_stable_pose_stays_inside_the_joint_limits_for_targets_beyond_them() -> None:
    lim = joint_limits()
    targets = {n: (hi + 1.0 if i % 2 else lo - 1.0) for i, (n, (lo, hi)) in enumerate(lim.items())
               if not n.endswith("Hand") and "Hip" not in n and "Knee" not in n and "Ankle" not in n}
    ctrl, _ = controller_problem(targets, periods=150)
    q = ctrl.stable_pose
    lo = np.array([lim[n][0] for n in NAO_JOINTS])
    hi = np.array([lim[n][1] for n in NAO_JOINTS])
    assert np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6)
    moved = [n for n in targets if abs(q[NAO_JOINTS.index(n)] - stand_pose()[n]) > 0.2]
    assert len(moved) >= len(targets) // 2, "the arms should have gone most of the way to their limits"


@pytest.mark.parametrize("solver", SOLVERS)
def test_an_infeasible_problem_raises_solver_error_carrying_the_problem(solver: str) -> None:
    ctrl, problem = controller_problem({}, periods=1)
    row = problem.G[0:1]
    # G v <= -1 and -G v <= -1 cannot both hold
    bad = Problem(problem.P, problem.q, np.vstack([problem.G, row, -row]),
                  np.concatenate([problem.h, [-1.0, -1.0]]), problem.A, problem.b, problem.lb, problem.ub)
    qp = WholeBodyQp(ctrl.model, QpSettings(solver=solver))
    with pytest.raises(SolverError) as info:
        qp.solve(bad)
    assert info.value.problem is bad
    assert "no solution" in str(info.value)


def test_controller_holds_the_last_stable_pose_on_solver_failure_and_recovers() -> None:
    """A fixed foot's reference 5 cm above where the foot is asks it to move at 2.5 m/s within one
    period (the correction uncapped), beyond the leg joints' speed bounds: the feet rows and the bounds cannot both hold, every
    period is infeasible and held (relax_failed_qp off: the seed's rule); with the reference back in
    place the QP solves again."""
    ctrl = BalanceController(BalanceSettings(relax_failed_qp=False, **UNCAPPED))
    ctrl.step({}, "double")
    act = [NAO_JOINTS.index(n) for n in ACTUATED_JOINTS]
    prev = ctrl.stable_pose[act]
    good = ctrl.refs["left"]
    ctrl.refs["left"] = good._replace(position=good.position + np.array([0.0, 0.0, 0.05]))
    for _ in range(20):
        out = ctrl.step({"LShoulderPitch": 0.5}, "double")
        assert out.diagnostics.held and out.diagnostics.qp_status == "failed"
        assert np.array_equal(out.stable, prev), "a failed period must hold the last stable pose"
        assert np.all(out.velocities == 0)
    assert isinstance(ctrl.last_error, SolverError) and isinstance(ctrl.last_error.problem, Problem)
    assert "infeasible" in out.diagnostics.error
    ctrl.refs["left"] = good
    out = ctrl.step({"LShoulderPitch": 0.5}, "double")
    assert not out.diagnostics.held
    assert not np.array_equal(out.stable, prev)


UNCAPPED = {"foot_speed_max": 1e3, "foot_rate_max": 1e3}
"""The support feet's drift correction not capped (BalanceSettings.foot_speed_max / foot_rate_max):
how these tests make a problem without a solution, to exercise what follows a failed QP."""


def _foot_off_flat(settings: BalanceSettings = BalanceSettings(**UNCAPPED)) -> BalanceController:
    """A controller standing in double support whose QP model's left ankle roll has been turned
    0.4 rad (the left sole off flat, 18 mm from its pinned pose, as a quick touch-down can leave it):
    closing that at foot_gain in one period (uncapped) asks ~20 rad/s of the ankle, beyond every bound."""
    ctrl = BalanceController(settings)
    ctrl.step({}, "double")
    qp = ctrl.qp
    qp.data.qpos[qp.qadr[NAO_JOINTS.index("LAnkleRoll")]] = 0.4
    qp.forward()
    return ctrl


def test_a_relaxed_problem_makes_the_largest_share_of_the_feet_correction_the_bounds_allow() -> None:
    """qp.relax: A v = alpha b with alpha in [0, 1] as near 1 as the bounds let it be; the joints'
    bounds and the equality directions hold exactly. alpha is (nearly) the largest share: the
    problem with its right-hand side cut to 0.8 alpha solves, cut to 1.25 alpha it still fails."""
    ctrl = _foot_off_flat(BalanceSettings(relax_failed_qp=False, **UNCAPPED))
    assert ctrl.step({}, "double").diagnostics.held
    problem, qp = ctrl.last_problem, ctrl.qp
    with pytest.raises(SolverError):
        qp.solve(problem)
    sol = qp.solve(relax(problem), hard_first=False)
    alpha = float(sol.slack[0])
    assert 0.05 < alpha < 0.95, alpha
    np.testing.assert_allclose(problem.A @ sol.v, alpha * problem.b, atol=2e-4)
    dof = qp.dof
    assert np.all(sol.v[dof] >= problem.lb[dof] - 1e-4) and np.all(sol.v[dof] <= problem.ub[dof] + 1e-4)
    qp.solve(problem._replace(b=0.8 * alpha * problem.b))
    with pytest.raises(SolverError):
        qp.solve(problem._replace(b=1.25 * alpha * problem.b))
    for solver in SOLVERS[1:]:  # the qpsolvers back ends solve the same relaxed problem
        other = WholeBodyQp(ctrl.model, QpSettings(solver=solver))
        assert abs(float(other.solve(relax(problem)).slack[0]) - alpha) < 1e-3, solver


def test_a_foot_the_joints_cannot_flatten_in_one_period_is_brought_back_by_the_relaxed_qp_not_held() -> None:
    """relax_failed_qp (default): where the hold rule leaves the same infeasible problem every period
    (the model does not move), the relaxed problem turns the foot back flat onto its pinned pose
    within 20 periods (10 at a fraction alpha < 1 of the correction, then as posed again), the
    other foot within 1 mm of where it was; held never."""
    held = _foot_off_flat(BalanceSettings(relax_failed_qp=False, **UNCAPPED))
    assert all(held.step({}, "double").diagnostics.held for _ in range(30)), "the hold rule never gets out"
    ctrl = _foot_off_flat()
    d = ctrl.qp.data
    right = ctrl.feet.pose(d, "right").position.copy()
    alphas, drift = [], 0.0
    for _ in range(30):
        diag = ctrl.step({}, "double").diagnostics
        assert not diag.held
        alphas.append(diag.correction)
        drift = max(drift, float(np.linalg.norm(ctrl.feet.pose(d, "right").position - right)))
    relaxed = [a for a in alphas if a < 1.0]
    assert 3 <= len(relaxed) <= 20 and alphas[:len(relaxed)] == relaxed, alphas
    assert all(0 < a < 1 for a in relaxed) and alphas[-1] == 1.0
    assert "infeasible" in (ctrl.last_error and str(ctrl.last_error))
    left, ref = ctrl.feet.pose(d, "left"), ctrl.refs["left"]
    assert np.linalg.norm(rotation_error(left.rotation, ref.rotation)) < 1e-3
    assert np.linalg.norm(left.position - ref.position) < 1e-4
    assert drift < 1e-3, f"the other foot moved {drift * 1e3:.2f} mm"


def test_a_support_foots_drift_correction_is_capped_so_a_foot_far_off_its_pose_is_brought_back_as_posed() -> None:
    """BalanceSettings.foot_speed_max / foot_rate_max (default): the same foot 0.4 rad off flat is
    turned back at no more than foot_rate_max, every period solved as posed (no failure, nothing
    relaxed), and ends flat on its pinned pose."""
    ctrl = _foot_off_flat(BalanceSettings())
    d, cap = ctrl.qp.data, ctrl.settings.foot_rate_max * ctrl.settings.dt_s
    errors = []
    for _ in range(250):
        diag = ctrl.step({}, "double").diagnostics
        assert diag.error is None and diag.correction == 1.0, diag.qp_status
        left, ref = ctrl.feet.pose(d, "left"), ctrl.refs["left"]
        errors.append(float(np.linalg.norm(rotation_error(left.rotation, ref.rotation))))
    steps = -np.diff(errors)
    assert steps.max() <= 1.05 * cap, f"turned {steps.max():.4f} rad in a period, cap {cap:.4f}"
    assert errors[0] > 0.35 and errors[-1] < 1e-3, (errors[0], errors[-1])


def _hardened(problem: Problem) -> Problem:
    """The same problem with its soft rows as hard rows (the formulation before the slacks)."""
    return Problem(problem.P, problem.q, np.vstack([problem.G, problem.soft.G]),
                   np.concatenate([problem.h, problem.soft.h]), problem.A, problem.b, problem.lb, problem.ub)


def test_a_com_outside_the_shrunk_polygon_is_moved_back_in_where_hard_polygon_rows_are_infeasible() -> None:
    """Feet turned out (HipYawPitch -0.25: 10 degrees each) and the CoM leaned out past all three
    front edges of the shrunk hull (a controller with a grown polygon put it there). Moving back in
    through three edges 10 degrees apart at com_speed needs a forward CoM speed beyond max_com_speed,
    so the hard rows are infeasible on every back end; with soft rows the controller solves every
    period and the CoM moves inward (at the speed cap) while the targets keep leaning forward."""
    st = stand_pose()
    start = {**st, "LHipYawPitch": -0.25, "RHipYawPitch": -0.25}
    lean = {**start, "LAnklePitch": st["LAnklePitch"] - 1.0, "RAnklePitch": st["RAnklePitch"] - 1.0}
    pusher = BalanceController(BalanceSettings(transitions=TransitionSettings(margin_double_m=-0.1)))
    pusher.reset(start)
    for _ in range(600):
        assert not pusher.step(lean, "double").diagnostics.held
    ctrl = BalanceController()
    d = pusher.qp.data
    ctrl.reset(dict(zip(NAO_JOINTS, pusher.qp.joints)), d.qpos[:3].copy(), d.qpos[3:7].copy())
    margin = TransitionSettings().margin_double_m

    def inside() -> float:
        return ctrl.feet.polygon(ctrl.qp.data, ("left", "right")).shrunk(margin).distance_inside(ctrl.qp.com())

    before = inside()
    sh = ctrl.feet.polygon(ctrl.qp.data, ("left", "right")).shrunk(margin)
    outside = sh.normals @ ctrl.qp.com()[:2] - sh.offsets
    assert before < -0.02 and (outside > 0).sum() >= 3, "the CoM should start outside three edges"
    out = ctrl.step(lean, "double")
    assert not out.diagnostics.held and "soft rows relaxed" in out.diagnostics.qp_status
    for solver in SOLVERS:
        with pytest.raises(SolverError, match="no solution"):
            WholeBodyQp(ctrl.model, QpSettings(solver=solver)).solve(_hardened(ctrl.last_problem))
    for _ in range(99):
        out = ctrl.step(lean, "double")
        assert not out.diagnostics.held
    after = inside()
    assert after > before + 0.02, f"the CoM should move inward (from {before:.4f} m, now {after:.4f} m)"
    speed = ctrl.settings.max_com_speed
    assert after - before < 100 * ctrl.settings.dt_s * speed * np.sqrt(2) + 1e-3, "no faster than the speed cap"


def test_shrunk_polygon_distance_is_signed_and_moves_each_edge_in_by_the_margin() -> None:
    square = polygon_from_points(np.array([[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]], dtype=float))
    assert square.distance_inside(np.array([0.05, 0.05])) == pytest.approx(0.05)
    assert square.distance_inside(np.array([0.13, 0.05])) == pytest.approx(-0.03)
    assert square.shrunk(0.02).distance_inside(np.array([0.05, 0.05])) == pytest.approx(0.03)
    assert square.shrunk(0.02).distance_inside(np.array([0.01, 0.05])) == pytest.approx(-0.01)


def test_inequality_rows_of_the_controller_bound_the_com_speed_toward_the_edge() -> None:
    """The polygon rows allow the CoM to approach an edge at distance / polygon_time_s at most."""
    ctrl, problem = controller_problem({}, periods=1)
    poly = ctrl.feet.polygon(ctrl.qp.data, ("left", "right")).shrunk(TransitionSettings().margin_double_m)
    com = ctrl.qp.com()
    dist = poly.offsets - poly.normals @ com[:2]
    rows = problem.soft.G[:len(dist)]  # the soft rows (hard: 4 CoM-speed rows and the clearance row)
    np.testing.assert_allclose(rows, poly.normals @ ctrl.qp.com_jacobian()[:2], atol=1e-12)
    np.testing.assert_allclose(problem.soft.h[:len(dist)], dist / ctrl.settings.polygon_time_s, atol=1e-12)
    assert problem.G.shape[0] == 5 and problem.soft.G.shape[0] == 8


def test_soft_rows_leave_a_feasible_problem_unchanged() -> None:
    """Where the hard rows can hold, the soft formulation gives the same solution with zero slack."""
    st = stand_pose()
    ctrl, problem = controller_problem({**st, "LAnklePitch": st["LAnklePitch"] - 0.6,
                                        "RAnklePitch": st["RAnklePitch"] - 0.6}, periods=320)
    sol = WholeBodyQp(ctrl.model, QpSettings(solver="daqp")).solve(problem)
    hard = WholeBodyQp(ctrl.model, QpSettings(solver="daqp")).solve(_hardened(problem))
    assert sol.slack.shape == (8,) and sol.slack.max() < 1e-6
    np.testing.assert_allclose(sol.v, hard.v, atol=1e-5)


def test_support_polygon_is_the_convex_hull_as_qhull_gives_it_and_refuses_a_degenerate_one():
    """polygon_from_points (shared.geometry's monotone chain) gives the half-planes scipy's ConvexHull
    gives, counter-clockwise; collinear or repeated points span no area and are refused."""
    from scipy.spatial import ConvexHull

    from shared.errors import ModelError

    rng = np.random.default_rng(3)
    for _ in range(300):
        points = rng.normal(0.0, 0.05, (int(rng.integers(3, 9)), 2))
        poly, hull = polygon_from_points(points), ConvexHull(points)
        assert len(poly.offsets) == len(hull.vertices)
        probes = rng.normal(0.0, 0.06, (50, 2))
        ours = np.min(poly.offsets[None, :] - probes @ poly.normals.T, axis=1)
        theirs = np.min(-hull.equations[None, :, 2] - probes @ hull.equations[:, :2].T, axis=1)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)
        x, y = poly.vertices.T
        assert np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0, "counter-clockwise"
    with pytest.raises(ModelError, match="spans no area"):
        polygon_from_points(np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0.1, 0.0]]))


def _one_leg_lean(settings: BalanceSettings, periods: int = 600) -> tuple[BalanceController, float, float]:
    """Stand on the right leg, then a target that leans the robot forward (stance ankle pitched back,
    hips bent, arms ahead); the QP model CoM's ground point relative to the stance ankle (the right
    sole site) along the foot's x and y [m] at the end."""
    ctrl = BalanceController(settings)
    st = stand_pose()
    for _ in range(250):
        ctrl.step(st, "right")
    assert ctrl.machine.phase.value == "single"
    lean = {**st, "RAnklePitch": st["RAnklePitch"] - 0.5, "RHipPitch": st["RHipPitch"] - 0.5,
            "LShoulderPitch": -1.0, "RShoulderPitch": -1.0}
    for _ in range(periods):
        ctrl.step(lean, "right")
    foot = ctrl.feet.pose(ctrl.qp.data, "right")
    rel = foot.rotation.T @ (ctrl.qp.com() - foot.position)
    return ctrl, float(rel[0]), float(rel[1])


def test_on_one_leg_the_com_stays_within_the_stance_ankles_torque_reach():
    """The sole reaches 105 mm ahead of the ankle, the ankle pitch servo holds the robot's weight only
    ~58 mm ahead: leaning forward on one leg, the model CoM stops at ankle_torque_share of that."""
    ctrl, ahead, side = _one_leg_lean(BalanceSettings())
    reach_x, reach_y = ctrl._ankle_reach["right"]
    share = ctrl.settings.ankle_torque_share
    tau = ctrl.model.actuator("RAnklePitch").forcerange[1]
    assert reach_x == pytest.approx(share * tau / (ctrl.model.body_mass.sum() * 9.81), rel=1e-3)
    assert 0.8 * reach_x < ahead <= reach_x + 0.001  # pressed against the bound, not past it
    assert abs(side) <= reach_y + 0.001
    _, unbounded, _ = _one_leg_lean(BalanceSettings(ankle_torque_share=None))
    assert unbounded > reach_x + 0.01  # the sole alone lets it go on forward


def test_after_a_foot_is_set_down_the_robot_stands_on_both_before_shifting_again():
    """A person's single supports back to back (a slow walk): the robot set one foot down and shifted onto
    it at once, still rocking, and fell; now it stands landed_settle_s on both feet first."""
    ctrl = BalanceController()
    st = stand_pose()
    phases = []
    for k in range(900):
        mode = "right" if k < 300 else "left"  # on the right leg, then at once the left: through double support
        phases.append(ctrl.step(st, mode).diagnostics.phase)
    assert "single" in phases[:300]
    landed = next(k for k in range(300, 900) if phases[k] == "double")
    shifted = next(k for k in range(landed, 900) if phases[k] == "shift")
    settle = ctrl.settings.transitions.landed_settle_s
    stood = (shifted - landed) * ctrl.settings.dt_s
    assert stood >= 0.25 and stood == pytest.approx(settle, abs=0.015)  # with 0 it shifted in the period it landed
    assert "single" in phases[shifted:]  # and then it goes onto the left leg
