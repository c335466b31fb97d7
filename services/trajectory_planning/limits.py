"""Jaco2 kinematic limits for trajectory timing: the vendor's speeds plus chosen acceleration and jerk limits.

Position and velocity limits come from the robot module (`shared.robots.jaco2`: joints 2 and 3 limited
to 47°–313° and 19°–341°, joints 1, 4, 5, 6 continuous, wound at most ±2π as the model's actuators
accept; 36°/s for joints 1–3, 48°/s for 4–6, Kinova's
maxima for the big and small actuators). Kinova does not document joint acceleration or jerk limits
for the Gen2 arm, so they are chosen here:

* acceleration 1.4 rad/s² (≈ 80°/s²) on every joint. Kinova's own answer (kinova-ros issue #380) is
  that the Gen2 base firmware clamps joint accelerations at 200°/s² (3.5 rad/s²); step-response
  measurements on a Kinova MICO (same actuator family, personalrobotics/prpy PR #161) found
  1.45–1.56 rad/s² on all six joints. 1.4 rad/s² stays just under the measured value, so a velocity
  command that follows our profile is never clipped by the firmware ramp (which would break the
  position/velocity consistency the trajectory promises); top speed is reached in 0.45 s (joints 1–3).
* jerk 7 rad/s³ on every joint: acceleration goes 0 → 1.4 rad/s² in 0.2 s, i.e. over 20 periods of the
  100 Hz velocity loop (kinova-ros streams joint velocities every 10 ms), so consecutive velocity
  commands differ smoothly; 0.2 s is also on the order of the rise time of human reaching
  acceleration profiles, which the reach is meant to resemble.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from shared.errors import ModelError
from shared.robots import jaco2

ACCELERATION_LIMIT_RAD_S2 = 1.4
JERK_LIMIT_RAD_S3 = 7.0


def _frozen(values: object, name: str) -> np.ndarray:
    array = np.array(values, dtype=np.float64)
    if array.shape != (6,):
        raise ModelError(f"{name} needs 6 values (joint_1..joint_6); got shape {array.shape}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class KinematicLimits:
    """Per-joint limits of joints 1..6: position [rad] (±inf where continuous), velocity [rad/s],
    acceleration [rad/s²], jerk [rad/s³], and how far a continuous joint may wind up, ±winding_rad
    [rad] (inf: without bound; the Jaco2 model's actuators accept ±2π)."""

    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    winding_rad: float = math.inf

    def __post_init__(self) -> None:
        if not self.winding_rad >= math.pi:
            raise ModelError(f"winding_rad must be ≥ π (a continuous joint must reach every angle); got {self.winding_rad}")
        for name in ("position_lower", "position_upper", "velocity", "acceleration", "jerk"):
            object.__setattr__(self, name, _frozen(getattr(self, name), name))
        for name in ("velocity", "acceleration", "jerk"):
            value = getattr(self, name)
            if not np.all(np.isfinite(value) & (value > 0)):
                raise ModelError(f"{name} limits must be finite and positive; got {value.tolist()}")
        lower, upper = self.position_lower, self.position_upper
        if np.any(np.isnan(lower) | np.isnan(upper)) or np.any(lower >= upper):
            raise ModelError(f"position limits need lower < upper; got {lower.tolist()} / {upper.tolist()}")
        if np.any(np.isinf(lower) != np.isinf(upper)):
            raise ModelError("a joint is either continuous (both position limits infinite) or limited on both sides")

    @property
    def continuous(self) -> np.ndarray:
        """True for joints without position limits (they wrap at 2π)."""
        return np.isinf(self.position_lower)


def jaco2_limits(model: mujoco.MjModel | None = None) -> KinematicLimits:
    """The Jaco2's limits: position and velocity from the robot model, acceleration and jerk chosen above."""
    model = model if model is not None else jaco2.load_model(scene=False)
    position = jaco2.joint_limits(model)
    continuous = [n for n, lo in zip(jaco2.JACO2_JOINTS, position.lower) if np.isinf(lo)]
    ranges = np.array([model.actuator(n).ctrlrange for n in continuous])
    if not np.allclose(ranges, ranges[0]) or not np.isclose(-ranges[0, 0], ranges[0, 1]):
        raise ModelError(f"the continuous joints {continuous} need one symmetric actuator range; got {ranges.tolist()}")
    return KinematicLimits(
        position_lower=position.lower,
        position_upper=position.upper,
        velocity=jaco2.velocity_limits(model),
        acceleration=np.full(6, ACCELERATION_LIMIT_RAD_S2),
        jerk=np.full(6, JERK_LIMIT_RAD_S3),
        winding_rad=float(ranges[0, 1]),
    )
