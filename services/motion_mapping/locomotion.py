"""Locomotion mapping (seed 2 §3.5, eqs. 24-33): body turn and displacement between locomotion loops.

All vectors are projected on the horizontal plane (normal ``up``, the Kinect's y by default).
The human base frame of the previous loop has X forward (N'_pLT = up x V'_p17-21, eq. 25),
Y to the left (-V'_p17-21: the seed's hip vector points left -> right, and eq. 33 with eq. 30's
angle measured from -V'_p17-21 gives Δy > 0 to the left) and Z up, so ω > 0 is a
counterclockwise turn seen from above, as the seed says. The seed gives no values for ω0, d0 or
the loop length; the defaults below are ours.
"""

from __future__ import annotations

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
    """

    omega0_rad: float = 0.26
    d0_m: float = 0.10
    loop_period_s: float = 1.0
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def __post_init__(self) -> None:
        if not (self.omega0_rad > 0 and self.d0_m > 0 and self.loop_period_s > 0):
            raise ValueError(f"omega0_rad, d0_m and loop_period_s must be > 0, got {self}")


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


def locomotion_step(previous: np.ndarray, current: np.ndarray, settings: LocomotionSettings = LocomotionSettings()) -> LocomotionStep:
    """Eqs. 24-33 between the (25, 3) skeletons at the starts of two locomotion loops."""
    up = np.asarray(settings.up, dtype=float)
    up = up / np.linalg.norm(up)
    vp = _flat(previous[J["HipRight"]] - previous[J["HipLeft"]], up)  # V'_p17-21
    vc = _flat(current[J["HipRight"]] - current[J["HipLeft"]], up)  # V'_c17-21
    n_plt = np.cross(up, vp)  # eq. 25: the previous base frame's X axis
    omega = _angle(vc, vp)  # eq. 24
    if _angle(vc, n_plt) > np.pi / 2:  # eqs. 26-27
        omega = -omega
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
        if self._start is None:
            self._start, self._ref = time_s, np.array(positions, dtype=float)
            return None
        if time_s - self._start < self.settings.loop_period_s - 1e-9:
            return None
        out = locomotion_step(self._ref, positions, self.settings)
        self._start, self._ref = time_s, np.array(positions, dtype=float)
        return out
