"""Velocity-level whole-body balance QP (seed 2 eqs. 34-36, seed 1 eq. 7) over the joint rates and the floating base's twist.

The QP holds its own kinematic model of the robot (one MjData): Jacobians come from MuJoCo
(mj_jacSite, mj_jacSubtreeCom) at that configuration, and the solution is integrated into it with
mj_integratePos, so the stable pose Theta_S is the model's joint configuration.

Formulation, solved once per control period dt (10 ms by default):

* variable v (32): MuJoCo's qvel of the NAO model: the torso's free-joint twist (linear [m/s],
  angular [rad/s], 6) then the 26 joint rates theta_dot [rad/s] (RHipYawPitch included);
* cost: 1/2 sum_j w_j (theta_dot_j - theta_dot_T,j)^2 + 1/2 w_b ||v_base||^2 + tasks, with
  theta_dot_T = target_gain (Theta_T - Theta_S) / dt (eq. 34; w_j = 1, the legs' lower while a
  transition holds them, w_b = base_weight, tiny: the base moves as the feet allow) and weighted
  tasks 1/2 w ||J v - x_dot*||^2: CoM xy toward a target (shift, single support, walking: the ZMP
  preview CoM), CoM height, swing-foot twist, torso heading (walking);
* equalities: each support foot's 6-D sole twist J_foot v = foot_gain e / dt (e: its pose error to
  the fixed, flat reference: zero drift; its linear and angular parts capped at the controller's
  foot_speed_max / foot_rate_max), the swing foot's twist while walking, and
  RHipYawPitch rate = LHipYawPitch rate (one motor) (eq. 35);
* inequalities (eq. 36): CoM xy speed |J_com,xy v| <= max_com_speed (quasi-static motion);
  n_i . J_com,xy v <= max(d_i / polygon_time_s, -com_speed) for each edge i of the current
  mode's support polygon shrunk by its margin (d_i: the CoM ground projection's distance to
  the shrunk edge [m]; 8 rows, a hull of two soles has at most 8 edges; soft rows, SoftRows: each
  may give by a heavily penalised slack, so a CoM already outside cannot make the QP infeasible),
  and a free foot's clearance above the floor in single support;
* bounds: joint rates within velocity_scale x vendor vmax (leg / upper-body scales apart) and a damper toward the position
  limits, (qmin - q) limit_gain / dt <= theta_dot <= (qmax - q) limit_gain / dt; base rate
  bounds max_base_rate.

The default back end (solver.py) eliminates the equalities and solves the rest with a persistent,
warm-started OSQP; a failure raises SolverError with the Problem attached.

When a problem has no solution, :func:`relax` gives the one the controller solves instead (see
BalanceSettings.relax_failed_qp): the equalities' right-hand sides are scaled by one more variable
alpha in [0, 1] (A v = alpha b, alpha as near 1 as the bounds allow) and the hard rows that v = 0
breaks become soft. The equalities hold in direction, only their drift correction (and the swing
foot's planned twist) is cut to the fraction the joints can give, so a support foot is never let
slide; v = 0, alpha = 0 satisfies it wherever the joints are inside their limits, so it is solvable
where holding the pose is. Why: a held pose leaves the QP model where it was, so the same problem
came back every period and stayed infeasible until the mode changed (scripts/bench_qp_failures.py,
before the feet's drift correction was capped: 9-122 periods held a run; relaxed, 1-3 periods; in
one case examined a foot had been set down 0.013 rad off flat with its ankle roll at the limit).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from services.balance_control.solver import SOLVERS, OsqpBackend, solve_qpsolvers, timed
from shared.errors import ModelError
from shared.robots.nao import NAO_JOINTS, joint_limits, velocity_limits


class SoftRows(NamedTuple):
    """Inequality rows G v <= h + s with a slack s >= 0 per row, penalised in the cost by
    linear * sum(s) + 1/2 quadratic * ||s||^2 (an exact penalty: s = 0 whenever the rows can hold
    together with the hard ones and the linear weight exceeds their multipliers)."""

    G: np.ndarray
    h: np.ndarray
    linear: float
    quadratic: float


class Problem(NamedTuple):
    """min 1/2 x'Px + q'x  s.t.  Gx <= h, Ax = b, lb <= x <= ub (x = qvel: base twist, then joint rates),
    plus optional soft rows (SoftRows: G_s x <= h_s + s, s >= 0 penalised; the back ends add s)."""

    P: np.ndarray
    q: np.ndarray
    G: np.ndarray | None
    h: np.ndarray | None
    A: np.ndarray | None
    b: np.ndarray | None
    lb: np.ndarray
    ub: np.ndarray
    soft: SoftRows | None = None


def save_problem(path, problem: Problem, **extra: np.ndarray | str | float) -> None:
    """Write ``problem`` (and any ``extra`` arrays or scalars, e.g. the QP model's qpos and the error)
    to an ``.npz`` file that ``load_problem`` reads back; None parts are left out."""
    arrays = {k: v for k, v in problem._asdict().items() if k != "soft" and v is not None}
    if problem.soft is not None:
        arrays |= {"soft_G": problem.soft.G, "soft_h": problem.soft.h,
                   "soft_linear": problem.soft.linear, "soft_quadratic": problem.soft.quadratic}
    np.savez_compressed(path, **arrays, **{f"extra_{k}": v for k, v in extra.items()})


def load_problem(path) -> tuple[Problem, dict[str, np.ndarray]]:
    """The Problem ``save_problem`` wrote, and its extras by name (without the ``extra_`` prefix)."""
    with np.load(path) as f:
        data = {k: f[k] for k in f.files}
    soft = None
    if "soft_G" in data:
        soft = SoftRows(data["soft_G"], data["soft_h"], float(data["soft_linear"]), float(data["soft_quadratic"]))
    problem = Problem(*(data.get(k) for k in ("P", "q", "G", "h", "A", "b", "lb", "ub")), soft=soft)
    return problem, {k[len("extra_"):]: v for k, v in data.items() if k.startswith("extra_")}


RELAX_WEIGHT = 1e4
"""Cost weight of 1/2 (1 - alpha)^2 in a relaxed problem (joint tracking has weight 1: alpha gives
way to the bounds, hardly to the tracking)."""


def relax(problem: Problem, weight: float = RELAX_WEIGHT, soft: tuple[float, float] | None = None) -> Problem:
    """The problem over x = (v, alpha) with A v = alpha b, 0 <= alpha <= 1, 1/2 weight (1 - alpha)^2
    added to the cost, and the hard rows v = 0 breaks (h < 0: e.g. a free foot's clearance below the
    floor) made soft with the problem's slack penalty (or ``soft`` when it has no soft rows).
    Solution.slack of its solve holds (alpha, the soft rows' slacks...)."""
    n = len(problem.q)
    P = np.zeros((n + 1, n + 1))
    P[:n, :n] = problem.P
    P[n, n] = weight
    q = np.append(problem.q, -weight)
    A = None if problem.A is None else np.hstack([problem.A, -problem.b[:, None]])
    b = None if problem.b is None else np.zeros(len(problem.b))
    unit = np.zeros((2, n + 1))
    unit[0, n], unit[1, n] = 1.0, -1.0  # alpha <= 1, -alpha <= 0 (rows: the OSQP back end keeps only the joints' box bounds)
    G, h = [unit], [np.array([1.0, 0.0])]
    soft_G, soft_h = [], []
    if problem.G is not None:
        ok = problem.h >= 0.0
        G.append(np.hstack([problem.G[ok], np.zeros((int(ok.sum()), 1))]))
        h.append(problem.h[ok])
        soft_G.append(np.hstack([problem.G[~ok], np.zeros((int((~ok).sum()), 1))]))
        soft_h.append(problem.h[~ok])
    penalty = (problem.soft.linear, problem.soft.quadratic) if problem.soft is not None else soft
    if problem.soft is not None:
        soft_G.insert(0, np.hstack([problem.soft.G, np.zeros((len(problem.soft.h), 1))]))
        soft_h.insert(0, problem.soft.h)
    rows = np.concatenate(soft_h) if soft_h else np.zeros(0)
    if len(rows) and penalty is None:
        raise ModelError("relax: the problem has hard rows v = 0 breaks and no slack penalty to soften them with")
    sr = SoftRows(np.vstack(soft_G), rows, *penalty) if len(rows) else None
    return Problem(P, q, np.vstack(G), np.concatenate(h), A, b, np.append(problem.lb, 0.0), np.append(problem.ub, 1.0), sr)


class Solution(NamedTuple):
    """A QP solution: the generalised velocity v [m/s, rad/s] in MuJoCo's qvel layout, and the soft
    rows' slacks (empty without soft rows; > 0: how far a soft row had to give)."""

    v: np.ndarray
    status: str
    solve_time_s: float
    slack: np.ndarray = np.zeros(0)


class Task(NamedTuple):
    """A weighted least-squares objective term 1/2 w ||J v - velocity||^2."""

    jacobian: np.ndarray
    velocity: np.ndarray
    weight: float


class Equality(NamedTuple):
    """Rows A v = b."""

    A: np.ndarray
    b: np.ndarray


class Inequality(NamedTuple):
    """Rows G v <= h; soft: (linear, quadratic) slack penalty weights to make them soft rows
    (G v <= h + s, s >= 0, see SoftRows), None: hard."""

    G: np.ndarray
    h: np.ndarray
    soft: tuple[float, float] | None = None


@dataclass(frozen=True)
class QpSettings:
    """Attributes:
    dt_s: control period = integration step [s].
    base_weight: cost weight on the base twist (small: the base moves as the feet constraints need).
    limit_gain: fraction of the distance to a joint limit that one period may cover.
    velocity_scale: fraction of the vendor maximum joint speed allowed.
    leg_velocity_scale / upper_velocity_scale: the same for the leg joints (hips, knees, ankles)
        and for the others (head, arms, hands); None: velocity_scale. Legs 0.6: the gait's swing
        foot needs it (see gait.GaitSettings); upper body 0.4: 0.6 or 0.8 made the arms faster but
        lowered WBF on punch and brought the CoM to or past the polygon edge on kick/dance_a
        (scripts/bench_imitation_inprocess.py, noise seeds 0-2; 0.8 fell on punch).
    limit_margin_rad: joint limits are kept this far inside the model's range [rad].
    knee_min_rad: the knees bend at least this much [rad] (their lower bound, so also the least
        knee target): a straight knee is a singular leg, where the CoM's height and the foot's
        distance no longer move with it. A person standing straight maps to straight knees; on
        them the NAO lost a foot's contact for 90 ms when it straightened, and fell standing on one
        leg (synthetic BVH stand and one-leg stand, README balance-control).
    solver: back end, see solver.SOLVERS ("osqp" by default).
    eps: OSQP absolute and relative tolerance (1e-4 is 1.5x fewer iterations but leaves errors of
        0.1-0.4 rad/s along the QP's low-curvature directions in the flatten phase; 1e-5: < 0.06).
    warm_start: start each solve from the previous solution.
    max_base_speed [m/s] / max_base_rate [rad/s]: box bounds on the base twist (the default
        OSQP path keeps the rate bounds only; the joint bounds bound the base's speed).
    """

    dt_s: float = 0.01
    base_weight: float = 1e-4
    limit_gain: float = 0.5
    velocity_scale: float = 0.4
    leg_velocity_scale: float | None = 0.6
    upper_velocity_scale: float | None = None
    limit_margin_rad: float = 0.005
    knee_min_rad: float = 0.4
    solver: str = "osqp"
    eps: float = 1e-5
    warm_start: bool = True
    max_base_speed: float = 1.0
    max_base_rate: float = 1.0

    def __post_init__(self) -> None:
        scales = [self.velocity_scale] + [x for x in (self.leg_velocity_scale, self.upper_velocity_scale) if x is not None]
        if not (0 < self.dt_s <= 0.05) or not (0 < self.limit_gain <= 1) or not all(0 < x <= 1 for x in scales):
            raise ModelError("QpSettings: need 0 < dt_s <= 0.05 s, 0 < limit_gain <= 1, 0 < velocity scales <= 1")
        if self.solver not in SOLVERS:
            raise ModelError(f"unknown QP solver {self.solver!r}; valid choices: {', '.join(SOLVERS)}")


def rotation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """World-frame rotation vector [rad] taking rotation matrix current to target (exact, via quaternions)."""
    qc, qt, dq = np.empty(4), np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(qc, np.ascontiguousarray(current).reshape(-1))
    mujoco.mju_mat2Quat(qt, np.ascontiguousarray(target).reshape(-1))
    mujoco.mju_subQuat(dq, qt, qc)  # body-frame error of qt relative to qc
    return current @ dq


class WholeBodyQp:
    """The balance QP's kinematic NAO: configuration, Jacobians, problem assembly, OSQP solve, integration."""

    def __init__(self, model: mujoco.MjModel, settings: QpSettings = QpSettings()) -> None:
        self.model, self.settings = model, settings
        self.data = mujoco.MjData(model)
        self.nv = model.nv
        root = model.body("torso").id
        if model.body_jntnum[root] != 1 or model.jnt_type[model.body_jntadr[root]] != mujoco.mjtJoint.mjJNT_FREE:
            raise ModelError("the QP needs the NAO's torso to carry one free joint")
        self.torso = root
        self.base_dof = int(model.jnt_dofadr[model.body_jntadr[root]])
        jid = [model.joint(n).id for n in NAO_JOINTS]
        self.qadr = np.array([model.jnt_qposadr[j] for j in jid])
        self.dof = np.array([model.jnt_dofadr[j] for j in jid])
        lim = joint_limits(model)
        vmax = velocity_limits(model)
        m = settings.limit_margin_rad
        self.qmin = np.array([lim[n][0] for n in NAO_JOINTS]) + m
        self.qmax = np.array([lim[n][1] for n in NAO_JOINTS]) - m
        knees = [NAO_JOINTS.index(n) for n in ("LKneePitch", "RKneePitch")]
        self.qmin[knees] = np.maximum(self.qmin[knees], settings.knee_min_rad)  # out of the straight leg's singularity
        leg = np.array([any(k in n for k in ("Hip", "Knee", "Ankle")) for n in NAO_JOINTS])
        scale = np.where(leg, settings.leg_velocity_scale or settings.velocity_scale,
                         settings.upper_velocity_scale or settings.velocity_scale)
        self.vmax = np.array([vmax[n] for n in NAO_JOINTS]) * scale
        self._hyp = (NAO_JOINTS.index("LHipYawPitch"), NAO_JOINTS.index("RHipYawPitch"))
        self._jp, self._jr = np.zeros((3, self.nv)), np.zeros((3, self.nv))
        self._last: np.ndarray | None = None
        bounded = np.sort(np.concatenate([self.dof, self.base_dof + np.arange(3, 6)]))
        self._osqp = OsqpBackend(settings.eps, bounded=bounded)

    # --- configuration -------------------------------------------------------------------
    def set_qpos(self, qpos: np.ndarray) -> None:
        """Set the model's configuration (33 values) and recompute kinematics."""
        self.data.qpos[:] = qpos
        self.forward()

    def forward(self) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    @property
    def joints(self) -> np.ndarray:
        """Joint angles in NAO_JOINTS order (the stable pose Theta_S) [rad]."""
        return self.data.qpos[self.qadr].copy()

    def com(self) -> np.ndarray:
        return self.data.subtree_com[self.torso].copy()

    def com_jacobian(self) -> np.ndarray:
        """(3, nv) Jacobian of the whole-body CoM."""
        jac = np.zeros((3, self.nv))
        mujoco.mj_jacSubtreeCom(self.model, self.data, jac, self.torso)
        return jac

    def site_jacobian(self, site: int) -> np.ndarray:
        """(6, nv): linear then angular (world frame) velocity of a site."""
        mujoco.mj_jacSite(self.model, self.data, self._jp, self._jr, site)
        return np.vstack([self._jp, self._jr])

    def body_rotation_jacobian(self, body: int) -> np.ndarray:
        mujoco.mj_jacBody(self.model, self.data, self._jp, self._jr, body)
        return self._jr.copy()

    # --- problem -------------------------------------------------------------------------
    def target_rates(self, targets: np.ndarray, gain: float) -> np.ndarray:
        """theta_dot_T = gain (Theta_T - Theta_S) / dt, targets clipped to the limits, rates to vmax."""
        goal = np.clip(targets, self.qmin, self.qmax)
        return np.clip(gain * (goal - self.joints) / self.settings.dt_s, -self.vmax, self.vmax)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds on v: base speed caps, joint speed limits and a velocity damper toward the position limits."""
        s, q = self.settings, self.joints
        lb, ub = np.full(self.nv, -s.max_base_speed), np.full(self.nv, s.max_base_speed)
        b = self.base_dof
        lb[b + 3:b + 6], ub[b + 3:b + 6] = -s.max_base_rate, s.max_base_rate
        lo = np.maximum(-self.vmax, s.limit_gain * (self.qmin - q) / s.dt_s)
        hi = np.minimum(self.vmax, s.limit_gain * (self.qmax - q) / s.dt_s)
        lb[self.dof], ub[self.dof] = np.minimum(lo, self.vmax), np.maximum(hi, -self.vmax)
        return lb, ub

    def coupling(self) -> Equality:
        """RHipYawPitch rate = LHipYawPitch rate (one motor), with drift correction."""
        row = np.zeros((1, self.nv))
        li, ri = self._hyp
        row[0, self.dof[li]], row[0, self.dof[ri]] = -1.0, 1.0
        q = self.joints
        return Equality(row, np.array([(q[li] - q[ri]) / self.settings.dt_s]))

    def build(
        self,
        joint_rates: np.ndarray,
        equalities: list[Equality] = (),
        inequalities: list[Inequality] = (),
        tasks: list[Task] = (),
        joint_weights: np.ndarray | None = None,
    ) -> Problem:
        """Assemble eq. 34-36: min 1/2||theta_dot - theta_dot_T||^2 (+ tasks) s.t. equalities, inequalities, bounds."""
        w = np.full(self.nv, self.settings.base_weight)
        w[self.dof] = 1.0 if joint_weights is None else joint_weights
        vdes = np.zeros(self.nv)
        vdes[self.dof] = joint_rates
        P = np.diag(w)
        q = -w * vdes
        for t in tasks:
            P += t.weight * t.jacobian.T @ t.jacobian
            q -= t.weight * t.jacobian.T @ t.velocity
        eqs = [self.coupling(), *equalities]
        A = np.vstack([e.A for e in eqs])
        b = np.concatenate([e.b for e in eqs])
        hard = [i for i in inequalities if i.soft is None]
        G = np.vstack([i.G for i in hard]) if hard else None
        h = np.concatenate([i.h for i in hard]) if hard else None
        soft = None
        if weak := [i for i in inequalities if i.soft is not None]:
            if len({i.soft for i in weak}) != 1:
                raise ModelError("balance QP: soft inequalities must share one slack penalty (linear, quadratic)")
            soft = SoftRows(np.vstack([i.G for i in weak]), np.concatenate([i.h for i in weak]), *weak[0].soft)
        lb, ub = self.bounds()
        return Problem(P, q, G, h, A, b, lb, ub, soft)

    def solve(self, problem: Problem, solver: str | None = None, warm: bool | None = None,
              hard_first: bool = True) -> Solution:
        """Solve (OSQP on the equality-reduced problem by default), warm-started from the last solution.
        hard_first: the OSQP back end tries the soft rows as hard rows first (False: a problem known
        to need its slacks, such as a relaxed one, is solved with them at once).

        Raises:
            SolverError: no solution or a non-finite one; carries the Problem.
        """
        solver = solver or self.settings.solver
        warm = self.settings.warm_start if warm is None else warm
        init = self._last if (warm and self._last is not None) else None
        if solver == "osqp":
            x, status, elapsed = timed(self._osqp.solve, problem, init, hard_first)
        else:
            x, status, elapsed = timed(solve_qpsolvers, problem, solver, init, self.settings.eps)
        self._last = x.copy()
        return Solution(x[:self.nv].copy(), status, elapsed, x[self.nv:].copy())

    def integrate(self, v: np.ndarray) -> None:
        """Advance the model's configuration by v over one period (mj_integratePos) and update kinematics."""
        mujoco.mj_integratePos(self.model, self.data.qpos, v, self.settings.dt_s)
        self.forward()
