"""Plays a SkeletonSequence in wall time through a callback: schedule, noise, latest-frame catch-up."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from services.capture_replay.noise import KinectNoise, NoiseSettings
from services.capture_replay.timing import ReplaySchedule, ReplayTiming
from shared.skeleton import SkeletonSequence


class Emission(NamedTuple):
    """One frame as it goes out."""

    n: int
    index: int
    positions: np.ndarray
    tracking: np.ndarray
    hand_left: int
    hand_left_confidence: int
    hand_right: int
    hand_right_confidence: int
    contacts: tuple[bool, bool] | None
    leap_joint: int


class ReplayResult(NamedTuple):
    sent: int
    skipped: int
    stopped: bool


def replay(
    seq: SkeletonSequence,
    emit: Callable[[Emission], None],
    *,
    timing: ReplayTiming = ReplayTiming(),
    noise: NoiseSettings | None = None,
    seed: int = 0,
    stop: threading.Event | None = None,
) -> ReplayResult:
    """Emit the frames of ``seq`` at their scheduled wall times until the end, or until ``stop`` is set.

    A replay that falls behind skips to the latest frame due (late frames are dropped, counted in
    ``skipped``), so consumers see the recorded rate, never a burst.
    """
    schedule = ReplaySchedule(seq.times, timing, seq.source)
    model = KinectNoise(noise, seed) if noise is not None else None
    stop = stop or threading.Event()
    clock = time.monotonic
    t0 = clock()
    n = sent = skipped = 0
    while not stop.is_set():
        tick = schedule.tick(n)
        if tick is None:
            break
        wait = tick.wall_s - (clock() - t0)
        if wait > 0:
            if stop.wait(wait):
                break
        else:
            due = schedule.due(clock() - t0)
            if due > n:
                skipped += due - n
                n = due
                tick = schedule.tick(n)
                if tick is None:
                    break
        k = tick.index
        positions, tracking, leap = seq.positions[k], seq.tracking[k], -1
        if model is not None:
            positions, tracking, leap = model.frame(positions, tracking)
        contacts = None if seq.contacts is None else (bool(seq.contacts[k, 0]), bool(seq.contacts[k, 1]))
        emit(
            Emission(
                n, k, positions, tracking,
                int(seq.hand_left[k]), int(seq.hand_left_confidence[k]),
                int(seq.hand_right[k]), int(seq.hand_right_confidence[k]),
                contacts, leap,
            )
        )
        sent += 1
        n += 1
    return ReplayResult(sent, skipped, stop.is_set())
