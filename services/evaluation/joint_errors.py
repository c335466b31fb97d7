"""Joint error table in seed 2 Table 1's form: average and maximum |error| per key joint, tagged by phase.

The phase of a frame is "D" (double support), "S" (single support) or "*" (mode switch: a
support change in progress, e.g. the frames between the human's lift and the robot's single
support); the tag says in which phase the maximum occurred.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

#: seed 2 Table 1's key joints, in its order
KEY_JOINTS: tuple[str, ...] = (
    "LShoulderPitch", "LShoulderRoll", "LElbowRoll", "LHipRoll", "LHipPitch", "LKneePitch",
    "RShoulderPitch", "RShoulderRoll", "RElbowRoll", "RHipRoll", "RHipPitch", "RKneePitch",
)
PHASES = ("D", "S", "*")


class JointError(NamedTuple):
    """One row: joint, mean |error| [rad], max |error| [rad], phase of the maximum (D, S or *)."""

    joint: str
    mean_rad: float
    max_rad: float
    phase: str


def phases_from_modes(modes: Sequence[str], legs_enabled: Sequence[bool]) -> list[str]:
    """Per-frame phase from the mapper's modes: single support "S"; double support or walking "D",
    or "*" while the filter holds the legs (a foot is being lifted or moved: a switch in progress)."""
    out = []
    for mode, legs in zip(modes, legs_enabled):
        mode = getattr(mode, "value", mode)
        out.append("S" if str(mode).startswith("single") else "D" if legs else "*")
    return out


def joint_error_table(
    human: np.ndarray,
    robot: np.ndarray,
    joints: Sequence[str],
    phases: Sequence[str],
    key_joints: Sequence[str] = KEY_JOINTS,
) -> list[JointError]:
    """Rows of Table 1 from (T, J) human-model and robot angles [rad] named by ``joints``.

    Raises:
        ValueError: on mismatched shapes, an unknown phase, or a key joint not in ``joints``.
    """
    human, robot = np.asarray(human, dtype=float), np.asarray(robot, dtype=float)
    if human.shape != robot.shape or human.ndim != 2 or human.shape[1] != len(joints):
        raise ValueError(f"human and robot must both be (T, {len(joints)}); got {human.shape} and {robot.shape}")
    phases = list(phases)
    if len(phases) != human.shape[0] or any(p not in PHASES for p in phases):
        raise ValueError(f"phases must be {human.shape[0]} values from {PHASES}")
    index = {n: i for i, n in enumerate(joints)}
    missing = [k for k in key_joints if k not in index]
    if missing:
        raise ValueError(f"key joints {missing} are not among the angles' joints {list(joints)}")
    err = np.abs(human - robot)
    rows = []
    for k in key_joints:
        e = err[:, index[k]]
        t = int(np.argmax(e))
        rows.append(JointError(k, float(e.mean()), float(e[t]), phases[t]))
    return rows


def format_table(rows: Sequence[JointError]) -> str:
    """The rows as seed 2 prints Table 1 (scientific notation, phase tag after the maximum)."""
    lines = [f"{'Joint':<16}{'Average Error (rad)':>22}{'Maximum Error (rad)':>26}"]
    for r in rows:
        lines.append(f"{r.joint:<16}{r.mean_rad:>22.4e}{r.max_rad:>22.4e} ({r.phase})")
    return "\n".join(lines)
