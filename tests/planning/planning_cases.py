"""Jaco2 limits from the vendor numbers and seeded random waypoint sets for the planning property tests."""

from __future__ import annotations

import numpy as np

from services.trajectory_planning.limits import KinematicLimits

DEG = np.pi / 180.0
CONTINUOUS = np.array([True, False, False, True, True, True])
# Kinova's numbers, written out independently of the robot module: joints 2 and 3 limited, speeds 36/48 °/s.
SPEC_LIMITS = KinematicLimits(
    position_lower=np.array([-np.inf, 47.0 * DEG, 19.0 * DEG, -np.inf, -np.inf, -np.inf]),
    position_upper=np.array([np.inf, 313.0 * DEG, 341.0 * DEG, np.inf, np.inf, np.inf]),
    velocity=np.array([36.0, 36.0, 36.0, 48.0, 48.0, 48.0]) * DEG,
    acceleration=np.full(6, 1.4),
    jerk=np.full(6, 7.0),
)


def random_case(seed: int, n: int = 20, max_step: float = 0.15) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(waypoints N×6 as a policy would send them, current position, current velocity) for one seed.

    The waypoints walk with per-joint drift and noise (up to `max_step` rad per step, like the reach
    policy), stay inside joints 2/3's limits, and report continuous joints wrapped to [0, 2π), so the
    planner has to unwrap them. Every third seed starts moving (up to half the speed limit).
    """
    rng = np.random.default_rng(seed)
    lower = np.where(CONTINUOUS, -10.0, SPEC_LIMITS.position_lower + 0.05)
    upper = np.where(CONTINUOUS, 10.0, SPEC_LIMITS.position_upper - 0.05)
    q0 = rng.uniform(np.where(CONTINUOUS, 0.0, lower + 0.5), np.where(CONTINUOUS, 2 * np.pi, upper - 0.5))
    drift = rng.uniform(-1.0, 1.0, 6)
    steps = np.clip(drift + rng.normal(0.0, 0.6, (n, 6)), -1.0, 1.0) * max_step
    walk = np.clip(q0 + np.cumsum(steps, axis=0), lower, upper)
    waypoints = np.where(CONTINUOUS, np.mod(walk, 2 * np.pi), walk)
    v0 = np.zeros(6) if seed % 3 else rng.uniform(-0.5, 0.5, 6) * SPEC_LIMITS.velocity
    return waypoints, q0, v0


def wrap_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| with continuous joints compared modulo 2π."""
    d = np.asarray(a) - np.asarray(b)
    return np.abs(np.where(CONTINUOUS, np.mod(d + np.pi, 2 * np.pi) - np.pi, d))
