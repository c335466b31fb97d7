"""100 Hz setpoint streamer: the (position, velocity) a sampled trajectory commands at a given time."""

from __future__ import annotations

import math
import time
from typing import Callable, NamedTuple

import numpy as np

from services.trajectory_planning.planner import Trajectory


class Setpoint(NamedTuple):
    """One command: joint positions [rad] and velocities [rad/s] for joint_1..joint_6, and the
    trajectory's acceleration there [rad/s²] (not sent: a plan that takes over from this setpoint
    starts with it, so the acceleration stays continuous and the jerk limited)."""

    index: int
    time_s: float
    position: np.ndarray
    velocity: np.ndarray
    finished: bool
    acceleration: np.ndarray


def setpoint_at(trajectory: Trajectory, elapsed_s: float) -> Setpoint:
    """The sample in force `elapsed_s` after the trajectory started (the latest sample not after it).

    Before the start this is the first sample; from the last sample on it holds the final position
    at zero velocity (`finished` is True), so a late or repeated tick never extrapolates.
    """
    last = len(trajectory.times_s) - 1
    if not math.isfinite(elapsed_s):
        raise ValueError(f"elapsed time must be finite [s]; got {elapsed_s}")
    # The 1e-9 keeps a tick that lands a rounding error before a sample time on that sample.
    index = min(max(int(math.floor(elapsed_s / trajectory.dt_s + 1e-9)), 0), last)
    finished = index == last
    velocity = np.zeros(6) if finished else trajectory.velocities[index]
    acceleration = np.zeros(6) if finished else trajectory.accelerations[index]
    return Setpoint(index, float(trajectory.times_s[index]), trajectory.positions[index], velocity, finished, acceleration)


class SetpointStreamer:
    """Follows one trajectory against a clock: `start()` once, then `current()` every 10 ms."""

    def __init__(self, trajectory: Trajectory, clock: Callable[[], float] = time.monotonic) -> None:
        self.trajectory, self._clock = trajectory, clock
        self._start_s: float | None = None

    @property
    def period_s(self) -> float:
        return self.trajectory.dt_s

    def start(self, at_s: float | None = None) -> None:
        """Start now (or at the given clock time [s])."""
        self._start_s = self._clock() if at_s is None else at_s

    def current(self) -> Setpoint:
        """The setpoint for the clock's present time; the first sample until `start()` is called."""
        elapsed = 0.0 if self._start_s is None else self._clock() - self._start_s
        return setpoint_at(self.trajectory, elapsed)
