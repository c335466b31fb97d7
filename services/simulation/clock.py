"""Pacing of the simulation loop: real time (optionally scaled), as fast as possible, or lockstep.

* ``realtime``: one publish period of physics per period of wall time divided by ``speed``; the
  schedule is absolute (no drift); a loop that falls more than ``max_lag_s`` behind restarts its
  schedule instead of bursting to catch up (counted as a resync).
* ``fast``: periods back to back, no sleeping — batch runs.
* ``lockstep``: nothing runs on its own; the caller advances the simulation period by period
  (``SimLoop.advance``), e.g. on a step request, so commands and states interleave exactly as
  the caller orders them — deterministic tests and batch evaluation.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np

from services.simulation.physics import Simulator
from services.simulation.snapshot import RobotSnapshot


class PacingMode(str, Enum):
    """How the simulation loop relates to wall time."""

    REALTIME = "realtime"
    FAST = "fast"
    LOCKSTEP = "lockstep"


@dataclass(frozen=True)
class PacingSettings:
    """Loop pacing.

    Attributes:
        mode: realtime, fast or lockstep.
        period_s: simulated time per loop period = state publishing period [s] (100 Hz: 0.01).
        speed: real-time multiple in realtime mode (2.0 runs twice as fast as the wall clock).
        max_lag_s: in realtime mode, a lag [s, wall] beyond which the schedule restarts.
    """

    mode: PacingMode = PacingMode.REALTIME
    period_s: float = 0.01
    speed: float = 1.0
    max_lag_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("period_s", "speed", "max_lag_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        object.__setattr__(self, "mode", PacingMode(self.mode))


@dataclass
class LoopStats:
    """Counts since start: periods run, periods started late, schedule restarts."""

    periods: int = 0
    late: int = 0
    resyncs: int = 0


class SimLoop:
    """Runs a Simulator one publish period at a time, paced by PacingSettings.

    Args:
        sim: the simulator to drive.
        settings: pacing.
        clock: monotonic wall clock [s] (injectable for tests).
        sleep: sleeps for a duration [s] (injectable for tests).
    """

    def __init__(
        self,
        sim: Simulator,
        settings: PacingSettings | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.sim = sim
        self.settings = settings if settings is not None else PacingSettings()
        self.stats = LoopStats()
        self._clock, self._sleep = clock, sleep
        self._deadline: float | None = None

    def advance(self, periods: int = 1) -> RobotSnapshot:
        """Step ``periods`` publish periods now, without pacing, and return the state (lockstep)."""
        if periods < 1:
            raise ValueError(f"periods must be >= 1, got {periods}")
        self.sim.step(periods * self.settings.period_s)
        self.stats.periods += periods
        return self.sim.snapshot()

    def tick(self) -> RobotSnapshot:
        """Wait for the next period's start as the mode says, step one period, return the state."""
        self.pace()
        return self.advance(1)

    def run(
        self,
        on_state: Callable[[RobotSnapshot], None],
        *,
        duration_s: float | None = None,
        should_stop: Callable[[], bool] = lambda: False,
    ) -> int:
        """Tick until ``duration_s`` of simulated time has passed or ``should_stop()``; returns periods.

        Raises:
            ValueError: in lockstep mode, where the caller advances the loop (``advance``).
        """
        if self.settings.mode is PacingMode.LOCKSTEP:
            raise ValueError("a lockstep loop does not run by itself; call advance() per step request")
        periods = 0
        end = None if duration_s is None else self.sim.time_s + duration_s - 0.5 * self.sim.timestep_s
        while not should_stop() and (end is None or self.sim.time_s < end):
            on_state(self.tick())
            periods += 1
        return periods

    def restart_schedule(self) -> None:
        """Forget the real-time schedule (after a reset or a pause): the next tick runs at once."""
        self._deadline = None

    def pace(self) -> None:
        """In realtime mode, sleep until the next period may start (counting late starts and
        resyncs); in fast and lockstep mode return at once. ``tick`` is ``pace`` + ``advance``; a
        caller that does work between the two (a service draining its inputs) calls them apart."""
        if self.settings.mode is not PacingMode.REALTIME:
            return
        wall_period = self.settings.period_s / self.settings.speed
        now = self._clock()
        if self._deadline is None:
            self._deadline = now
        elif now > self._deadline + self.settings.max_lag_s:
            self.stats.resyncs += 1
            self._deadline = now
        elif now > self._deadline:
            self.stats.late += 1
        else:
            self._sleep(self._deadline - now)
        self._deadline += wall_period
