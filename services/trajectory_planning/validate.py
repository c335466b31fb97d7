"""Refuse bad Jaco2 waypoints with a typed reason; unwrap continuous joints so moves take the short way
(or the long way when the short one would wind a joint beyond its range)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np

from services.trajectory_planning import kernels
from services.trajectory_planning.limits import KinematicLimits
from shared.errors import MimicError
from shared.robots.jaco2 import JACO2_JOINTS

Reason = Literal["shape", "non_finite", "position_limit", "jump", "state"]
REASONS: tuple[str, ...] = ("shape", "non_finite", "position_limit", "jump", "state")


class WaypointError(MimicError):
    """Waypoints (or the joint state they start from) were refused.

    Attributes:
        reason: one of REASONS, for counting rejections by kind.
        index: the offending waypoint row (None for shape errors and the joint state).
        joint: the offending joint name (None where not joint-specific).
    """

    def __init__(self, reason: Reason, message: str, index: int | None = None, joint: str | None = None):
        self.reason, self.index, self.joint = reason, index, joint
        super().__init__(f"{reason}: {message}")


@dataclass(frozen=True)
class ValidationSettings:
    """Plausibility bounds.

    Attributes:
        max_step_rad: largest change of any joint between consecutive waypoints [rad] (after
            unwrapping). The reach policy moves each joint at most 0.15 rad per step; 0.6 rad leaves 4×
            margin and still catches a sign flip or a degree/radian mix-up.
        max_start_step_rad: largest change from the current joint state to the first waypoint [rad];
            the robot may start away from the policy's start pose, so this is looser.
        limit_tolerance_rad: how far beyond a position limit a waypoint may lie (rounding) [rad].
    """

    max_step_rad: float = 0.6
    max_start_step_rad: float = math.pi
    limit_tolerance_rad: float = 1e-9

    def __post_init__(self) -> None:
        if not (self.max_step_rad > 0 and self.max_start_step_rad > 0 and self.limit_tolerance_rad >= 0):
            raise ValueError(f"ValidationSettings needs positive step bounds and a tolerance ≥ 0; got {self}")


def _vector(values: object, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.shape != (6,):
        raise WaypointError("state", f"{what} needs 6 values (joint_1..joint_6); got shape {array.shape}")
    if not all(map(math.isfinite, array.tolist())):  # six numbers: cheaper in Python than isfinite + all
        raise WaypointError("state", f"{what} must be finite; got {array.tolist()}")
    return array


@lru_cache(maxsize=32)
def _bounds(limits: KinematicLimits, tol: float) -> tuple[np.ndarray, np.ndarray, tuple[float, ...]]:
    """(lower − tol, upper + tol) with ±inf replaced by ±the largest double, and the winding bound per joint.

    Comparing against finite bounds makes one `lower ≤ q ≤ upper` test also refuse NaN and ±inf, so the
    common case (everything fine) costs three ufuncs; the error paths then name the culprit as before.
    Cached per limits object (KinematicLimits hashes by identity and its arrays are read-only).
    """
    big = np.finfo(np.float64).max
    lower = np.maximum(limits.position_lower - tol, -big)
    upper = np.minimum(limits.position_upper + tol, big)
    wind = tuple(limits.winding_rad + tol if c else math.inf for c in limits.continuous.tolist())
    lower.setflags(write=False)
    upper.setflags(write=False)
    return lower, upper, wind


def _check_limits(q: np.ndarray, limits: KinematicLimits, tol: float, what: str, rows: np.ndarray | None) -> None:
    bad = (q < limits.position_lower - tol) | (q > limits.position_upper + tol)
    if np.any(bad):
        row, col = np.argwhere(bad.reshape(-1, 6))[0]
        value = q.reshape(-1, 6)[row, col]
        lo, hi = limits.position_lower[col], limits.position_upper[col]
        where = f"waypoint {row}" if rows is not None else what
        raise WaypointError(
            "position_limit" if rows is not None else "state",
            f"{where}: {JACO2_JOINTS[col]} = {value:.4f} rad ({math.degrees(value):.1f}°) is outside "
            f"[{lo:.4f}, {hi:.4f}] rad ([{math.degrees(lo):.1f}°, {math.degrees(hi):.1f}°])",
            index=int(row) if rows is not None else None,
            joint=JACO2_JOINTS[col],
        )


def validate_state(
    position: object, velocity: object | None, limits: KinematicLimits, tolerance_rad: float = 1e-3
) -> tuple[np.ndarray, np.ndarray]:
    """Check the current joint state: 6 finite positions [rad] within limits (± tolerance) and velocities [rad/s].

    Returns:
        (position, velocity) as float arrays of shape (6,); velocity zeros when None.

    Raises:
        WaypointError: reason "state".
    """
    q = _vector(position, "current position [rad]")
    v = np.zeros(6) if velocity is None else _vector(velocity, "current velocity [rad/s]")
    lower, upper, wind = _bounds(limits, tolerance_rad)
    # Six numbers: the checks in Python floats are cheaper than numpy calls (same IEEE comparisons).
    if all(lo <= x <= hi and -w <= x <= w for x, lo, hi, w in zip(q.tolist(), lower.tolist(), upper.tolist(), wind)):
        return q, v
    _check_limits(q, limits, tolerance_rad, "current position", None)
    wound = limits.continuous & (np.abs(q) > limits.winding_rad + tolerance_rad)
    if np.any(wound):
        j = int(np.flatnonzero(wound)[0])
        raise WaypointError("state", f"current position: {JACO2_JOINTS[j]} = {q[j]:.4f} rad is wound beyond ±{limits.winding_rad:.4f} rad")
    return q, v


def unwrap_continuous(waypoints: np.ndarray, start: np.ndarray, continuous: np.ndarray) -> np.ndarray:
    """Re-express continuous joints so each waypoint lies within π of the one before (the first: of `start`).

    From 350° to 10° this gives 370°, i.e. the joint moves +20°, never −340°. Limited joints are unchanged.
    """
    step = np.empty_like(waypoints)
    np.subtract(waypoints[0], start, out=step[0])
    np.subtract(waypoints[1:], waypoints[:-1], out=step[1:])
    step += np.pi
    np.mod(step, 2.0 * np.pi, out=step)
    step -= np.pi  # in [-π, π)
    np.add.accumulate(step, axis=0, out=step)
    step += start
    return np.where(continuous, step, waypoints)


def fit_winding(waypoints: np.ndarray, start: np.ndarray, limits: KinematicLimits) -> tuple[np.ndarray, np.ndarray]:
    """Shift unwrapped continuous joints by whole turns so every waypoint lies within ±winding_rad.

    The short way from `start` is kept when it fits; otherwise the joint goes round the other way
    (the shift closest to the short way). Returns the waypoints and, per joint, the turns added.

    Raises:
        WaypointError: reason "position_limit" when a joint's waypoints span more than the winding range.
    """
    turns = np.zeros(6)
    if not np.isfinite(limits.winding_rad):
        return waypoints, turns
    w, two_pi, cont = limits.winding_rad, 2.0 * math.pi, limits.continuous
    low, high = waypoints.min(axis=0), waypoints.max(axis=0)
    k_min = np.ceil((-w - low) / two_pi - 1e-12)
    k_max = np.floor((w - high) / two_pi + 1e-12)
    bad = cont & (k_min > k_max)
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise WaypointError(
            "position_limit",
            f"{JACO2_JOINTS[j]} sweeps {high[j] - low[j]:.3f} rad over the waypoints; it winds at most ±{w:.4f} rad",
            joint=JACO2_JOINTS[j],
        )
    turns = np.where(cont, np.minimum(np.maximum(0.0, k_min), k_max), 0.0)
    if not turns.any():
        return waypoints, turns
    return waypoints + two_pi * turns, turns


def validate_waypoints(
    waypoints: object,
    current_position: np.ndarray,
    limits: KinematicLimits,
    settings: ValidationSettings = ValidationSettings(),
) -> np.ndarray:
    """Check N×6 joint waypoints [rad] against the limits and return them with continuous joints unwrapped.

    Args:
        waypoints: N×6 joint angles [rad], joint_1..joint_6 per row, N ≥ 1.
        current_position: the joint state the motion starts from [rad] (already validated).
        limits: the arm's limits.
        settings: plausibility bounds.

    Returns:
        (N, 6) float array; continuous joints continuous from `current_position` (may leave [0, 2π)).

    Raises:
        WaypointError: reason "shape", "non_finite", "position_limit" or "jump", with the row and joint.
    """
    return validated_path(waypoints, current_position, limits, settings)[0][1:]


def validated_path(
    waypoints: object,
    current_position: np.ndarray,
    limits: KinematicLimits,
    settings: ValidationSettings = ValidationSettings(),
) -> tuple[np.ndarray, np.ndarray]:
    """`validate_waypoints`, returning what the planner needs next: the path and each step's size.

    Returns:
        points: (N + 1, 6) — `current_position`, then the validated, unwrapped waypoints (a
            transposed view of a joint-major (6, N + 1) array).
        step: (N,) the largest joint change into each waypoint [rad] (after unwrapping).

    Raises:
        WaypointError: as `validate_waypoints`.

    The usual case (every check holds, no winding to fit) is `kernels.check_path`, one compiled pass;
    otherwise each check is one test of the whole array, and only when it fails are the rows searched
    for the first culprit, so the errors (and their order: non-finite, limits, winding, jump) are as before.
    """
    try:
        w = np.asarray(waypoints, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise WaypointError("shape", f"waypoints must be an N×6 array of numbers: {error}") from None
    if w.ndim != 2 or w.shape[1] != 6 or w.shape[0] < 1:
        raise WaypointError("shape", f"waypoints must be N×6 (N ≥ 1, columns {', '.join(JACO2_JOINTS)}); got shape {w.shape}")
    lower, upper, _ = _bounds(limits, settings.limit_tolerance_rad)
    joint_major, step = np.empty((6, len(w) + 1)), np.empty(len(w))
    if kernels.check_path(np.ascontiguousarray(w), np.ascontiguousarray(current_position, dtype=np.float64), lower, upper,
                          limits.continuous, limits.winding_rad, settings.max_start_step_rad, settings.max_step_rad, joint_major, step):
        return joint_major.T, step  # the usual case, checked and unwrapped in one compiled pass
    if not (np.less_equal(lower, w) & np.less_equal(w, upper)).all():  # NaN and ±inf fail too (finite bounds)
        finite = np.isfinite(w)
        if not np.all(finite):
            row, col = np.argwhere(~finite)[0]
            raise WaypointError(
                "non_finite", f"waypoint {row}: {JACO2_JOINTS[col]} is {w[row, col]}", index=int(row), joint=JACO2_JOINTS[col]
            )
        _check_limits(w, limits, settings.limit_tolerance_rad, "waypoints", np.arange(len(w)))
    points = np.empty((6, len(w) + 1)).T  # joint-major in memory: per-waypoint maxima over joints are then cheap
    points[0] = current_position
    points[1:] = unwrap_continuous(w, current_position, limits.continuous)
    # Within ±winding_rad already (the usual case) means no turn to add: fit_winding would return 0 turns.
    reach = np.abs(points[1:]).max(axis=0).tolist()
    if all(r <= limits.winding_rad for r, c in zip(reach, limits.continuous.tolist()) if c):
        turns = None
    else:
        points[1:], turns = fit_winding(points[1:], current_position, limits)
    steps = np.abs(points[1:] - points[:-1])
    step = steps.max(axis=1)
    largest = step.tolist()
    if turns is None and largest[0] <= settings.max_start_step_rad and max(largest[1:], default=0.0) <= settings.max_step_rad:
        return points, step
    bounds = np.full((len(w), 6), settings.max_step_rad)
    bounds[0] = settings.max_start_step_rad + 2.0 * math.pi * np.abs(turns if turns is not None else 0.0)  # the long way round, when forced
    too_far = steps > bounds
    if np.any(too_far):
        row, col = np.argwhere(too_far)[0]
        since = "the current state" if row == 0 else f"waypoint {row - 1}"
        raise WaypointError(
            "jump",
            f"waypoint {row}: {JACO2_JOINTS[col]} moves {steps[row, col]:.3f} rad since {since}; "
            f"at most {bounds[row, col]:.3f} rad is plausible",
            index=int(row),
            joint=JACO2_JOINTS[col],
        )
    return points, step
