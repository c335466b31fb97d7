"""The mapped targets as a robot with only joint-speed limits could follow them in real time.

The mapping alone (``similarity.align_lower_torso``) judges each frame's joint angles as if the
robot reached them at once. A real NAO's joints have vendor maximum speeds (``nao.velocity_limits``:
4.2 rad/s at the hip rolls, 8.3 at the shoulder pitches, 24.6 at the wrists), and a person's arm in
the DeepMimic dance_a clip moves its ShoulderPitch target by up to 0.8 rad in one 30 Hz frame
(24 rad/s). ``follow`` moves each joint toward the latest target as fast as its limit allows, with
no balance, no servo lag and no look-ahead (imitation in real time cannot see the next frame), so
the similarity of its angles is what a controller of that robot could show of the mapping: below
the mapping-only figure wherever the person moves faster than the joints, and the robot's own
figure's ceiling but for the torso and head links, which the robot is judged on at its measured
tilt rather than the person's.

The answer to frame k is the follower's state when frame k + 1 arrives, the evaluation's rule for
the robot (its state just before the next frame). Written here because it is a few lines of
clipping per frame; no library models "a joint moving at its speed limit toward a moving target".
"""

from __future__ import annotations

import numpy as np

from shared.robots.nao import NAO_JOINTS, joint_limits, velocity_limits


def follow(times_s: np.ndarray, targets: np.ndarray, vmax: np.ndarray, start: np.ndarray,
           lower: np.ndarray | None = None, upper: np.ndarray | None = None) -> np.ndarray:
    """The followed angles, one row per target frame.

    Args:
        times_s: (F,) arrival times of the target frames [s], non-decreasing.
        targets: (F, J) joint targets [rad]; NaN: that joint keeps its last target (the frame does
            not set it).
        vmax: (J,) speed limit per joint [rad/s], > 0.
        start: (J,) the angles before the first frame [rad], finite.
        lower, upper: (J,) joint limits [rad] the targets are clipped to (None: not clipped).
    Returns:
        (F, J) the angles when the next frame arrives [rad]; the last frame is followed for the
        median interval between frames (none: it is reached at once).
    Raises:
        ValueError: on shapes that do not match, times that go back, or a limit that is not > 0.
    """
    times_s, targets = np.asarray(times_s, dtype=float), np.asarray(targets, dtype=float)
    vmax, q = np.asarray(vmax, dtype=float), np.array(start, dtype=float)
    if targets.ndim != 2 or times_s.shape != (targets.shape[0],) or vmax.shape != (targets.shape[1],) or q.shape != vmax.shape:
        raise ValueError(f"times {times_s.shape}, targets {targets.shape}, vmax {vmax.shape} and start {q.shape} "
                         "must be (F,), (F, J), (J,), (J,)")
    if not np.all(vmax > 0) or not np.all(np.isfinite(q)):
        raise ValueError("vmax must be > 0 and start finite for every joint")
    steps = np.diff(times_s)
    if np.any(steps < 0):
        raise ValueError(f"target times go back at frame {int(np.argmax(steps < 0)) + 1}")
    last = float(np.median(steps)) if steps.size else np.inf
    intervals = np.append(steps, last)
    goal = q.copy()
    out = np.empty_like(targets)
    for k in range(len(targets)):
        row = targets[k]
        goal = np.where(np.isfinite(row), row, goal)
        if lower is not None:
            goal = np.clip(goal, lower, upper)
        reach = vmax * intervals[k]
        q = q + np.clip(goal - q, -reach, reach)
        out[k] = q
    return out


def follow_nao(times_s: np.ndarray, targets: np.ndarray, start: np.ndarray, vmax: np.ndarray | None = None) -> np.ndarray:
    """``follow`` for the NAO: targets and ``start`` in NAO_JOINTS order, clipped to the NAO's joint
    limits; ``vmax`` [rad/s] per joint, default the vendor's maximum speeds."""
    lim = joint_limits()
    if vmax is None:
        vendor = velocity_limits()
        vmax = np.array([vendor[n] for n in NAO_JOINTS])
    return follow(times_s, targets, vmax, start, np.array([lim[n][0] for n in NAO_JOINTS]),
                  np.array([lim[n][1] for n in NAO_JOINTS]))
