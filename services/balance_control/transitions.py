"""Support-mode state machine (seed 1 Fig. 3, Table 2) and the transition motions of seed 2 §4.2 and §4.4.

double -> single: shift the CoM over the supporting foot with both feet fixed, then lift the free
foot; single -> double: set the free foot parallel to the ground (over its landing place), then
lower it. The balancer (the QP) runs throughout; this module only says, each period, which feet
are fixed, which polygon bounds the CoM and where the free foot should go.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from services.balance_control.support import SIDES, FootPose, Mode, Polygon, other


class Phase(str, enum.Enum):
    """What the balancer is doing now."""

    DOUBLE = "double"
    SHIFT = "shift"  # CoM moving over the support foot, both feet fixed
    LIFT = "lift"  # free foot rising, flat
    SINGLE = "single"  # one-leg stand, free leg imitates
    FLATTEN = "flatten"  # free foot turned parallel to the ground over its landing place
    LOWER = "lower"  # free foot going down, flat
    WALK = "walk"  # gait generator in charge


class SwingTarget(NamedTuple):
    """Where a free foot should be: world pose, feed-forward velocity [m/s] and the speed cap [m/s]."""

    side: str
    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    max_speed: float


class TickPlan(NamedTuple):
    """The balancer's constraint set for one control period.

    fixed: feet held by equality constraints (6D). polygon: feet whose hull (shrunk by margin_m)
    bounds the CoM, None for no CoM inequality. com_target/com_velocity: optional CoM xy task.
    clearance: a free foot kept above the ground. imitate_legs: leg joints follow the targets.
    com_height: CoM height task [m]; com_weight: CoM task weight (None: the controller's default).
    swing_hard: the free foot's twist is an equality (walking) rather than a weighted task.
    """

    phase: Phase
    fixed: tuple[str, ...]
    polygon: tuple[str, ...] | None
    margin_m: float
    com_target: np.ndarray | None = None
    com_velocity: np.ndarray | None = None
    swing: SwingTarget | None = None
    clearance: str | None = None
    imitate_legs: bool = True
    com_height: float | None = None
    com_weight: float | None = None
    swing_hard: bool = False


class Snapshot(NamedTuple):
    """The QP model's state the machine decides on: CoM [m], feet poses and a polygon builder."""

    com: np.ndarray
    feet: dict[str, FootPose]
    polygon: Callable[[tuple[str, ...]], Polygon]


@dataclass(frozen=True)
class TransitionSettings:
    """Attributes (lengths [m], times [s], speeds [m/s], angles [rad]):
    margin_double_m / margin_single_m: support polygon shrink in double / single support.
    settle_s: the CoM stays inside the single-support polygon this long before the foot lifts.
    lift_height_m: free-foot height after lifting; clearance_m: lowest free-foot height in single support.
    swing_speed: free-foot speed cap; com_speed: CoM shift speed cap.
    stance_width_m: sole-site distance of the feet after landing.
    flat_tol_rad / place_tol_m / touch_m: end tests of FLATTEN (tilt, xy) and LOWER (height).
    single_com_weight: weight of the pull of the CoM toward the support foot's centre in single support.
    """

    margin_double_m: float = 0.01
    margin_single_m: float = 0.02
    settle_s: float = 0.4
    lift_height_m: float = 0.025
    clearance_m: float = 0.012
    swing_speed: float = 0.08
    com_speed: float = 0.03
    stance_width_m: float = 0.1
    flat_tol_rad: float = 0.02
    place_tol_m: float = 0.004
    single_com_weight: float = 10.0
    touch_m: float = 0.0005


def mode_from_contacts(left: bool, right: bool, current: Mode) -> Mode:
    """Seed 1 Table 2: FSR (left, right) = (1, 1) both, (1, 0) left, (0, 1) right, (0, 0) no contact -> keep."""
    if left and right:
        return Mode.DOUBLE
    if left:
        return Mode.LEFT
    if right:
        return Mode.RIGHT
    return current


def flat(rotation: np.ndarray) -> np.ndarray:
    """The yaw-only rotation with the same heading: the foot parallel to the ground."""
    yaw = np.arctan2(rotation[1, 0], rotation[0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def tilt(rotation: np.ndarray) -> float:
    """Angle [rad] between a foot's z axis and the world's vertical."""
    return float(np.arccos(np.clip(rotation[2, 2], -1.0, 1.0)))


class SupportMachine:
    """Seed 1 Fig. 3 over the phases above: double <-> left, double <-> right; left <-> right goes through double."""

    def __init__(self, settings: TransitionSettings = TransitionSettings(), dt_s: float = 0.01) -> None:
        self.settings, self.dt = settings, dt_s
        self.phase = Phase.DOUBLE
        self.side: str | None = None  # supporting foot in single-support phases
        self._settled = 0.0
        self._swing_start: FootPose | None = None
        self._ground_z = 0.0

    @property
    def mode(self) -> Mode:
        """The support the robot is on now (transitions count as the mode they leave or keep)."""
        if self.phase in (Phase.LIFT, Phase.SINGLE, Phase.FLATTEN, Phase.LOWER):
            return Mode.LEFT if self.side == "left" else Mode.RIGHT
        return Mode.WALKING if self.phase == Phase.WALK else Mode.DOUBLE

    def _double(self) -> TickPlan:
        return TickPlan(Phase.DOUBLE, SIDES, SIDES, self.settings.margin_double_m)

    def update(self, requested: Mode, snap: Snapshot) -> TickPlan:
        """Advance the machine one period toward the requested mode and return its constraint set."""
        s = self.settings
        if self.phase == Phase.DOUBLE:
            if requested in (Mode.LEFT, Mode.RIGHT):
                self.phase, self.side, self._settled = Phase.SHIFT, requested.value, 0.0
                self._ground_z = float(np.mean([f.position[2] for f in snap.feet.values()]))
            else:
                return self._double()
        side = self.side
        free = other(side)
        single = (side,)
        if self.phase == Phase.SHIFT:
            if requested.value != side:
                self.phase = Phase.DOUBLE
                return self._double()
            margin = snap.polygon(single).distance_inside(snap.com) - s.margin_single_m
            self._settled = self._settled + self.dt if margin >= 0 else 0.0
            if self._settled < s.settle_s:
                target = snap.polygon(single).centroid()
                return TickPlan(Phase.SHIFT, SIDES, single, s.margin_single_m, com_target=target, imitate_legs=False)
            self.phase, self._swing_start = Phase.LIFT, snap.feet[free]
        if self.phase == Phase.LIFT:
            start = self._swing_start
            goal = start.position + np.array([0.0, 0.0, s.lift_height_m])
            if requested.value != side:
                self.phase = Phase.FLATTEN
            elif snap.feet[free].position[2] >= goal[2] - 0.002:
                self.phase = Phase.SINGLE
            else:
                swing = SwingTarget(free, goal, flat(start.rotation), np.zeros(3), s.swing_speed)
                return TickPlan(Phase.LIFT, single, single, s.margin_single_m, swing=swing, imitate_legs=False)
        if self.phase == Phase.SINGLE:
            if requested.value == side:
                # a weak pull of the CoM to the foot's centre keeps a margin against servo compliance
                return TickPlan(Phase.SINGLE, single, single, s.margin_single_m, clearance=free,
                                com_target=snap.polygon(single).centroid(), com_weight=s.single_com_weight)
            self.phase = Phase.FLATTEN
        stance = snap.feet[side]
        sign = 1.0 if free == "left" else -1.0
        land = stance.position + stance.rotation[:, 1] * sign * s.stance_width_m
        rot = flat(stance.rotation)
        foot = snap.feet[free]
        if self.phase == Phase.FLATTEN:
            high = self._ground_z + max(s.lift_height_m, foot.position[2] - self._ground_z)
            goal = np.array([land[0], land[1], high])
            if tilt(foot.rotation) < s.flat_tol_rad and np.linalg.norm(foot.position[:2] - land[:2]) < s.place_tol_m:
                self.phase = Phase.LOWER
            else:
                swing = SwingTarget(free, goal, rot, np.zeros(3), s.swing_speed)
                return TickPlan(Phase.FLATTEN, single, single, s.margin_single_m, swing=swing,
                                clearance=free, imitate_legs=False)
        if self.phase == Phase.LOWER:
            if foot.position[2] - self._ground_z > s.touch_m:
                goal = np.array([land[0], land[1], self._ground_z])
                swing = SwingTarget(free, goal, rot, np.zeros(3), 0.5 * s.swing_speed)
                return TickPlan(Phase.LOWER, single, single, s.margin_single_m, swing=swing, imitate_legs=False)
            self.phase, self.side = Phase.DOUBLE, None
            return self._double()
        raise RuntimeError(f"unreachable phase {self.phase}")
