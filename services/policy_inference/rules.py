"""Seed 0's human motion rules (§III–IV, eqs. 2–18) as vectorised rewards over numpy batches.

Numpy only: the control host imports this module too (no torch). Every function takes batches
(leading axis N) or single samples. Where the seed's printed formula is garbled, the form below is
the one its prose fixes (ranges, signs, [−1, 0] bounds):

- r1 (eqs. 7–8): dis = K·‖X_E − X_G‖ (K = 100, i.e. cm); r1 = −ln(dis) if dis > 1 else 0.
- r2 (eqs. 11–13): Δα = distance of α′ outside its human range ([0.59, 1.30], [0.14, 1.56] rad),
  0 inside; r2 = −Σ ω·(2/π)·arctan(Δα), ω = (0.5, 0.5), so r2 ∈ (−1, 0].
  α1′ = ∠(V_S′, V_A′), α2′ = ∠(V_A′, V_F′) with V_S′ = X2 − X1 (base column), V_A′ = X3 − X2
  (upper arm), V_F′ = X4 − X3 (forearm): eq. 10 is missing, this is eq. 1 with the robot's joints.
- Ω rule (eq. 9): Ω_i = Σ_steps |θ_i| over the episode so far; the rule holds when Ω2 < Ω3.
  It has no reward term of its own in the seed; it gates the rt = 10 bonus.
- r3 (eqs. 14–15): "the wrist is in front of the elbow". The seed compares |y| (octants I, III)
  or |x| (II, IV) of X3 against X4, X5, X6; that is the projection on the octant's front axis f
  (I: +y, II: −x, III: −y, IV: +x, the right-front frame turned by joint 1), which is what we use
  (it equals the |·| form whenever the points lie on the front side). Per wrist point
  Δ_j = max(0, f·X3 − f·X_{3+j}) [m]; r3 = −Σ ω_j (1 − exp(−Δ_j)), ω = (0.6, 0.2, 0.2), so
  r3 ∈ (−1, 0] and 0 exactly when every wrist point is ahead of the elbow.
- r4 (eq. 17, missing): β1′ = |atan2(y_G, x_G) − atan2(y_X5, x_X5)| wrapped to [0, π] (eq. 16 with
  atan2 so that every quadrant works); r4 = 0 if β1′ ≤ 0.01 rad else −(2/π)·arctan(β1′ − 0.01).
- rt (eq. 18): −100 on collision; 10 when the target is reached and every rule holds; otherwise
  Σ λ_i r_i with λ = (1, 1, 0.7, 0.5). rt is rounded to float32 (what replay buffers store), so the
  env's plain-float per-step path (`evaluate_one`) and the vectorised HER path (`evaluate`) give
  bit-identical rewards despite libm/SIMD last-digit differences.

The goal-independent inputs (joint points, α′, Ω, collision) travel as one flat vector per step,
the *reward state* (REWARD_STATE_SIZE floats, layout in `pack_reward_state`), so HER can relabel a
goal and recompute every goal-dependent term (r1, the octant's front axis of r3, β1′ of r4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

REWARD_STATE_SIZE = 17  # X3, X4, X5, X6 (12) + α1′, α2′ + Ω2, Ω3 + collided
OCTANTS = (1, 2, 3, 4)
# Rotation of joint 1 [rad, Kinova convention, positive = clockwise seen from above] that turns
# octant k of {B} into the right-front region (seed 0 §V.A.2).
OCTANT_JOINT1_ROTATION = {1: 0.0, 2: -np.pi / 2, 3: np.pi, 4: np.pi / 2}
# The front axis of each octant's right-front frame, in {B}.
_FRONT = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class RewardParams:
    """Constants of eqs. 7–18 (seed 0 values)."""

    k_scale: float = 100.0  # K of eq. 7 [1/m]: distance in cm
    alpha1_range: tuple[float, float] = (0.59, 1.30)  # [rad], eq. 3
    alpha2_range: tuple[float, float] = (0.14, 1.56)  # [rad], eq. 3
    alpha_weights: tuple[float, float] = (0.5, 0.5)  # ω1, ω2
    order_weights: tuple[float, float, float] = (0.6, 0.2, 0.2)  # ω3, ω4, ω5
    beta_threshold: float = 0.01  # β1−T upper bound [rad]
    lambdas: tuple[float, float, float, float] = (1.0, 1.0, 0.7, 0.5)
    success_reward: float = 10.0
    collision_reward: float = -100.0


class RewardTerms(NamedTuple):
    """Every term and rule of one batch (arrays of shape (N,))."""

    r1: np.ndarray
    r2: np.ndarray
    r3: np.ndarray
    r4: np.ndarray
    reached: np.ndarray  # dis ≤ 1 (1 cm at K = 100)
    angles_ok: np.ndarray  # α1′, α2′ inside their ranges (r2 = 0)
    omega_ok: np.ndarray  # Ω2 < Ω3
    order_ok: np.ndarray  # wrist ahead of elbow (r3 = 0)
    beta_ok: np.ndarray  # β1′ ≤ 0.01 rad (r4 = 0)
    collided: np.ndarray
    all_hold: np.ndarray  # reached and every rule holds, no collision
    reward: np.ndarray  # rt


def octant(goal: np.ndarray) -> np.ndarray:
    """Octant 1..4 of goals (…, 3) in {B}: I x≥0,y≥0; II x<0,y≥0; III x<0,y<0; IV x≥0,y<0."""
    goal = np.asarray(goal, dtype=float)
    x, y = goal[..., 0], goal[..., 1]
    return np.where(y >= 0, np.where(x >= 0, 1, 2), np.where(x < 0, 3, 4))


def front_axis(octants: np.ndarray) -> np.ndarray:
    """Unit front axis (…, 3) in {B} of each octant's right-front frame."""
    return _FRONT[np.asarray(octants) - 1]


def angle_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle [rad] between vectors u, v (…, 3): eq. 2's arccos of the normalised dot product."""
    dot = np.sum(u * v, axis=-1)
    norms = np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1)
    return np.arccos(np.clip(dot / np.maximum(norms, 1e-12), -1.0, 1.0))


def arm_angles(x1, x2, x3, x4) -> tuple[np.ndarray, np.ndarray]:
    """Shoulder angle α1′ and elbow angle α2′ [rad] from the joint anchors X1..X4 (eqs. 2, 10)."""
    v_s, v_a, v_f = x2 - x1, x3 - x2, x4 - x3
    return angle_between(v_s, v_a), angle_between(v_a, v_f)


def scaled_distance(achieved: np.ndarray, desired: np.ndarray, k_scale: float = 100.0) -> np.ndarray:
    """dis = K·‖X_E − X_G‖ (eq. 7)."""
    return k_scale * np.linalg.norm(np.asarray(achieved) - np.asarray(desired), axis=-1)


def r1_distance(dis: np.ndarray) -> np.ndarray:
    """Eq. 8: −ln(dis) beyond 1 (cm), 0 within."""
    dis = np.asarray(dis, dtype=float)
    return np.where(dis > 1.0, -np.log(np.maximum(dis, 1.0)), 0.0)


def range_excess(value: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    """Distance of `value` outside [low, high] (eqs. 12–13), 0 inside."""
    low, high = bounds
    return np.maximum(low - value, 0.0) + np.maximum(value - high, 0.0)


def r2_arm_angles(alpha1, alpha2, params: RewardParams = RewardParams()) -> np.ndarray:
    """Eq. 11: −Σ ω (2/π) arctan Δα, in (−1, 0]."""
    d1 = range_excess(np.asarray(alpha1, dtype=float), params.alpha1_range)
    d2 = range_excess(np.asarray(alpha2, dtype=float), params.alpha2_range)
    w1, w2 = params.alpha_weights
    return -(2.0 / np.pi) * (w1 * np.arctan(d1) + w2 * np.arctan(d2))


def order_deficits(x3, wrists, octants) -> np.ndarray:
    """Δ_j [m] (…, 3): how far each wrist point X4, X5, X6 (…, 3, 3) lags the elbow X3 (…, 3)."""
    f = front_axis(octants)
    elbow = np.sum(x3 * f, axis=-1)[..., None]
    ahead = np.einsum("...jk,...k->...j", wrists, f)
    return np.maximum(elbow - ahead, 0.0)


def r3_elbow_wrist(x3, wrists, octants, params: RewardParams = RewardParams()) -> np.ndarray:
    """Eqs. 14–15: −Σ ω_j (1 − exp(−Δ_j)), in (−1, 0]."""
    deficits = order_deficits(x3, wrists, octants)
    return -np.sum(np.asarray(params.order_weights) * (1.0 - np.exp(-deficits)), axis=-1)


def beta1(x5: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Eq. 16: azimuth difference [rad] in [0, π] between the goal and joint 5, seen from the base."""
    diff = np.arctan2(goal[..., 1], goal[..., 0]) - np.arctan2(x5[..., 1], x5[..., 0])
    return np.abs((diff + np.pi) % (2.0 * np.pi) - np.pi)


def r4_wrist(beta: np.ndarray, params: RewardParams = RewardParams()) -> np.ndarray:
    """Eq. 17: 0 up to β1−T, then −(2/π) arctan(β1′ − β1−T), in (−1, 0]."""
    excess = np.maximum(np.asarray(beta, dtype=float) - params.beta_threshold, 0.0)
    return -(2.0 / np.pi) * np.arctan(excess)


def pack_reward_state(x3, x4, x5, x6, alpha1, alpha2, omega2, omega3, collided) -> np.ndarray:
    """The goal-independent reward inputs of one step as a flat float vector (REWARD_STATE_SIZE,)."""
    return np.concatenate(
        [x3, x4, x5, x6, [alpha1, alpha2, omega2, omega3, 1.0 if collided else 0.0]]
    ).astype(np.float64)


def evaluate(achieved, desired, reward_state, params: RewardParams = RewardParams()) -> RewardTerms:
    """All terms and rules for batches: achieved/desired (N, 3) [m], reward_state (N, 17)."""
    achieved = np.atleast_2d(np.asarray(achieved, dtype=float))
    desired = np.atleast_2d(np.asarray(desired, dtype=float))
    state = np.atleast_2d(np.asarray(reward_state, dtype=float))
    x3, wrists = state[:, 0:3], state[:, 3:12].reshape(-1, 3, 3)
    alpha1, alpha2, omega2, omega3 = state[:, 12], state[:, 13], state[:, 14], state[:, 15]
    collided = state[:, 16] > 0.5
    octants = octant(desired)
    dis = scaled_distance(achieved, desired, params.k_scale)
    beta = beta1(wrists[:, 1], desired)
    r1 = r1_distance(dis)
    r2 = r2_arm_angles(alpha1, alpha2, params)
    r3 = r3_elbow_wrist(x3, wrists, octants, params)
    r4 = r4_wrist(beta, params)
    reached = dis <= 1.0
    angles_ok = r2 == 0.0
    omega_ok = omega2 < omega3
    order_ok = r3 == 0.0
    beta_ok = beta <= params.beta_threshold
    all_hold = reached & angles_ok & omega_ok & order_ok & beta_ok & ~collided
    lam = params.lambdas
    shaped = lam[0] * r1 + lam[1] * r2 + lam[2] * r3 + lam[3] * r4
    reward = np.where(
        collided, params.collision_reward, np.where(all_hold, params.success_reward, shaped)
    )
    reward = reward.astype(np.float32).astype(np.float64)
    return RewardTerms(
        r1, r2, r3, r4, reached, angles_ok, omega_ok, order_ok, beta_ok, collided, all_hold, reward
    )


def reward(achieved, desired, reward_state, params: RewardParams = RewardParams()) -> np.ndarray:
    """rt (eq. 18) for batches; see `evaluate` for shapes."""
    return evaluate(achieved, desired, reward_state, params).reward


def scaled_rule_reward(terms: RewardTerms, rule_scale: float = 1.0, reach_reward: float | None = None,
                       params: RewardParams = RewardParams()) -> np.ndarray:
    """rt with the rule terms weighted ``rule_scale`` times more: a learner-side reward, not eq. 18.

    −100 on collision and 10 when reached with every rule held, as rt; ``reach_reward`` (None: as
    rt) when reached with some rule broken; otherwise λ1·r1 + rule_scale·(λ2·r2 + λ3·r3 + λ4·r4).
    With the seed's λ the rule terms are small against r1 (r4 at β1′ = 0.05 rad is −0.013 per step
    against r1's −0.4 at 1.5 cm), so a learner that must trade them hardly sees them. A
    ``reach_reward`` between 0 and 10 keeps reaching worth something when the rules cannot be
    had, so a learner whose reach is terminal does not hold off reaching for the 10.
    rule_scale = 1 and reach_reward None give rt back exactly.
    """
    lam = params.lambdas
    shaped = lam[0] * np.asarray(terms.r1) + rule_scale * (
        lam[1] * np.asarray(terms.r2) + lam[2] * np.asarray(terms.r3) + lam[3] * np.asarray(terms.r4))
    if reach_reward is not None:
        shaped = np.where(terms.reached, reach_reward, shaped)
    out = np.where(terms.collided, params.collision_reward, np.where(terms.all_hold, params.success_reward, shaped))
    return out.astype(np.float32).astype(np.float64)


# --- one sample in plain floats: the env's per-step path (numpy costs ~100 µs on 3-vectors) -----
def _angle3(u, v) -> float:
    dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
    norms = math.sqrt((u[0] ** 2 + u[1] ** 2 + u[2] ** 2) * (v[0] ** 2 + v[1] ** 2 + v[2] ** 2))
    return math.acos(min(1.0, max(-1.0, dot / max(norms, 1e-12))))


def arm_angles_one(x1, x2, x3, x4) -> tuple[float, float]:
    """`arm_angles` for one pose given as sequences of 3 floats."""
    v_s = (x2[0] - x1[0], x2[1] - x1[1], x2[2] - x1[2])
    v_a = (x3[0] - x2[0], x3[1] - x2[1], x3[2] - x2[2])
    v_f = (x4[0] - x3[0], x4[1] - x3[1], x4[2] - x3[2])
    return _angle3(v_s, v_a), _angle3(v_a, v_f)


def _excess(value: float, bounds: tuple[float, float]) -> float:
    return max(bounds[0] - value, 0.0) + max(value - bounds[1], 0.0)


def evaluate_one(achieved, desired, reward_state, params: RewardParams = RewardParams()) -> RewardTerms:
    """`evaluate` for one sample in plain Python floats (fields are floats/bools, not arrays)."""
    s = reward_state
    gx, gy, gz = desired[0], desired[1], desired[2]
    dis = params.k_scale * math.sqrt(
        (achieved[0] - gx) ** 2 + (achieved[1] - gy) ** 2 + (achieved[2] - gz) ** 2
    )
    r1 = -math.log(dis) if dis > 1.0 else 0.0
    w1, w2 = params.alpha_weights
    d1, d2 = _excess(s[12], params.alpha1_range), _excess(s[13], params.alpha2_range)
    r2 = -(2.0 / math.pi) * (w1 * math.atan(d1) + w2 * math.atan(d2))
    k = (1 if gx >= 0 else 2) if gy >= 0 else (3 if gx < 0 else 4)
    fx, fy, fz = _FRONT[k - 1]
    elbow = fx * s[0] + fy * s[1] + fz * s[2]
    r3 = 0.0
    for j, w in enumerate(params.order_weights):
        o = 3 + 3 * j
        deficit = max(elbow - (fx * s[o] + fy * s[o + 1] + fz * s[o + 2]), 0.0)
        r3 -= w * (1.0 - math.exp(-deficit))
    diff = math.atan2(gy, gx) - math.atan2(s[7], s[6])
    beta = abs((diff + math.pi) % (2.0 * math.pi) - math.pi)
    r4 = -(2.0 / math.pi) * math.atan(max(beta - params.beta_threshold, 0.0))
    collided = s[16] > 0.5
    reached, angles_ok, omega_ok = dis <= 1.0, r2 == 0.0, s[14] < s[15]
    order_ok, beta_ok = r3 == 0.0, beta <= params.beta_threshold
    all_hold = reached and angles_ok and omega_ok and order_ok and beta_ok and not collided
    lam = params.lambdas
    if collided:
        rt = params.collision_reward
    elif all_hold:
        rt = params.success_reward
    else:
        rt = lam[0] * r1 + lam[1] * r2 + lam[2] * r3 + lam[3] * r4
    rt = float(np.float32(rt))
    return RewardTerms(
        r1, r2, r3, r4, reached, angles_ok, omega_ok, order_ok, beta_ok, collided, all_hold, rt
    )
