"""Roll a reach policy out in the env's kinematic Jaco2 model: goal check, waypoints Φ, rule checks.

The policy-inference service's core: a goal [m] in the base frame {B} is validated against the
arm's workspace (typed `GoalRejected` with a reason code), then the policy (any callable
obs dict → action, or an object with `.act`) is stepped in a `ReachEnv` (kinematics + collision
check, no physics) from the octant start for at most T steps. The result carries the joint angle
sequence, the predicted final reach error and which human rules held at every step and at the end.
`dls_policy` is a damped-least-squares Jacobian controller in the same action space: the
rule-blind baseline planner evaluated next to the learned policy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from services.policy_inference.demos import DemoSettings, RulePlanner
from services.policy_inference.env import ARM_REACH_M, BASE_COLUMN_RADIUS_M, BASE_COLUMN_TOP_M, SHOULDER_M, ReachEnv, ReachSettings
from shared.errors import MimicError
from shared.robots.jaco2 import JACO2_JOINTS

HUMAN_RULES = ("angles_ok", "omega_ok", "order_ok", "beta_ok")  # eqs. 3, 9, 14–15, 16–17
END_RULES = ("reached", *HUMAN_RULES, "all_hold")
STOP_CHOICES = ("all_hold", "reached", "never")
HANDOVER_BACK_STEPS = (0, 2, 4)  # rule refinement: hand over at the policy's last waypoint, then 2 and 4 earlier
REJECT_REASONS = ("malformed", "non_finite", "beyond_reach", "inside_base_column", "below_table")

Policy = Callable[[dict], np.ndarray]


class GoalRejected(MimicError):
    """A reach goal the planner refuses; `reason` is one of REJECT_REASONS (a health-counter key)."""

    def __init__(self, goal: object, reason: str, detail: str) -> None:
        self.goal = goal
        self.reason = reason
        self.detail = detail
        super().__init__(f"goal {goal!r} rejected ({reason}): {detail}")


@dataclass(frozen=True)
class Workspace:
    """Where a goal may lie [m, {B}]: within reach of the shoulder, off the base column, above the table."""

    shoulder_m: tuple[float, float, float] = tuple(SHOULDER_M)  # X2 up to its 1.6 mm ring offset
    reach_m: float = ARM_REACH_M
    column_radius_m: float = BASE_COLUMN_RADIUS_M
    column_top_m: float = BASE_COLUMN_TOP_M
    min_height_m: float = 0.02  # table top z = 0 + a finger capsule's clearance

    def validate(self, goal: object) -> np.ndarray:
        """The goal as a float (3,) array, or GoalRejected saying why it cannot be reached."""
        try:
            g = np.asarray(goal, dtype=float)
        except (TypeError, ValueError) as exc:
            raise GoalRejected(goal, "malformed", f"expected 3 numbers x, y, z [m]: {exc}") from exc
        if g.shape != (3,):
            raise GoalRejected(goal, "malformed", f"expected 3 coordinates x, y, z [m]; got shape {g.shape}")
        if not np.all(np.isfinite(g)):
            raise GoalRejected(goal, "non_finite", "coordinates must be finite numbers [m]")
        dist = float(np.linalg.norm(g - np.asarray(self.shoulder_m)))
        if dist > self.reach_m:
            raise GoalRejected(goal, "beyond_reach", f"{dist:.3f} m from the shoulder; the arm reaches {self.reach_m} m")
        if g[2] < self.min_height_m:
            raise GoalRejected(goal, "below_table", f"z = {g[2]:.3f} m; targets need z ≥ {self.min_height_m} m")
        radial = float(np.hypot(g[0], g[1]))
        if radial < self.column_radius_m and g[2] < self.column_top_m:
            raise GoalRejected(
                goal, "inside_base_column",
                f"{radial:.3f} m from the base axis below z = {self.column_top_m} m; "
                f"keep ≥ {self.column_radius_m} m off the axis or go above the shoulder",
            )
        return g


@dataclass(frozen=True)
class RolloutSettings:
    """Rollout options: the env (T, Δq bound, start pose, rules), the workspace, when to stop early."""

    env: ReachSettings = field(default_factory=ReachSettings)
    workspace: Workspace = field(default_factory=Workspace)
    stop_on: str = "all_hold"  # stop at the first waypoint where this holds ("never": always T steps)
    refine: bool = False  # finish a reach that breaks a rule with the rule planner (see `rollout`)

    def __post_init__(self) -> None:
        if self.stop_on not in STOP_CHOICES:
            raise MimicError(f"stop_on must be one of {STOP_CHOICES}; got {self.stop_on!r}")
        if self.refine and self.stop_on == "never":
            raise MimicError("refine needs the rollout to stop (stop_on 'reached' or 'all_hold'), not 'never'")


@dataclass(frozen=True)
class RolloutResult:
    """One planned reach. Row 0 of every per-waypoint array is the start pose; rows 1..steps are Φ.

    Attributes:
        goal: target [m] in {B}; octant: its octant 1..4.
        waypoints: (steps + 1, 6) joint angles [rad], Kinova classic convention, joint_1..joint_6.
        end_effector_m: (steps + 1, 3) end-effector positions; distance_m: (steps + 1,) to the goal.
        arm_points_m: (steps + 1, 4, 3) elbow X3 and wrist points X4, X5, X6 (Fig. 17).
        alpha: (steps + 1, 2) α1′, α2′ [rad]; beta1: (steps + 1,) β1′ [rad].
        rules: (steps + 1, len(END_RULES)) booleans per waypoint, columns in END_RULES order.
        held_every_step: HUMAN_RULES → held at every waypoint 1..steps.
        held_at_end: END_RULES → held at the last waypoint.
        held_from_step: HUMAN_RULES → first step from which the rule held through the end (None: not at the end).
        final_error_m: predicted reach error at the last waypoint; collision: the last pose collides.
        success: reached within the env's threshold (1 cm) without collision.
        policy_steps: waypoints 1..policy_steps are the policy's; the rest (steps − policy_steps)
            come from the rule refinement (0 of them without one).
    """

    goal: np.ndarray
    octant: int
    waypoints: np.ndarray
    end_effector_m: np.ndarray
    distance_m: np.ndarray
    arm_points_m: np.ndarray
    alpha: np.ndarray
    beta1: np.ndarray
    rules: np.ndarray
    held_every_step: dict[str, bool]
    held_at_end: dict[str, bool]
    held_from_step: dict[str, int | None]
    final_error_m: float
    collision: bool
    success: bool
    policy_steps: int

    @property
    def refined_steps(self) -> int:
        """Waypoints the rule refinement added after the policy's."""
        return self.steps - self.policy_steps

    @property
    def steps(self) -> int:
        """Number of policy steps taken (waypoints after the start)."""
        return len(self.waypoints) - 1

    @property
    def kept_once_held(self) -> dict[str, bool]:
        """HUMAN_RULES → the rule held at some waypoint and at every later one (it never broke again).

        The measure for rules the start pose cannot meet: from SEED_START_POSE α1′ = 0.30 rad, and
        with |Δq2| ≤ 0.15 rad per step α1′ cannot enter [0.59, 1.30] before step 2.
        """
        out = {}
        for k in HUMAN_RULES:
            col = self.rules[:, END_RULES.index(k)]
            first = np.flatnonzero(col)
            out[k] = bool(len(first) and col[first[0]:].all())
        return out

    @property
    def humanlike(self) -> bool:
        """Reached with every human rule holding at every step after the start and at the end."""
        return self.success and self.held_at_end["all_hold"] and all(self.held_every_step.values())


def as_policy(policy: object) -> Policy:
    """A callable obs → action from a callable or an object with an `act(obs)` method."""
    act = getattr(policy, "act", policy)
    if not callable(act):
        raise MimicError(f"a policy must be callable obs → action or have .act; got {type(policy).__name__}")
    return act


def _record(info: dict) -> tuple:
    s = info["reward_state"]
    rules = info["rules"]
    return (info["q"], s[0:12].reshape(4, 3), info["alpha1"], info["alpha2"], info["beta1"],
            info["distance_m"], [bool(rules[k]) for k in END_RULES])


def rollout(env: ReachEnv, policy: object, goal: np.ndarray, stop_on: str = "all_hold",
            start_pose: np.ndarray | None = None, refiner: RulePlanner | None = None) -> RolloutResult:
    """Step `policy` in `env` towards a (validated) goal for at most env.settings.max_steps steps.

    Starts from the octant start pose, or from `start_pose` [rad] as given (no octant turn).

    With a `refiner` (a demos.RulePlanner), a rollout that stops without every rule held at its last
    waypoint — the policy reached at its stop rule but broke one, or its steps ran out — is finished
    by the rule planner (`refine`). `RolloutResult.policy_steps` says where the policy's part ends.
    """
    act = as_policy(policy)
    options = {"goal": goal} if start_pose is None else {"goal": goal, "start_pose": start_pose}
    obs, info = env.reset(options=options)
    ee = [obs["achieved_goal"]]
    rows = [_record(info)]
    actions: list[np.ndarray] = []
    collided = False
    for _ in range(env.settings.max_steps):
        if stop_on != "never" and rows[-1][6][END_RULES.index(stop_on)]:
            break
        actions.append(np.asarray(act(obs), dtype=float))
        obs, _, terminated, _, info = env.step(actions[-1])
        ee.append(obs["achieved_goal"])
        rows.append(_record(info))
        if terminated:  # the env terminates on collision only
            collided = True
            break
    if refiner is not None and not collided and not rows[-1][6][END_RULES.index("all_hold")]:
        refined = refine(env, refiner, goal, options, actions, rows)
        if refined is not None:
            k, extra_ee, extra_rows = refined
            return _result(env, goal, ee[: k + 1] + extra_ee, rows[: k + 1] + extra_rows, False, k, info["octant"])
    return _result(env, goal, ee, rows, collided, len(rows) - 1, info["octant"])


def refine(env: ReachEnv, refiner: RulePlanner, goal: np.ndarray, options: dict, actions: list[np.ndarray],
           rows: list[tuple]) -> tuple[int, list, list] | None:
    """Finish a policy's path with the rule planner: (hand-over waypoint k, its end effectors, its rows) or None.

    Hand-overs from the policy's last waypoint, then 2 and 4 waypoints earlier, then its first
    waypoint within reach (the ``reached`` rule), then the start pose (the rule planner's own path),
    until one works: ``RulePlanner.solve_from`` finds a human-like
    pose q* within the travel the episode's remaining steps allow from waypoint k (position within
    2 mm, α′ ranges, elbow–wrist order, β1′, Ω2 < Ω3 over the whole path); the arm goes there along
    a straight joint-space line, the joint with the most travel at the refiner's speed (the full
    per-step bound), in the same env (rules, Ω and collisions are the env's), stopping at the first
    waypoint where every rule holds. A hand-over is accepted when that path ends with every rule
    held and no collision. Earlier hand-overs give the planner more steps: the policy's own path
    can end in a pose (e.g. the wrist turned the other way) farther from every human-like pose
    than the steps left allow (committed policy, 200 held-out targets, per-joint path: 164 refined
    from the last waypoint, 12 from 2 back, 7 from 4 back, 3 with no human-like pose at all). A
    policy stopped on ``all_hold`` that never holds every rule runs its 20 steps out, leaving no step
    to finish in from the last waypoints: without the hand-over at its reach, such plans were the
    rule planner's own (policy_steps 0) in 31 of 40 targets sampled from the default region (seed 0);
    with it, 7 of 40. None when no hand-over works (the policy's waypoints then stand).
    """
    all_hold, reached = END_RULES.index("all_hold"), END_RULES.index("reached")
    q = np.array([row[0] for row in rows])
    # Ω2, Ω3 (eq. 9) accumulated up to each waypoint: the env's sums of |Δq2|, |Δq3| per step
    spent = np.vstack([np.zeros((1, 2)), np.cumsum(np.abs(np.diff(q[:, 1:3], axis=0)), axis=0)])
    last = len(rows) - 1
    handovers = [max(last - back, 0) for back in HANDOVER_BACK_STEPS]  # last, last − 2, last − 4
    first_reached = next((i for i, row in enumerate(rows) if row[6][reached]), None)
    if first_reached is not None:  # its reach: steps left to finish in, when the last waypoints leave none
        handovers.append(first_reached)
    for k in dict.fromkeys([*handovers, 0]):
        steps_left = env.settings.max_steps - k
        if steps_left <= 0:
            continue
        q_star = refiner.solve_from(goal, q[k], (float(spent[k, 0]), float(spent[k, 1])), steps_left)
        if q_star is None:
            continue
        obs, _ = env.reset(options=options)
        for a in actions[:k]:
            obs, *_ = env.step(a)
        extra_ee, extra_rows = [], []
        for _ in range(steps_left):
            obs, _, terminated, _, info = env.step(refiner.demo_action(obs["observation"][3:9], q_star))
            extra_ee.append(obs["achieved_goal"])
            extra_rows.append(_record(info))
            if terminated or extra_rows[-1][6][all_hold]:
                break
        if not terminated and extra_rows[-1][6][all_hold]:
            return k, extra_ee, extra_rows
    return None


def _result(env: ReachEnv, goal: np.ndarray, ee: list, rows: list, collided: bool, policy_steps: int,
            octant: int) -> RolloutResult:
    q, points, a1, a2, beta, dist, rules = (np.array(col) for col in zip(*rows))
    after = rules[1:] if len(rules) > 1 else rules
    every = {k: bool(after[:, END_RULES.index(k)].all()) for k in HUMAN_RULES}
    at_end = {k: bool(rules[-1, i]) for i, k in enumerate(END_RULES)}
    held_from: dict[str, int | None] = {}
    for k in HUMAN_RULES:
        col = rules[:, END_RULES.index(k)]
        fails = np.flatnonzero(~col)
        held_from[k] = None if not col[-1] else (int(fails[-1]) + 1 if len(fails) else 0)
    final = float(dist[-1])
    success = final <= env.settings.success_threshold_m and not collided
    return RolloutResult(
        np.asarray(goal, float).copy(), int(octant), q, np.array(ee), dist, points,
        np.stack([a1, a2], axis=1), beta, rules, every, at_end, held_from, final, collided, success, policy_steps,
    )


class ReachPlanner:
    """A policy plus its own kinematic env: `plan(goal)` validates the goal and rolls the policy out."""

    def __init__(self, policy: object, settings: RolloutSettings | None = None) -> None:
        self.settings = settings if settings is not None else RolloutSettings()
        self.policy = as_policy(policy)
        self.env = ReachEnv(self.settings.env)
        # a full-speed straight joint-space line: the refinement finishes a reach, no actor imitates it; of the
        # demos' two paths it breaks fewer rules on the way (200 held-out targets, committed policy: elbow-wrist
        # order at every step 98 % against 92 % per joint, every rule kept once held 82.5 % against 73 %)
        self.refiner = RulePlanner(self.settings.env, DemoSettings(speed=1.0, path="line")) if self.settings.refine else None

    def validate(self, goal: object) -> np.ndarray:
        """The goal as (3,) floats; raises GoalRejected (reason in REJECT_REASONS)."""
        return self.settings.workspace.validate(goal)

    def plan(self, goal: object, start_pose: np.ndarray | None = None) -> RolloutResult:
        """Validate `goal` [m, {B}] and roll the policy out; raises GoalRejected before any step."""
        return rollout(self.env, self.policy, self.validate(goal), self.settings.stop_on, start_pose, self.refiner)


def dls_policy(env: ReachEnv, damping: float = 0.05) -> Policy:
    """Damped-least-squares baseline: Δq = Jᵀ(JJᵀ + λ²I)⁻¹(X_G − X_E), scaled into the action box.

    J is the end-effector position Jacobian (3 × 6, MuJoCo `mj_jacSite` at the observed q) of the
    env's own model. The step is scaled uniformly (direction kept) so the largest joint rotation is
    at most the env's Δq bound, then divided by it: an action in [−1, 1]^6. Position only: it
    knows none of the human rules, which is what makes it the baseline for them.

    Args:
        env: the ReachEnv whose model and settings (max_delta_rad) the actions are for.
        damping: λ [m]; larger is steadier near singularities, slower far from them.
    """
    model = env.model
    data = mujoco.MjData(model)
    qadr = np.array([model.joint(n).qposadr[0] for n in JACO2_JOINTS])
    dofs = np.array([model.joint(n).dofadr[0] for n in JACO2_JOINTS])
    site = model.site("end_effector").id
    jacp = np.zeros((3, model.nv))
    max_delta = env.settings.max_delta_rad
    lam2 = damping**2

    def act(obs: dict) -> np.ndarray:
        data.qpos[qadr] = obs["observation"][3:9]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jacp, None, site)
        jac = jacp[:, dofs]
        err = np.asarray(obs["desired_goal"]) - data.site_xpos[site]
        dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(3), err)
        peak = np.max(np.abs(dq))
        if peak > max_delta:
            dq *= max_delta / peak
        return (dq / max_delta).astype(np.float32)

    return act
