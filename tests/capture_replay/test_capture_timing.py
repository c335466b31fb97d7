"""Replay schedule: speed factor, loop seam, start/stop window, catching up."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from services.capture_replay.timing import ReplaySchedule, ReplayTiming
from shared.errors import RecordingError

TIMES = np.arange(30) / 30.0 + 5.0  # one second at 30 Hz, stamps not starting at 0


def test_at_speed_one_frames_are_emitted_at_their_recorded_spacing():
    ticks = list(ReplaySchedule(TIMES))
    assert [t.index for t in ticks] == list(range(30))
    np.testing.assert_allclose([t.wall_s for t in ticks], TIMES - TIMES[0])


def test_double_speed_halves_every_wall_time():
    one = [t.wall_s for t in ReplaySchedule(TIMES)]
    two = [t.wall_s for t in ReplaySchedule(TIMES, ReplayTiming(speed=2.0))]
    np.testing.assert_allclose(two, np.array(one) / 2)


def test_the_window_selects_frames_between_start_and_stop_inclusive():
    s = ReplaySchedule(TIMES, ReplayTiming(start_s=0.5, stop_s=0.8))
    assert [t.index for t in s] == list(range(15, 25))
    assert s.tick(0).wall_s == 0.0 and abs(s.tick(0).recording_s - 0.5) < 1e-12


def test_a_loop_repeats_the_window_keeping_the_frame_interval_across_the_seam():
    s = ReplaySchedule(TIMES, ReplayTiming(loop=True, start_s=0.5, stop_s=0.8))
    last, first_again = s.tick(len(s) - 1), s.tick(len(s))
    assert first_again.index == 15 and first_again.loop == 1
    assert abs(first_again.wall_s - last.wall_s - 1 / 30) < 1e-12
    assert s.duration_s is None and s.tick(10 * len(s)) is not None


def test_a_replay_without_loop_ends():
    s = ReplaySchedule(TIMES)
    assert s.tick(30) is None and abs(s.duration_s - 29 / 30) < 1e-12


def test_due_gives_the_latest_frame_whose_time_has_come():
    s = ReplaySchedule(TIMES)
    assert s.due(0.0) == 0 and s.due(0.05) == 1 and s.due(1 / 30 - 1e-6) == 0 and s.due(100.0) == 29
    loop = ReplaySchedule(TIMES, ReplayTiming(loop=True))
    assert loop.due(loop.period_s + 0.05) == 31
    assert loop.tick(loop.due(12.34)).wall_s <= 12.34 < loop.tick(loop.due(12.34) + 1).wall_s


def test_an_empty_window_is_an_error_naming_the_recording_span():
    with pytest.raises(RecordingError, match=r"0\.\.0\.967"):
        ReplaySchedule(TIMES, ReplayTiming(start_s=2.0), source="x.skeleton")


@pytest.mark.parametrize("bad", [dict(speed=0.0), dict(speed=-1.0), dict(start_s=-1.0), dict(start_s=2.0, stop_s=1.0)])
def test_invalid_timings_are_rejected(bad):
    with pytest.raises(ValidationError):
        ReplayTiming(**bad)
