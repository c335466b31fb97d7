"""Goal-conditioned Gymnasium reach environment for the Jaco2 with seed 0's human-rule rewards.

Kinematic on purpose: the policy plans joint waypoints, so a step sets the joint angles and runs
`mj_kinematics` (+ `mj_collision` for the collision check) — no physics integration. The
trajectory-planning service and the simulation service handle timing and dynamics.

Episode: reset samples a target in the working region (or takes `options["goal"]`), finds its
octant k (rules.octant) and starts the arm at `settings.start_pose` (octant I's pose) turned by
joint 1's octant rotation (0, −90°, 180°, 90° for I–IV), so the target lies in the arm's
right-front region; the octant thus enters through the start pose (q1 in the observation) and the
goal, and every goal-dependent rule re-derives it from the goal (so a relabelled goal in another
octant is scored with that octant's rule). Each of the T = 20 steps adds Δq = action ·
max_delta_rad (action ∈ [−1, 1]^6) to the joint angles, clipped to joint 2/3's hardware limits and
±2π for the continuous joints. A collision — any penetrating contact MuJoCo's `mj_collision` finds
among the arm's capsules or between arm and table, checked at each step's end pose (the waypoint),
not along the segment — gives rt = −100 and terminates the episode.

Observation dict: `observation` = [X_E (3), q (6), Ω2, Ω3] (S_grip, S_joint and eq. 9's
accumulated rotations, which the Ω2 < Ω3 rule needs to be Markov), `achieved_goal` = X_E,
`desired_goal` = X_G (S_goal). S_dis = ‖X_E − X_G‖ is left out of `observation` because it depends
on the goal and HER relabelling would make it stale; `state_vector` rebuilds the seed's
S = {S_grip, S_goal, S_joint, S_dis} from any (relabelled) observation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from services.policy_inference import rules
from shared.errors import MimicError
from shared.robots.jaco2 import JACO2_JOINTS, JACO2_SITES, joint_limits, load_model

# Start pose [rad] for octant I, read off seed 0's Table 3 (every row starts at joint 1 = 1.57,
# joint 2 ≈ 3.44, joint 3 ≈ 0.56, joints 4–6 = 0; the seed's angles are Kinova's classic ones, see
# models/jaco2/README.md): the arm hangs folded in front of the base like the "naturally drooping"
# human arm of §III.A, its plane facing +y (octant I's front); α1′ ≈ 0.30, α2′ ≈ 2.58 rad.
SEED_START_POSE = (np.pi / 2, 3.44, 0.56, 0.0, 0.0, 0.0)
# An alternative start inside the human ranges (α1′ = 0.65, α2′ = 1.45 rad): the arm's plane on
# octant I's bisector (azimuth 45°, q1 = −π/4; positive q1 turns clockwise seen from above).
READY_POSE = (-np.pi / 4, np.pi - 0.65, np.pi + 1.45, -1.3, 0.0, 0.0)
START_POSE = SEED_START_POSE
OBSERVATION_SIZE = 11
GOAL_SIZE = 3
REACH_BOUND_M = 1.5  # |coordinate| bound of points in {B}: the arm reaches < 1.1 m from the base
SHOULDER_M = np.array([0.0, 0.0, 0.2755])  # X2 up to the 1.6 mm ring offset: D1 above the base
# Where the arm can put its end effector; policy-inference's goal checks (rollout.Workspace) and the
# working region's bounds (WorkingRegion) both use these. Longest shoulder (X2) → end-effector
# distance of the Jaco2 model [m] (0.9113, found by maximising |X_E − X2| over joints 2–6 from 30
# starts; tests/reach/test_reach_rollout.py checks it).
ARM_REACH_M = 0.9113
BASE_COLUMN_RADIUS_M = 0.08  # base cylinder/link 1 radius 0.04 + palm radius 0.04
BASE_COLUMN_TOP_M = 0.3155  # shoulder height + link 1's capsule radius 0.04
# A region may reach this far past ARM_REACH_M: a target there still ends within the 1 cm success
# radius of a fully stretched arm (the measured G1–G4 variant trains on radius 0.45–0.92 m).
REGION_REACH_MARGIN_M = 0.01


@dataclass(frozen=True)
class WorkingRegion:
    """Targets: a shell sector around the shoulder, inside one octant's quadrant, above the table.

    Defaults keep targets where the human rules can all hold: for 58 of 60 sampled targets (57 of
    60 from READY_POSE) a least-squares search (10 restarts, joint travel ≤ 20 × 0.15 rad from the
    start) found a pose within 1 cm with α1′, α2′, wrist order and β1′ satisfied; with elevations
    up to 35° only 53 of 60 (near, high targets force α1′ < 0.59 rad). The rule planner of
    demos.RulePlanner (least squares from 6 starts, travel ≤ 19 × 0.9 × 0.15 rad) solves 500 of
    513 targets drawn for `generate_demos(500, seed=2)` (97.5 %); the 4 it missed of 204 for
    `generate_demos(200, seed=0)` are near and high (0.45–0.51 m from the shoulder, z ≥ 0.39 m);
    36 of the evaluation's 1 000 held-out targets are infeasible. The evaluation judges the rules
    on the rule-feasible subset of its targets (evaluate.rule_feasible); training samples the
    whole sector.

    Other bounds: ``mimic train reach --region-radius MIN,MAX --region-elevation=MIN,MAX``; the run
    records them (policy.json "region") and scripts/evaluate_reach.py draws its targets from them.
    The arm's end effector reaches at most 0.911 m from SHOULDER_M (a Powell search from 8 random
    poses, collisions ignored), so a radius bound above that holds unreachable targets; seed 0's G3
    and G4 are 0.894 and 0.903 m out, at elevations 0.77 and 0.73 rad.
    """

    radius_m: tuple[float, float] = (0.45, 0.78)  # distance from the shoulder point
    elevation_rad: tuple[float, float] = (-0.35, 0.35)  # above the shoulder's horizontal plane
    azimuth_margin_rad: float = 0.087  # keep 5° away from the octant's boundary planes
    min_height_m: float = 0.10  # above the table top (z = 0)

    def __post_init__(self) -> None:
        # typed, early refusal: a bad bound would otherwise only show as a 1000-try sampling failure
        # or, worse, as targets silently outside what the policy was told it trains on
        r, el = tuple(self.radius_m), tuple(self.elevation_rad)
        if len(r) != 2 or not all(math.isfinite(v) for v in r) or not 0.0 < r[0] < r[1] <= REACH_BOUND_M:
            raise MimicError(f"working region radius must be MIN,MAX [m] with 0 < MIN < MAX ≤ {REACH_BOUND_M}; got {r}")
        if len(el) != 2 or not all(math.isfinite(v) for v in el) or not -np.pi / 2 <= el[0] < el[1] <= np.pi / 2:
            raise MimicError(f"working region elevation must be MIN,MAX [rad] with −π/2 ≤ MIN < MAX ≤ π/2; got {el}")
        if not 0.0 <= self.azimuth_margin_rad < np.pi / 4:
            raise MimicError(f"azimuth margin must be in [0, π/4) rad; got {self.azimuth_margin_rad}")
        if r[1] > ARM_REACH_M + REGION_REACH_MARGIN_M:
            raise MimicError(f"working region radius {r} m holds targets beyond the arm's reach: it reaches "
                             f"{ARM_REACH_M} m from the shoulder, so MAX ≤ {ARM_REACH_M + REGION_REACH_MARGIN_M:.4f} m "
                             "(policy-inference rejects goals farther out)")
        column = self._in_base_column(r, el)
        if column is not None:
            raise MimicError(f"working region radius {r} m, elevation {el} rad holds targets inside the base column "
                             f"(e.g. {column[0]:.3f} m from the base axis at z = {column[1]:.3f} m; the column is "
                             f"{BASE_COLUMN_RADIUS_M} m wide up to z = {BASE_COLUMN_TOP_M} m, where policy-inference "
                             "rejects goals); raise MIN or the elevation")
        # the highest point of the sector must clear the table, or no target can ever be sampled
        if SHOULDER_M[2] + r[1] * math.sin(el[1]) < self.min_height_m:
            raise MimicError(f"working region radius {r} m, elevation {el} rad lies wholly below "
                             f"{self.min_height_m} m above the table")
        object.__setattr__(self, "radius_m", (float(r[0]), float(r[1])))
        object.__setattr__(self, "elevation_rad", (float(el[0]), float(el[1])))

    def _in_base_column(self, r: tuple[float, float], el: tuple[float, float]) -> tuple[float, float] | None:
        """A (distance from the base axis, z) [m] of the sector that lies inside the base column, or None.

        Checked on a 64 × 64 grid of the sector's radius and elevation (its boundary included), keeping
        the points the sampler can draw (above min_height_m): the column is a box in the (radial, z)
        plane and the sector an annulus piece there, so a grid this fine finds any overlap wider than
        a few mm.
        """
        radius = np.linspace(r[0], r[1], 64)[:, None]
        elevation = np.linspace(el[0], el[1], 64)[None, :]
        radial = radius * np.cos(elevation)
        z = SHOULDER_M[2] + radius * np.sin(elevation)
        inside = (radial < BASE_COLUMN_RADIUS_M) & (z < BASE_COLUMN_TOP_M) & (z >= self.min_height_m)
        if not inside.any():
            return None
        i, j = np.argwhere(inside)[0]
        return float(radial[i, j]), float(z[i, j])

    def to_json(self) -> dict:
        """The bounds as a policy's metadata records them (``from_json`` reads them back)."""
        return {"radius_m": list(self.radius_m), "elevation_rad": list(self.elevation_rad),
                "azimuth_margin_rad": self.azimuth_margin_rad, "min_height_m": self.min_height_m}

    @classmethod
    def from_json(cls, d: dict) -> WorkingRegion:
        try:
            return cls(tuple(d["radius_m"]), tuple(d["elevation_rad"]), float(d["azimuth_margin_rad"]),
                       float(d["min_height_m"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise MimicError(f"malformed working region {d!r}: {exc}") from exc

    def contains(self, goal, tol: float = 1e-9) -> bool:
        """Whether a target [m] in {B} lies inside the sector (radius, elevation, table height).

        The azimuth margin is not checked: every octant's quadrant is in the region up to 5° from
        its boundary planes, and a goal on a boundary is still a goal of one octant.
        """
        d = np.asarray(goal, dtype=float) - SHOULDER_M
        r = float(np.linalg.norm(d))
        if r == 0.0:
            return False
        el = math.asin(max(-1.0, min(1.0, d[2] / r)))
        return (self.radius_m[0] - tol <= r <= self.radius_m[1] + tol
                and self.elevation_rad[0] - tol <= el <= self.elevation_rad[1] + tol
                and goal[2] >= self.min_height_m - tol)

    def sample(self, rng: np.random.Generator, octant: int) -> np.ndarray:
        """One target [m] in {B}, uniform in the sector's volume, inside octant 1..4."""
        if octant not in rules.OCTANTS:
            raise MimicError(f"octant must be one of {rules.OCTANTS}; got {octant!r}")
        for _ in range(1000):
            r = np.cbrt(rng.uniform(self.radius_m[0] ** 3, self.radius_m[1] ** 3))
            el = np.arcsin(rng.uniform(*np.sin(self.elevation_rad)))
            az = rng.uniform(self.azimuth_margin_rad, np.pi / 2 - self.azimuth_margin_rad)
            az += (octant - 1) * np.pi / 2
            goal = SHOULDER_M + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            if goal[2] >= self.min_height_m:
                return goal
        raise MimicError(f"working region {self} has no point above {self.min_height_m} m")


@dataclass(frozen=True)
class ReachSettings:
    """Episode and action parameters (defaults: seed 0 and the SB3 anchor of ANCHORS.md)."""

    max_steps: int = 20  # T
    max_delta_rad: float = 0.15  # per-step joint rotation bound
    success_threshold_m: float = 0.01  # info["is_success"]
    start_pose: tuple[float, ...] = START_POSE
    octant_start: bool = True  # turn joint 1 by the octant rotation at reset
    check_collisions: bool = True
    region: WorkingRegion = field(default_factory=WorkingRegion)
    reward: rules.RewardParams = field(default_factory=rules.RewardParams)

    def __post_init__(self) -> None:
        if self.max_steps < 1 or not 0.0 < self.max_delta_rad <= np.pi:
            raise MimicError(
                f"need max_steps ≥ 1 and 0 < max_delta_rad ≤ π; got {self.max_steps}, {self.max_delta_rad}"
            )
        if len(self.start_pose) != 6 or not np.all(np.isfinite(self.start_pose)):
            raise MimicError(f"start_pose needs 6 finite joint angles [rad]; got {self.start_pose}")


def state_vector(obs: dict) -> np.ndarray:
    """Seed 0's S = [S_grip (3), S_goal (3), S_joint (6), S_dis (1)] from an observation dict.

    Works on batches (leading axis); recomputes S_dis [m] from achieved/desired goals.
    """
    grip = np.asarray(obs["achieved_goal"], dtype=np.float32)
    goal = np.asarray(obs["desired_goal"], dtype=np.float32)
    joints = np.asarray(obs["observation"], dtype=np.float32)[..., 3:9]
    dis = np.linalg.norm(grip - goal, axis=-1, keepdims=True)
    return np.concatenate([grip, goal, joints, dis], axis=-1)


def _reward_states(info) -> np.ndarray:
    """The (N, 17) reward states from one info dict, a dict of arrays, or a sequence of dicts."""
    if isinstance(info, dict):
        return np.asarray(info["reward_state"], dtype=float)
    return np.stack([np.asarray(i["reward_state"], dtype=float) for i in info])


class ReachEnv(gym.Env):
    """Jaco2 joint-space reach to a 3-D target under seed 0's human motion rules."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, settings: ReachSettings | None = None, render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise MimicError(f"render_mode must be None or 'rgb_array'; got {render_mode!r}")
        self.settings = settings if settings is not None else ReachSettings()
        self.render_mode = render_mode
        self.model = load_model(scene=True)
        self.data = mujoco.MjData(self.model)
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in JACO2_JOINTS])
        self._sites = np.array([self.model.site(n).id for n in JACO2_SITES])
        self._target_mocap = self.model.body("target").mocapid[0]
        limits = joint_limits(self.model)
        self._q_low = np.where(np.isfinite(limits.lower), limits.lower, -2 * np.pi)
        self._q_high = np.where(np.isfinite(limits.upper), limits.upper, 2 * np.pi)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)
        omega_max = self.settings.max_steps * self.settings.max_delta_rad
        reach = np.full(3, REACH_BOUND_M)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(
                    np.concatenate([-reach, self._q_low, [0.0, 0.0]]),
                    np.concatenate([reach, self._q_high, [omega_max, omega_max]]),
                    dtype=np.float64,
                ),
                "achieved_goal": spaces.Box(-reach, reach, dtype=np.float64),
                "desired_goal": spaces.Box(-reach, reach, dtype=np.float64),
            }
        )
        self._renderer = None
        self._q = np.array(self.settings.start_pose, dtype=float)
        self._goal = np.zeros(3)
        self._goal_list = [0.0, 0.0, 0.0]
        self._omega = np.zeros(2)
        self._steps = 0
        self._octant = 1
        self._points = [[0.0, 0.0, 0.0]] * 7
        self._collided = False

    # --- kinematics -------------------------------------------------------------------------
    def _update(self) -> None:
        self.data.qpos[self._qadr] = self._q
        mujoco.mj_kinematics(self.model, self.data)
        self._points = self.data.site_xpos[self._sites].tolist()
        self._collided = False
        if self.settings.check_collisions:
            mujoco.mj_collision(self.model, self.data)
            if self.data.ncon:
                self._collided = bool(np.any(self.data.contact.dist[: self.data.ncon] < 0.0))

    def _observation(self) -> dict:
        ee = np.array(self._points[6])
        return {
            "observation": np.concatenate([ee, self._q, self._omega]),
            "achieved_goal": ee,
            "desired_goal": self._goal.copy(),
        }

    def _reward_state(self) -> list[float]:
        p = self._points
        alpha1, alpha2 = rules.arm_angles_one(p[0], p[1], p[2], p[3])
        omega2, omega3 = self._omega.tolist()
        return [*p[2], *p[3], *p[4], *p[5], alpha1, alpha2, omega2, omega3, float(self._collided)]

    def _info(self, reward_state: list[float], terms: rules.RewardTerms) -> dict:
        ee, goal = self._points[6], self._goal_list
        distance = math.dist(ee, goal)
        diff = math.atan2(goal[1], goal[0]) - math.atan2(reward_state[7], reward_state[6])
        info = {
            "reward_state": np.array(reward_state),
            "is_success": distance <= self.settings.success_threshold_m,
            "distance_m": distance,
            "collision": self._collided,
            "octant": self._octant,
            "q": self._q.copy(),
            "alpha1": reward_state[12],
            "alpha2": reward_state[13],
            "beta1": abs((diff + math.pi) % (2.0 * math.pi) - math.pi),
            "terms": {"r1": terms.r1, "r2": terms.r2, "r3": terms.r3, "r4": terms.r4},
            "rules": {
                "reached": terms.reached,
                "angles_ok": terms.angles_ok,
                "omega_ok": terms.omega_ok,
                "order_ok": terms.order_ok,
                "beta_ok": terms.beta_ok,
                "all_hold": terms.all_hold,
            },
        }
        return info

    # --- gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "goal" in options:
            goal = np.asarray(options["goal"], dtype=float)
            if goal.shape != (3,) or not np.all(np.isfinite(goal)):
                raise MimicError(f"options['goal'] must be 3 finite coordinates [m]; got {options['goal']!r}")
            self._goal = goal.copy()
        else:
            k = int(options.get("octant", self.np_random.integers(1, 5)))
            self._goal = self.settings.region.sample(self.np_random, k)
        self._goal_list = self._goal.tolist()
        self._octant = int(rules.octant(self._goal))
        q = np.array(options.get("start_pose", self.settings.start_pose), dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise MimicError(f"start_pose must be 6 finite joint angles [rad]; got {q!r}")
        if self.settings.octant_start and "start_pose" not in options:
            q[0] += rules.OCTANT_JOINT1_ROTATION[self._octant]
        self._q = np.clip(q, self._q_low, self._q_high)
        self._omega = np.zeros(2)
        self._steps = 0
        self.data.mocap_pos[self._target_mocap] = self._goal
        self._update()
        reward_state = self._reward_state()
        terms = rules.evaluate_one(self._points[6], self._goal_list, reward_state, self.settings.reward)
        return self._observation(), self._info(reward_state, terms)

    def step(self, action):
        a = np.asarray(action, dtype=float)
        if a.shape != (6,) or not np.all(np.isfinite(a)):
            raise MimicError(f"action must be 6 finite joint rotations in [-1, 1]; got {action!r}")
        q_new = self._q + a.clip(-1.0, 1.0) * self.settings.max_delta_rad
        q_new = q_new.clip(self._q_low, self._q_high)
        self._omega += np.abs(q_new[1:3] - self._q[1:3])
        self._q = q_new
        self._steps += 1
        self._update()
        reward_state = self._reward_state()
        terms = rules.evaluate_one(self._points[6], self._goal_list, reward_state, self.settings.reward)
        truncated = self._steps >= self.settings.max_steps
        info = self._info(reward_state, terms)
        return self._observation(), terms.reward, self._collided, truncated, info

    def compute_reward(self, achieved_goal, desired_goal, info):
        """rt for (batches of) goals; `info` is the step's info dict or a sequence of them."""
        achieved = np.asarray(achieved_goal, dtype=float)
        if achieved.ndim == 1:
            state = _reward_states(info).reshape(-1).tolist()
            goal = np.asarray(desired_goal, dtype=float).tolist()
            return rules.evaluate_one(achieved.tolist(), goal, state, self.settings.reward).reward
        return rules.reward(achieved, desired_goal, _reward_states(info), self.settings.reward)

    def learner_reward(self, achieved_goal, desired_goal, info, rule_scale: float = 1.0,
                       reach_reward: float | None = None):
        """``compute_reward`` with the rule terms scaled and, with ``reach_reward``, a set reward for
        reaching with some rule broken (rules.scaled_rule_reward), for batches.

        A training-side reward (``TrainConfig.rule_scale``, ``reach_reward``); the env's own rt
        stays eq. 18. The defaults give ``compute_reward`` exactly.
        """
        achieved = np.atleast_2d(np.asarray(achieved_goal, dtype=float))
        desired = np.atleast_2d(np.asarray(desired_goal, dtype=float))
        states = _reward_states(info).reshape(-1, rules.REWARD_STATE_SIZE)
        terms = rules.evaluate(achieved, desired, states, self.settings.reward)
        return rules.scaled_rule_reward(terms, rule_scale, reach_reward, self.settings.reward)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, 240, 320)
        self._renderer.update_scene(self.data, camera="front")
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
