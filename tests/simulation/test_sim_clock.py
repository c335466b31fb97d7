"""Stepping and pacing: lockstep runs are deterministic, time adds up, real-time pacing keeps its schedule."""

from __future__ import annotations

import numpy as np
import pytest

from services.simulation.clock import PacingMode, PacingSettings, SimLoop
from services.simulation.physics import SimSettings, Simulator


def scripted_run(sim: Simulator, periods: int = 150) -> list[np.ndarray]:
    """Reset, then a head/arm wave commanded every 10 ms; the full qpos/qvel after each period."""
    sim.reset()
    loop = SimLoop(sim, PacingSettings(mode=PacingMode.LOCKSTEP))
    names = ("HeadYaw", "LShoulderPitch", "RElbowRoll")
    states = []
    for i in range(periods):
        t = 0.01 * i
        sim.command(names, (0.8 * np.sin(3 * t), 1.45 - 0.6 * np.sin(2 * t), 0.5 + 0.3 * np.sin(5 * t)))
        loop.advance()
        states.append(np.concatenate([sim.data.qpos, sim.data.qvel]))
    return states


def test_lockstep_runs_with_the_same_commands_are_identical() -> None:
    """Two simulators fed the same commands at the same simulated times produce bit-identical states,
    and a third one fed different commands does not."""
    a, b = Simulator("nao"), Simulator("nao")
    run_a, run_b = scripted_run(a), scripted_run(b)
    assert all(np.array_equal(x, y) for x, y in zip(run_a, run_b))
    rerun = scripted_run(a)  # after a reset, the same simulator repeats itself too
    assert all(np.array_equal(x, y) for x, y in zip(run_a, rerun))
    a.reset()
    a.command(("HeadYaw",), (-0.5,))
    a.step(1.5)
    assert not np.array_equal(np.concatenate([a.data.qpos, a.data.qvel]), run_a[-1])


def test_step_durations_add_up_whatever_the_slicing() -> None:
    """Stepping 1 s in one call, in 10 ms or in 1 ms slices (half a timestep) ends at the same time
    and the same state: remainders carry over, and taking snapshots does not disturb the physics."""
    sims = [Simulator("nao") for _ in range(3)]
    sims[0].step(1.0)
    for _ in range(100):
        sims[1].step(0.01)
        sims[1].snapshot()
    for _ in range(1000):
        sims[2].step(0.001)
    assert sims[0].time_s == pytest.approx(1.0, abs=1e-12)
    for other in sims[1:]:
        assert other.time_s == sims[0].time_s
        assert np.array_equal(other.data.qpos, sims[0].data.qpos)


def test_physics_rate_below_500_hz_is_refused() -> None:
    """The simulator refuses a physics rate under 500 Hz and runs a faster one at its timestep."""
    with pytest.raises(ValueError, match="500"):
        SimSettings(physics_hz=250.0)
    sim = Simulator("nao", SimSettings(physics_hz=1000.0))
    assert sim.timestep_s == pytest.approx(0.001)
    assert sim.step(0.01) == 10


class FakeClock:
    """A wall clock that advances by the sleeps it is asked for, plus a fixed cost per read."""

    def __init__(self, cost_s: float = 0.0) -> None:
        self.now, self.cost_s, self.slept = 100.0, cost_s, []

    def __call__(self) -> float:
        self.now += self.cost_s
        return self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


def test_realtime_pacing_runs_one_period_per_wall_period_scaled_by_speed() -> None:
    """At speed 2, 50 periods of 10 ms of simulation take 0.25 s of (fake) wall time."""
    sim = Simulator("jaco2")
    clock = FakeClock()
    loop = SimLoop(sim, PacingSettings(mode="realtime", period_s=0.01, speed=2.0), clock=clock, sleep=clock.sleep)
    start = clock.now
    states = []
    loop.run(states.append, duration_s=0.5)
    assert len(states) == 50 and sim.time_s == pytest.approx(0.5)
    assert clock.now - start == pytest.approx(0.245, abs=1e-9)  # the 50th period starts at 49 × 5 ms
    assert loop.stats.late == 0 and loop.stats.resyncs == 0


def test_realtime_pacing_restarts_its_schedule_when_far_behind() -> None:
    """A loop whose periods take longer than the lag budget restarts its schedule (no burst catch-up)."""
    sim = Simulator("jaco2")
    clock = FakeClock(cost_s=0.3)  # every clock read costs 0.3 s: always > max_lag_s behind
    loop = SimLoop(sim, PacingSettings(mode="realtime", period_s=0.01, max_lag_s=0.1), clock=clock, sleep=clock.sleep)
    loop.run(lambda s: None, duration_s=0.05)
    assert loop.stats.resyncs == 4 and not clock.slept


def test_fast_mode_never_sleeps_and_lockstep_does_not_free_run() -> None:
    """Fast mode runs periods back to back; a lockstep loop refuses to run by itself."""
    sim = Simulator("jaco2")
    clock = FakeClock()
    fast = SimLoop(sim, PacingSettings(mode="fast"), clock=clock, sleep=clock.sleep)
    assert fast.run(lambda s: None, duration_s=0.2) == 20 and not clock.slept
    with pytest.raises(ValueError, match="lockstep"):
        SimLoop(sim, PacingSettings(mode="lockstep")).run(lambda s: None, duration_s=0.1)


def test_fast_pacing_runs_under_the_normal_scheduler_unless_asked() -> None:
    """Periods back to back at SCHED_FIFO would hold a core from every normal process (shared/realtime.py)."""
    from services.simulation.contract import Settings

    assert Settings().realtime_priority == 20 and Settings(pacing="lockstep").realtime_priority == 20
    assert Settings(pacing="fast").realtime_priority == 0
    assert Settings.from_cli(["--pacing", "fast"]).realtime_priority == 0
    assert Settings.from_cli(["--pacing", "fast", "--realtime-priority", "7"]).realtime_priority == 7  # asked for
