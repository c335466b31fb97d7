"""Rule-respecting reach demonstrations for DDPG + HER + demos (Nair et al. 2018) on the Jaco2 reach env.

A demonstration is one env episode driven by a planner that knows the human rules: for a target
X_G it searches a final pose q* (scipy ``least_squares`` over the env's own MuJoCo kinematics) with

- the end effector within ``position_tol_m`` of X_G (r1 = 0),
- α1′, α2′ inside their human ranges shrunk by ``alpha_margin_rad`` (r2 = 0),
- every wrist point X4, X5, X6 ahead of the elbow X3 on the octant's front axis by
  ``order_margin_m`` (r3 = 0),
- β1′ (joint 5's azimuth against the goal's) driven to 0 (r4 = 0 needs β1′ ≤ 0.01 rad),
- |q2* − q2⁰| + ``omega_margin_rad`` ≤ |q3* − q3⁰| (eq. 9: Ω2 < Ω3 along a monotone path),
- every joint's travel from the start q⁰ at most what the episode allows at the demo speed,

and then moves every joint monotonically from q⁰ to q*, each at up to ``speed`` × the env's
per-step bound (``demo_action``: the same closed-loop rule at every step, so the actor can imitate
it as a function of (q, goal); ``path`` picks per-joint top speed, the default, or a straight
joint-space line). With each joint monotone, Ω2 = |Δq2| and Ω3 = |Δq3| at the end and the Ω rule
holds there by construction. The episode is stepped in a ``ReachEnv`` (so rewards, infos,
collision checks are the env's) and accepted only if it ends reached with every rule held
(``info["rules"]["all_hold"]``) and no waypoint collides.

Hand-written, not a library IK: no IK solver we have takes the seed's human rules (angle ranges,
elbow/wrist order, Ω, β1′) as constraints; ``least_squares`` with these residuals does, in about
20–45 ms per demonstration here (solve + rollout, 2-core host under load). Targets it cannot
solve are reported (``solve`` returns None): no human-like pose serves them (env.WorkingRegion).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import least_squares

from services.policy_inference import rules
from services.policy_inference.env import ReachEnv, ReachSettings
from shared.errors import MimicError
from shared.robots.jaco2 import JACO2_JOINTS, JACO2_SITES


@dataclass(frozen=True)
class DemoSettings:
    """Rule planner and demonstration settings (margins keep the rules held despite small errors).

    Attributes:
        position_tol_m: accepted end-effector error of q* [m] (the env's success is 1 cm).
        alpha_margin_rad: α′ ranges shrunk by this on both sides for q*.
        order_margin_m: wrist points at least this far ahead of the elbow for q*.
        beta_tol_rad: accepted β1′ of q* (the rule's threshold is 0.01 rad).
        omega_margin_rad: |Δq3| − |Δq2| at least this for q*.
        speed: demo step as a fraction of the env's per-step bound (< 1: the actor's tanh need not
            saturate to imitate it).
        restarts: least-squares starts per target (q⁰, then q⁰ aimed at the goal, then random).
        regularization: weight of ‖q − q⁰‖ [rad] in the residuals (picks the least-travel pose,
            so q*(X_G) varies smoothly with the goal and is easier to imitate).
        path: "line" — a straight joint-space line (every joint arrives at the last step);
            "per_joint" — every joint at its own top speed, so joints with less travel arrive
            early: joint 1 (the arm's azimuth, hence β1′) is set well before the hand arrives.
            Both move each joint monotonically, so Ω2 = |Δq2|, Ω3 = |Δq3| either way.
    """

    position_tol_m: float = 0.002
    alpha_margin_rad: float = 0.04
    order_margin_m: float = 0.01
    beta_tol_rad: float = 0.004
    omega_margin_rad: float = 0.05
    speed: float = 0.9
    restarts: int = 6
    regularization: float = 0.02
    path: str = "per_joint"

    def __post_init__(self) -> None:
        if not 0.0 < self.speed <= 1.0 or self.restarts < 1:
            raise MimicError(f"need 0 < speed ≤ 1 and restarts ≥ 1; got {self.speed}, {self.restarts}")
        if self.path not in DEMO_PATHS:
            raise MimicError(f"path must be one of {DEMO_PATHS}; got {self.path!r}")


DEMO_PATHS = ("line", "per_joint")
# A typical q* − q⁰ for joints 2–6 [rad] (the median over 78 solved working-region targets was
# 0.44, 1.54, −0.59, 0.61, 0 for joints 2–6): shoulder and elbow opened, wrist turned so the hand
# points along the reach. Added to joint 1 aimed at the goal, it is the first guess; from it
# least squares solved 78 of 80 targets at once (the 2 others have no human-like pose).
TYPICAL_DELTA = np.array([0.0, 0.4, 1.3, -0.6, 0.4, 0.0])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _checked_goal(goal: np.ndarray) -> np.ndarray:
    goal = np.asarray(goal, dtype=float)
    if goal.shape != (3,) or not np.all(np.isfinite(goal)):
        raise MimicError(f"goal must be 3 finite coordinates [m]; got {goal!r}")
    return goal


class RulePlanner:
    """Finds human-like final poses q* and rolls straight joint-space demonstrations to them."""

    def __init__(self, env_settings: ReachSettings | None = None, settings: DemoSettings | None = None) -> None:
        self.env_settings = env_settings if env_settings is not None else ReachSettings()
        self.settings = settings if settings is not None else DemoSettings()
        self.env = ReachEnv(self.env_settings)
        self.model = self.env.model
        self.data = mujoco.MjData(self.model)
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in JACO2_JOINTS])
        self._sites = np.array([self.model.site(n).id for n in JACO2_SITES])
        self.q_low, self.q_high = self.env._q_low, self.env._q_high
        steps = self.env_settings.max_steps - 1  # one step of slack for the final partial step
        self.max_travel = steps * self.settings.speed * self.env_settings.max_delta_rad

    def start_pose(self, goal: np.ndarray) -> np.ndarray:
        """The env's start q⁰ for this goal (the octant's joint 1 turn applied)."""
        q = np.array(self.env_settings.start_pose, dtype=float)
        if self.env_settings.octant_start:
            q[0] += rules.OCTANT_JOINT1_ROTATION[int(rules.octant(goal))]
        return np.clip(q, self.q_low, self.q_high)

    def points(self, q: np.ndarray) -> np.ndarray:
        """Sites X1..X6 and the end effector [m], (7, 3), at joint angles q."""
        self.data.qpos[self._qadr] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self._sites]

    def residuals(self, q: np.ndarray, goal: np.ndarray, q0: np.ndarray, omega0: tuple[float, float] = (0.0, 0.0),
                  max_travel: float | None = None) -> np.ndarray:
        """Least-squares residuals of q (all 0 ⇔ every margin met, up to the regularisation).

        The path to q starts at q0 (the episode's start, or a later waypoint with the rotations
        Ω2, Ω3 = ``omega0`` already accumulated) and moves every joint monotonically, at most
        ``max_travel`` [rad] each (default: what a whole episode allows at the demo speed).
        """
        s, rp = self.settings, self.env_settings.reward
        travel_bound = self.max_travel if max_travel is None else max_travel
        p = self.points(q)
        a1, a2 = rules.arm_angles_one(p[0], p[1], p[2], p[3])
        m = s.alpha_margin_rad
        f = rules.front_axis(int(rules.octant(goal)))
        elbow = float(p[2] @ f)
        order = [max(0.0, elbow + s.order_margin_m - float(p[j] @ f)) for j in (3, 4, 5)]
        beta = _wrap(math.atan2(goal[1], goal[0]) - math.atan2(p[4][1], p[4][0]))
        dq = np.abs(q - q0)
        travel = np.maximum(dq - travel_bound, 0.0)
        omega2, omega3 = omega0[0] + dq[1], omega0[1] + dq[2]
        return np.concatenate([
            100.0 * (p[6] - goal),
            10.0 * np.array([max(rp.alpha1_range[0] + m - a1, 0.0) + max(a1 - rp.alpha1_range[1] + m, 0.0),
                             max(rp.alpha2_range[0] + m - a2, 0.0) + max(a2 - rp.alpha2_range[1] + m, 0.0)]),
            100.0 * np.array(order),
            [100.0 * beta, 10.0 * max(0.0, omega2 - omega3 + s.omega_margin_rad)],
            10.0 * travel,
            s.regularization * (q - q0),
        ])

    def check(self, q: np.ndarray, goal: np.ndarray, q0: np.ndarray, omega0: tuple[float, float] = (0.0, 0.0),
              max_travel: float | None = None) -> bool:
        """q meets every acceptance tolerance (position, rules with their thresholds, travel from q0)."""
        s, rp = self.settings, self.env_settings.reward
        travel_bound = self.max_travel if max_travel is None else max_travel
        p = self.points(q)
        if np.linalg.norm(p[6] - goal) > s.position_tol_m:
            return False
        a1, a2 = rules.arm_angles_one(p[0], p[1], p[2], p[3])
        if not (rp.alpha1_range[0] < a1 < rp.alpha1_range[1] and rp.alpha2_range[0] < a2 < rp.alpha2_range[1]):
            return False
        f = rules.front_axis(int(rules.octant(goal)))
        if any(float(p[j] @ f) <= float(p[2] @ f) for j in (3, 4, 5)):
            return False
        if abs(_wrap(math.atan2(goal[1], goal[0]) - math.atan2(p[4][1], p[4][0]))) > s.beta_tol_rad:
            return False
        dq = np.abs(q - q0)
        return bool(omega0[0] + dq[1] < omega0[1] + dq[2] and np.all(dq <= travel_bound + 1e-9))

    def _guesses(self, goal: np.ndarray, q0: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
        aimed = q0.copy()
        # joint 1 turns the arm's plane onto the goal's azimuth: from octant I's start (plane facing
        # +y at q1 = π/2, positive q1 clockwise), azimuth φ needs q1 = π/2 + (π/2 − φ) − octant turn 0
        aimed[0] = q0[0] + _wrap((math.pi / 2 - rules.OCTANT_JOINT1_ROTATION[int(rules.octant(goal))]) - math.atan2(goal[1], goal[0]))
        typical = aimed + TYPICAL_DELTA
        out = [typical, aimed, q0.copy()]
        while len(out) < self.settings.restarts:
            out.append(typical + rng.normal(0.0, 0.5, 6))
        return out[: self.settings.restarts]

    def solve(self, goal: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray | None:
        """A human-like final pose q* [rad] for `goal` [m], or None when no start finds one."""
        goal = _checked_goal(goal)
        rng = rng if rng is not None else np.random.default_rng(0)
        q0 = self.start_pose(goal)
        return self._solve(goal, q0, self._guesses(goal, q0, rng), (0.0, 0.0), self.max_travel)

    def solve_from(self, goal: np.ndarray, q_from: np.ndarray, omega: tuple[float, float], steps: int,
                   rng: np.random.Generator | None = None) -> np.ndarray | None:
        """A human-like pose q* that `steps` more per-joint steps can reach from the waypoint `q_from`.

        For finishing a path someone else began (rollout's rule refinement): ``omega`` holds the
        path's Ω2, Ω3 so far, the first guesses are q_from itself and q_from with joint 1 aimed at
        the goal (the arm's azimuth sets β1′), then the episode-start typical pose, then random ones
        around q_from (``restarts`` in all); from the start pose itself, the aimed pose and then
        `solve`'s guesses. The regularisation picks the least travel from q_from. None when no
        guess finds one within the travel.
        """
        goal = _checked_goal(goal)
        rng = rng if rng is not None else np.random.default_rng(0)
        q_from = np.asarray(q_from, dtype=float)
        travel = steps * self.settings.speed * self.env_settings.max_delta_rad
        aimed = q_from.copy()
        p = self.points(q_from)
        aimed[0] = q_from[0] - _wrap(math.atan2(goal[1], goal[0]) - math.atan2(p[4][1], p[4][0]))  # q1 positive clockwise
        start = self.start_pose(goal)
        if np.allclose(q_from, start):  # from the episode's start: `solve`'s own guesses (typical pose, aimed, random)
            guesses = [aimed, *self._guesses(goal, start, rng)]
        else:
            guesses = [q_from.copy(), aimed, self._guesses(goal, start, rng)[0]]
            while len(guesses) < self.settings.restarts:
                guesses.append(q_from + rng.normal(0.0, 0.2, 6))
        return self._solve(goal, q_from, guesses, (float(omega[0]), float(omega[1])), travel)

    def _solve(self, goal: np.ndarray, q0: np.ndarray, guesses: list[np.ndarray], omega0: tuple[float, float],
               max_travel: float) -> np.ndarray | None:
        lo = np.maximum(self.q_low, q0 - max_travel)
        hi = np.minimum(self.q_high, q0 + max_travel)
        if np.any(lo >= hi):
            return None
        for guess in guesses:
            x0 = np.clip(guess, lo + 1e-6, hi - 1e-6)
            sol = least_squares(self.residuals, x0, bounds=(lo, hi), args=(goal, q0, omega0, max_travel),
                                method="trf", xtol=1e-10, ftol=1e-10, max_nfev=300)
            if self.check(sol.x, goal, q0, omega0, max_travel):
                return sol.x
        return None

    def demo_action(self, q: np.ndarray, q_star: np.ndarray) -> np.ndarray:
        """The demonstrator's action at joint angles q: one step towards q* along settings.path.

        "line": Δq = (q* − q) scaled so its largest joint moves at most speed × the per-step bound;
        "per_joint": each joint's Δq clipped to ± speed × the bound on its own. In the env's
        normalised action units ([−1, 1] = ± max_delta_rad).
        """
        bound = self.env_settings.max_delta_rad
        dq = np.asarray(q_star, float) - np.asarray(q, float)
        step = self.settings.speed * bound
        if self.settings.path == "per_joint":
            dq = np.clip(dq, -step, step)
        else:
            peak = float(np.max(np.abs(dq)))
            if peak > step:
                dq = dq * (step / peak)
        return (dq / bound).astype(np.float32)

    def demo_episode(self, goal: np.ndarray, rng: np.random.Generator | None = None) -> dict | None:
        """One demonstration episode towards `goal` in train.rollout's dict format, or None.

        None when no human-like pose is found or the rolled-out episode does not end reached with
        every rule held (a waypoint collides, or joint clipping bends the path).
        """
        q_star = self.solve(goal, rng)
        if q_star is None:
            return None
        env = self.env
        ob, info = env.reset(options={"goal": np.asarray(goal, float)})
        obs, ag, actions, rewards, terms, infos = [ob["observation"]], [ob["achieved_goal"]], [], [], [], []
        for _ in range(self.env_settings.max_steps):
            u = self.demo_action(ob["observation"][3:9], q_star)
            ob, r, terminated, _, info = env.step(u)
            obs.append(ob["observation"]), ag.append(ob["achieved_goal"]), actions.append(u)
            rewards.append(r), terms.append(terminated), infos.append(info)
            if terminated or info["rules"]["all_hold"]:
                break
        if terms[-1] or not info["rules"]["all_hold"]:
            return None
        return {"obs": np.array(obs), "ag": np.array(ag), "goal": ob["desired_goal"].copy(),
                "action": np.array(actions), "reward": np.array(rewards, float), "terminal": np.array(terms),
                "infos": infos, "final_info": info, "q_star": q_star}


@dataclass
class DemoSet:
    """Generated demonstrations and what it took: episodes, tried targets, unsolved ones, seconds."""

    episodes: list[dict]
    tried: int
    unsolved: list[np.ndarray]
    seconds: float

    def summary(self) -> dict:
        """JSON-able counts for the training log."""
        return {"episodes": len(self.episodes), "targets_tried": self.tried, "unsolved": len(self.unsolved),
                "generate_s": round(self.seconds, 2),
                "mean_length": float(np.mean([len(e["action"]) for e in self.episodes])) if self.episodes else None}


def generate_demos(n: int, seed: int, env_settings: ReachSettings | None = None,
                   settings: DemoSettings | None = None, max_tries: int | None = None) -> DemoSet:
    """`n` demonstrations to targets sampled from the env's working region (uniform octants).

    The targets come from their own Generator (seeded by [seed, 7_357]), so they are neither the
    training resets nor the held-out evaluation targets. Raises MimicError if fewer than `n`
    succeed within `max_tries` (default 2n) targets.
    """
    planner = RulePlanner(env_settings, settings)
    rng = np.random.default_rng([seed, 7_357])
    region = planner.env_settings.region
    max_tries = max_tries if max_tries is not None else 2 * n
    episodes, unsolved, tried = [], [], 0
    t0 = time.perf_counter()
    while len(episodes) < n:
        if tried >= max_tries:
            raise MimicError(f"only {len(episodes)} of {n} demonstrations from {tried} targets; "
                             "the rule planner fails on too many working-region targets")
        goal = region.sample(rng, int(rng.integers(1, 5)))
        tried += 1
        ep = planner.demo_episode(goal, rng)
        if ep is None:
            unsolved.append(goal)
        else:
            episodes.append(ep)
    return DemoSet(episodes, tried, unsolved, time.perf_counter() - t0)
