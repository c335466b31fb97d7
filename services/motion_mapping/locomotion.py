"""Locomotion mapping (seed 2 §3.5, eqs. 24-33): body turn and displacement between locomotion loops.

All vectors are projected on the horizontal plane (normal ``up``, the Kinect's y by default).
The human base frame of the previous loop has X forward (N'_pLT = up x V'_p17-21, eq. 25),
Y to the left (-V'_p17-21: the seed's hip vector points left -> right, and eq. 33 with eq. 30's
angle measured from -V'_p17-21 gives Δy > 0 to the left) and Z up, so ω > 0 is a
counterclockwise turn seen from above, as the seed says. The seed gives no values for ω0, d0 or
the loop length; the defaults below are ours.

Heading window (``LocomotionSettings.heading_window_s``, 0 = the seed): eq. 24 compares the hip
line of two single frames, but a walking person's hips swing ±7° about the way they go (DeepMimic
walk), and loop starts 1 s apart fall at different phases of a 1.27 s gait cycle, so each loop's ω
was off by up to 0.22 rad on a straight walk (``deepmimic:walk:cycles=4``, noise on: the robot
ended that 5 m walk turned 0.17 rad; with W = 1 s, -0.05 rad). With a window W > 0 the heading of a loop start is the mean of the hip line's
angle over the last W seconds (unwrapped frame to frame, so a spin faster than half a turn a loop
is not folded back into (-π, π]), and that mean direction also orients the loop's base frame
(eqs. 25, 29-33). The price: a turn is reported about W/2 later.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from shared.skeleton import JOINT_INDEX as J


@dataclass(frozen=True)
class LocomotionSettings:
    """Attributes:
    omega0_rad: turn threshold ω0 [rad].
    d0_m: displacement threshold d0 [m], met by both feet.
    loop_period_s: length of a locomotion loop [s] (a whole number of motion loops).
    up: the vertical in the skeleton's frame.
    heading_window_s: 0: a loop start's heading is its hip line (eq. 24); > 0: the mean hip-line
        angle over this many seconds before it (module docstring).
    """

    omega0_rad: float = 0.26
    d0_m: float = 0.10
    loop_period_s: float = 1.0
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    heading_window_s: float = 0.0

    def __post_init__(self) -> None:
        if not (self.omega0_rad > 0 and self.d0_m > 0 and self.loop_period_s > 0):
            raise ValueError(f"omega0_rad, d0_m and loop_period_s must be > 0, got {self}")
        if not self.heading_window_s >= 0:
            raise ValueError(f"heading_window_s must be >= 0 [s], got {self.heading_window_s}")


class LocomotionStep(NamedTuple):
    """What happened between two locomotion loops, in the previous loop's human base frame.

    Attributes:
        omega_rad: body turn ω (eq. 27) [rad], counterclockwise > 0.
        dx_m, dy_m: SpineBase displacement Δx (forward), Δy (left) (eqs. 32-33) [m].
        d_left_m, d_right_m: horizontal displacement of each foot [m].
        turn, move: ω0 met; d0 met by both feet.
    """

    omega_rad: float
    dx_m: float
    dy_m: float
    d_left_m: float
    d_right_m: float
    turn: bool
    move: bool

    @property
    def walk(self) -> bool:
        return self.turn or self.move

    def reason(self, settings: LocomotionSettings) -> str:
        parts = []
        if self.turn:
            parts.append(f"|ω| {abs(self.omega_rad):.3f} rad >= ω0 {settings.omega0_rad:.3f}")
        if self.move:
            parts.append(f"both feet moved ({self.d_left_m:.3f}, {self.d_right_m:.3f} m) >= d0 {settings.d0_m:.3f}")
        return "; ".join(parts) or "below ω0 and d0"


def _flat(v: np.ndarray, up: np.ndarray) -> np.ndarray:
    return v - np.dot(v, up) * up


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """arccos of the normalised dot product, computed as atan2 (same value, better conditioned)."""
    return float(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))


def _reference(up: np.ndarray) -> np.ndarray:
    """A fixed horizontal unit vector the hip-line angles are measured from."""
    e = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    e = _flat(e, up)
    return e / np.linalg.norm(e)


def hip_angle(positions: np.ndarray, up: np.ndarray) -> float:
    """The hip line's (HipLeft -> HipRight) angle about ``up`` from ``_reference`` (right-handed) [rad]."""
    v = _flat(positions[J["HipRight"]] - positions[J["HipLeft"]], up)
    e = _reference(up)
    return float(np.arctan2(np.dot(up, np.cross(e, v)), np.dot(e, v)))


def _direction(angle: float, up: np.ndarray) -> np.ndarray:
    """The horizontal unit vector at ``angle`` about ``up`` from ``_reference``."""
    e = _reference(up)
    return np.cos(angle) * e + np.sin(angle) * np.cross(up, e)


def locomotion_step(previous: np.ndarray, current: np.ndarray, settings: LocomotionSettings = LocomotionSettings(),
                    headings: tuple[float, float] | None = None) -> LocomotionStep:
    """Eqs. 24-33 between the (25, 3) skeletons at the starts of two locomotion loops.

    ``headings``: the two loop starts' hip-line angles (``hip_angle``; e.g. window means, see the
    module docstring) used instead of the frames' own hip lines: ω is their difference and the
    previous one orients the base frame.
    """
    up = np.asarray(settings.up, dtype=float)
    up = up / np.linalg.norm(up)
    if headings is None:
        vp = _flat(previous[J["HipRight"]] - previous[J["HipLeft"]], up)  # V'_p17-21
        vc = _flat(current[J["HipRight"]] - current[J["HipLeft"]], up)  # V'_c17-21
        n_plt = np.cross(up, vp)  # eq. 25: the previous base frame's X axis
        omega = _angle(vc, vp)  # eq. 24
        if _angle(vc, n_plt) > np.pi / 2:  # eqs. 26-27
            omega = -omega
    else:
        vp = _direction(headings[0], up)
        n_plt = np.cross(up, vp)
        omega = float(headings[1] - headings[0])
    vpc = _flat(current[J["SpineBase"]] - previous[J["SpineBase"]], up)  # V'_p-c
    dist = float(np.linalg.norm(vpc))  # eq. 28
    if dist > 0.0:
        phi = np.pi - _angle(vpc, vp)  # eq. 30
        if _angle(vpc, n_plt) > np.pi / 2:  # eqs. 29, 31
            phi = -phi
        dx, dy = dist * np.sin(phi), dist * np.cos(phi)  # eqs. 32-33
    else:
        dx = dy = 0.0
    d_l = float(np.linalg.norm(_flat(current[J["FootLeft"]] - previous[J["FootLeft"]], up)))
    d_r = float(np.linalg.norm(_flat(current[J["FootRight"]] - previous[J["FootRight"]], up)))
    return LocomotionStep(
        omega_rad=float(omega), dx_m=float(dx), dy_m=float(dy), d_left_m=d_l, d_right_m=d_r,
        turn=abs(omega) >= settings.omega0_rad, move=d_l >= settings.d0_m and d_r >= settings.d0_m,
    )


class LocomotionLoop:
    """Cuts the motion loops into locomotion loops and compares each loop's start with the previous one."""

    def __init__(self, settings: LocomotionSettings = LocomotionSettings()) -> None:
        self.settings = settings
        self._start: float | None = None
        self._ref: np.ndarray | None = None
        self._up = np.asarray(settings.up, dtype=float) / np.linalg.norm(settings.up)
        self._angles: deque[tuple[float, float]] = deque()  # (time, unwrapped hip angle) within the heading window
        self._ref_heading: float | None = None

    def _heading(self, positions: np.ndarray, time_s: float) -> float | None:
        """Record this frame's hip angle (unwrapped against the last) and return the window's mean, or
        None without a window."""
        window = self.settings.heading_window_s
        if window <= 0:
            return None
        a = hip_angle(positions, self._up)
        if self._angles:
            last = self._angles[-1][1]
            a = last + math.remainder(a - last, 2 * math.pi)
        self._angles.append((time_s, a))
        while self._angles[0][0] < time_s - window + 1e-9:
            self._angles.popleft()
        return sum(v for _, v in self._angles) / len(self._angles)

    @property
    def reference(self) -> np.ndarray | None:
        """The skeleton at the start of the current locomotion loop (None before the first frame)."""
        return self._ref

    def feet_moved(self, current: np.ndarray) -> tuple[float, float]:
        """Horizontal displacement [m] of each foot since the current loop started (0 before the first)."""
        if self._ref is None:
            return 0.0, 0.0
        up = np.asarray(self.settings.up, dtype=float)
        up = up / np.linalg.norm(up)
        return tuple(
            float(np.linalg.norm(_flat(current[J[f]] - self._ref[J[f]], up))) for f in ("FootLeft", "FootRight")
        )

    def step(self, positions: np.ndarray, time_s: float) -> LocomotionStep | None:
        """Feed one motion loop; returns the step when a new locomotion loop starts, else None."""
        heading = self._heading(positions, time_s)
        if self._start is None:
            self._start, self._ref, self._ref_heading = time_s, np.array(positions, dtype=float), heading
            return None
        if time_s - self._start < self.settings.loop_period_s - 1e-9:
            return None
        headings = None if heading is None else (self._ref_heading, heading)
        out = locomotion_step(self._ref, positions, self.settings, headings)
        self._start, self._ref, self._ref_heading = time_s, np.array(positions, dtype=float), heading
        return out
