"""Support-mode state machine (seed 1 Fig. 3, Table 2) and the transition motions of seed 2 §4.2 and §4.4.

double -> single: shift the CoM over the supporting foot with both feet fixed, then lift the free
foot. The shift follows a minimum-jerk (quintic) CoM path from where the CoM is to the support
sole's centre, fed forward to the QP, over the shortest time whose cart-table ZMP excursion
(h/g times the path's peak acceleration) stays within shift_zmp_m: ~0.62 s for the NAO's 5 cm
shift with 2 cm (the former capped-speed feedback shift at 3 cm/s plus a 0.4 s settle took ~2 s).
During the shift both feet carry the robot, so the CoM is bounded by the double-support polygon.
The lift starts as soon as the CoM has stayed inside the shrunk single-support polygon for
settle_s, and the CoM path goes on to its end during the lift (and into single support if the
foot is up first): waiting for the path's end let the unloaded free foot roll on its edge by
2-3 mm in physics. The free foot rises on a quintic path too (peak speed swing_speed), so neither
the CoM nor the foot starts or stops with a jump in velocity (a CoM stopped dead at the end of
the lift put the cart-table ZMP 8 cm beyond the CoM). The paths are hand-written quintics (a few
lines; the gait module uses the same profile) rather than a trajectory library.
single -> double: set the free foot parallel to the ground (over its landing place), then
lower it, the last touch_slow_m slowly, with the CoM held over the stance sole's centre (a CoM
left free drifted ~10 mm toward the free foot while it was lowered and the foot caught the body's
swing: the stance foot rolled onto its inner edge, the physical CoM ~30 mm outside the contacts).
With a measured torso pose the lowering ends when the MEASURED foot is down (the model's foot
reaches the ground ~40 ms before the robot's, whose stance leg sags), pressing the model's foot up
to press_max_m below the ground; without one it ends on the model's foot height. The balancer (the QP) runs throughout; this module only says, each period, which feet
are fixed, which polygon bounds the CoM and where the free foot should go.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from services.balance_control.support import SIDES, FootPose, Mode, Polygon, other

GRAVITY = 9.81  # [m/s^2]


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
    """The QP model's state the machine decides on: CoM [m], feet poses and a polygon builder;
    measured_height: each foot's lowest sole corner above the ground [m] in the MEASURED robot
    (forward kinematics of the measured joints and torso pose), None without a measured torso pose."""

    com: np.ndarray
    feet: dict[str, FootPose]
    polygon: Callable[[tuple[str, ...]], Polygon]
    measured_height: dict[str, float] | None = None
    one_foot_centre: Callable[[str], np.ndarray] | None = None

    def centre(self, side: str) -> np.ndarray:
        """Where the CoM goes over one sole [m, ground xy]: ``one_foot_centre`` (the controller's,
        within the stance ankle's torque reach) or the sole's centre."""
        if self.one_foot_centre is not None:
            return self.one_foot_centre(side)
        return self.polygon((side,)).centroid()


@dataclass(frozen=True)
class TransitionSettings:
    """Attributes (lengths [m], times [s], speeds [m/s], angles [rad]):
    margin_double_m / margin_single_m: support polygon shrink in double / single support.
    settle_s: the CoM stays inside the shrunk single-support polygon this long before the foot lifts.
    landed_settle_s: after a foot is set down, the robot stands this long on both feet before a new
    shift to one foot may begin [s]. Following deepmimic walk at 0.3 speed (the person's single
    supports back to back), the robot set one foot down and began shifting onto it at once, still
    rocking on its soles' edges, lifted the other and fell (2 of 9 runs at 0.25-0.4 speed, noise
    seeds 0-2, after BalanceSettings.ankle_torque_share); with 0.3 s, 0 of 9, and the four
    development clips at speed 1 (seed 0) are unchanged. 0: shift at once.
    shift_zmp_m: largest cart-table ZMP excursion from the CoM path [m] during the shift (sets its
    duration; 3 and 3.5 cm, a 0.51 / 0.47 s shift, changed no clip's single-support figures by more
    than .001 and put the physical CoM 37-59 mm outside the feet on walk and dance_a,
    scripts/bench_imitation_inprocess.py --set transitions.shift_zmp_m=..., noise seeds 0-2);
    shift_min_s / shift_max_s: bounds on the shift's duration [s]; com_height_m: the
    cart-table height used for it [m] (the NAO's CoM above its soles).
    lift_height_m: free-foot height after lifting; clearance_m: lowest free-foot height in single support.
    swing_speed: free-foot peak speed lifting, speed cap placing; lower_speed: its speed cap lowering
    (0.1 as before: 0.04 did not keep the physical CoM inside the contact polygon at touch-down).
    stance_width_m: sole-site distance of the feet after landing.
    flat_tol_rad / place_tol_m / touch_m: end tests of FLATTEN (tilt, xy) and LOWER (the model's
    foot height, used without a measured pose); touch_measured_m: LOWER ends when the measured foot's
    lowest corner is this close to the ground [m]; press_max_m: the model's foot goes at most this far
    below the ground meanwhile [m]; touch_slow_m / touch_speed: the last touch_slow_m of the lowering
    run at touch_speed [m/s].
    single_com_weight: weight of the pull of the CoM toward the support foot's centre in single support;
    place_com_weight: the same while the free foot is set flat and lowered (FLATTEN, LOWER).
    """

    margin_double_m: float = 0.01
    margin_single_m: float = 0.02
    settle_s: float = 0.05
    landed_settle_s: float = 0.3
    shift_zmp_m: float = 0.02
    shift_min_s: float = 0.25
    shift_max_s: float = 1.5
    com_height_m: float = 0.26
    lift_height_m: float = 0.025
    clearance_m: float = 0.012
    swing_speed: float = 0.2
    lower_speed: float = 0.1
    stance_width_m: float = 0.1
    flat_tol_rad: float = 0.02
    place_tol_m: float = 0.004
    single_com_weight: float = 10.0
    place_com_weight: float = 100.0
    touch_m: float = 0.0005
    touch_measured_m: float = 0.0003
    touch_slow_m: float = 0.005
    touch_speed: float = 0.02
    press_max_m: float = 0.01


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
        self._shift: tuple[np.ndarray, np.ndarray, float] | None = None  # CoM path: from, to [m], duration [s]
        self._shift_t = 0.0
        self._lift_t, self._lift_s = 0.0, 1.0
        self._swing_start: FootPose | None = None
        self._ground_z = 0.0
        self._since_landing = math.inf  # time in double support since a foot was last set down [s]

    @property
    def mode(self) -> Mode:
        """The support the robot is on now (transitions count as the mode they leave or keep)."""
        if self.phase in (Phase.LIFT, Phase.SINGLE, Phase.FLATTEN, Phase.LOWER):
            return Mode.LEFT if self.side == "left" else Mode.RIGHT
        return Mode.WALKING if self.phase == Phase.WALK else Mode.DOUBLE

    def _double(self) -> TickPlan:
        return TickPlan(Phase.DOUBLE, SIDES, SIDES, self.settings.margin_double_m)

    def shift_duration(self, distance_m: float) -> float:
        """Duration [s] of a quintic CoM shift over distance_m whose cart-table ZMP excursion
        (com_height / g x peak acceleration 5.7735 d / T^2) is shift_zmp_m, within the bounds."""
        s = self.settings
        t = math.sqrt(10.0 / math.sqrt(3.0) * abs(distance_m) * s.com_height_m / (GRAVITY * s.shift_zmp_m))
        return min(s.shift_max_s, max(s.shift_min_s, t))

    def _start_shift(self, snap: Snapshot, side: str) -> None:
        start = np.asarray(snap.com[:2], dtype=float).copy()
        goal = snap.centre(side)
        self._shift, self._shift_t = (start, goal, self.shift_duration(float(np.linalg.norm(goal - start)))), 0.0

    def _shift_path(self) -> tuple[np.ndarray, np.ndarray]:
        """The shift's CoM reference now: position [m] and velocity [m/s] (at rest at the goal once it ends)."""
        start, goal, duration = self._shift
        x = min(1.0, self._shift_t / duration)
        pos = start + (goal - start) * (x ** 3 * (10 - 15 * x + 6 * x * x))
        vel = (goal - start) * (30 * x * x * (1 - x) ** 2) / duration
        return pos, vel

    def update(self, requested: Mode, snap: Snapshot) -> TickPlan:
        """Advance the machine one period toward the requested mode and return its constraint set."""
        s = self.settings
        if self.phase == Phase.DOUBLE:
            self._since_landing += self.dt
            if requested in (Mode.LEFT, Mode.RIGHT) and self._since_landing >= s.landed_settle_s - 1e-9:
                self.phase, self.side, self._settled = Phase.SHIFT, requested.value, 0.0
                self._start_shift(snap, requested.value)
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
            self._shift_t += self.dt
            margin = snap.polygon(single).distance_inside(snap.com) - s.margin_single_m
            self._settled = self._settled + self.dt if margin >= 0 else 0.0
            if self._settled < s.settle_s - 1e-9:
                pos, vel = self._shift_path()
                return TickPlan(Phase.SHIFT, SIDES, SIDES, s.margin_double_m, com_target=pos, com_velocity=vel,
                                imitate_legs=False)
            self.phase, self._swing_start, self._lift_t = Phase.LIFT, snap.feet[free], 0.0
            self._lift_s = max(self.dt, 1.875 * s.lift_height_m / s.swing_speed)  # quintic, peak speed swing_speed
        if self.phase == Phase.LIFT:
            start = self._swing_start
            self._lift_t += self.dt
            x = min(1.0, self._lift_t / self._lift_s)
            rise = np.array([0.0, 0.0, s.lift_height_m])
            goal = start.position + rise * (x ** 3 * (10 - 15 * x + 6 * x * x))
            velocity = rise * (30 * x * x * (1 - x) ** 2) / self._lift_s
            if requested.value != side:
                self.phase = Phase.FLATTEN
            elif x >= 1.0 and snap.feet[free].position[2] >= start.position[2] + s.lift_height_m - 0.002:
                self.phase = Phase.SINGLE
            else:
                self._shift_t += self.dt
                pos, vel = self._shift_path()  # the CoM goes on to the sole's centre while the foot lifts
                swing = SwingTarget(free, goal, flat(start.rotation), velocity, s.swing_speed)
                return TickPlan(Phase.LIFT, single, single, s.margin_single_m, com_target=pos, com_velocity=vel,
                                swing=swing, imitate_legs=False)
        if self.phase == Phase.SINGLE:
            if requested.value == side:
                if self._shift is not None and self._shift_t < self._shift[2]:
                    self._shift_t += self.dt  # the shift's path has not ended: the CoM follows it to rest
                    pos, vel = self._shift_path()
                    return TickPlan(Phase.SINGLE, single, single, s.margin_single_m, clearance=free,
                                    com_target=pos, com_velocity=vel)
                # a weak pull of the CoM to the foot's centre keeps a margin against servo compliance
                return TickPlan(Phase.SINGLE, single, single, s.margin_single_m, clearance=free,
                                com_target=snap.centre(side), com_weight=s.single_com_weight)
            self.phase = Phase.FLATTEN
        stance = snap.feet[side]
        sign = 1.0 if free == "left" else -1.0
        land = stance.position + stance.rotation[:, 1] * sign * s.stance_width_m
        rot = flat(stance.rotation)
        foot = snap.feet[free]
        hold = snap.centre(side)  # the CoM stays over the stance sole while the foot is placed
        if self.phase == Phase.FLATTEN:
            high = self._ground_z + max(s.lift_height_m, foot.position[2] - self._ground_z)
            goal = np.array([land[0], land[1], high])
            if tilt(foot.rotation) < s.flat_tol_rad and np.linalg.norm(foot.position[:2] - land[:2]) < s.place_tol_m:
                self.phase = Phase.LOWER
            else:
                swing = SwingTarget(free, goal, rot, np.zeros(3), s.swing_speed)
                return TickPlan(Phase.FLATTEN, single, single, s.margin_single_m, swing=swing,
                                clearance=free, imitate_legs=False, com_target=hold, com_weight=s.place_com_weight)
        if self.phase == Phase.LOWER:
            height = foot.position[2] - self._ground_z
            measured = None if snap.measured_height is None else snap.measured_height[free]
            if measured is None:
                down = height <= s.touch_m
            else:  # the measured foot decides: the model's foot reaches the ground before the sagging robot's
                down = measured <= s.touch_measured_m or height <= -s.press_max_m
            if not down:
                speed = s.lower_speed if height > s.touch_slow_m else s.touch_speed
                goal = np.array([land[0], land[1], self._ground_z - (s.press_max_m if measured is not None else 0.0)])
                swing = SwingTarget(free, goal, rot, np.zeros(3), speed)
                return TickPlan(Phase.LOWER, single, single, s.margin_single_m, swing=swing, imitate_legs=False,
                                com_target=hold, com_weight=s.place_com_weight)
            self.phase, self.side, self._since_landing = Phase.DOUBLE, None, 0.0
            return self._double()
        raise RuntimeError(f"unreachable phase {self.phase}")
