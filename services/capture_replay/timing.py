"""The replay schedule: which frame to emit at what wall time, for a speed factor, loop and start/stop offsets.

Pure arithmetic on a recording's time stamps; the bus adapter sleeps until ``tick(n).wall_s`` and
publishes frame ``tick(n).index``, or asks ``due(elapsed)`` for the latest frame when it fell behind
(latest-value delivery: late frames are skipped, never queued).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from shared.errors import RecordingError


class ReplayTiming(BaseModel):
    """How to replay: speed factor, loop, and the window of the recording to play [s from its first frame]."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)  # a misspelt option is refused, not ignored

    speed: float = Field(1.0, gt=0.0, le=100.0, description="playback speed factor (2 = twice as fast)")
    loop: bool = Field(False, description="start again after the last frame of the window")
    start_s: float = Field(0.0, ge=0.0, description="window start [s after the first frame]")
    stop_s: float | None = Field(None, gt=0.0, description="window end, inclusive [s after the first frame]; None: the end")
    passes: int | None = Field(None, ge=1, description="with loop: end after this many passes of the window; None: loop until stopped")

    @model_validator(mode="after")
    def _window(self) -> "ReplayTiming":
        if self.stop_s is not None and self.stop_s <= self.start_s:
            raise ValueError(f"stop_s ({self.stop_s}) must be after start_s ({self.start_s})")
        if self.passes is not None and not self.loop:
            raise ValueError("passes needs loop (one pass is the replay without loop)")
        return self


class Tick(NamedTuple):
    """The n-th emission: wall time after the replay started [s], frame index, pass number, recording time [s]."""

    wall_s: float
    index: int
    loop: int
    recording_s: float


class ReplaySchedule:
    """Emission times of a recording's frames under a ReplayTiming.

    The first frame of the window is emitted at wall time 0; frame k of the window at
    (t_k - t_first) / speed; with loop, pass p adds p * period_s, where the period is the window's
    span plus one median frame interval (so the seam keeps the recorded rate).
    """

    def __init__(self, times: np.ndarray, timing: ReplayTiming = ReplayTiming(), source: str = "<memory>") -> None:
        times = np.asarray(times, dtype=np.float64)
        rel = times - times[0]
        stop = np.inf if timing.stop_s is None else timing.stop_s
        self.indices = np.flatnonzero((rel >= timing.start_s - 1e-9) & (rel <= stop + 1e-9))
        if self.indices.size == 0:
            until = "the end" if timing.stop_s is None else f"stop {timing.stop_s} s"
            raise RecordingError(source, "all frames", f"no frame between start {timing.start_s} s and {until}; the recording spans 0..{rel[-1]:.3f} s")
        self.timing = timing
        self._rec = rel[self.indices]
        self._wall = (self._rec - self._rec[0]) / timing.speed
        frame_dt = float(np.median(np.diff(rel))) if len(rel) > 1 else 1.0 / 30.0
        self.period_s = (self._rec[-1] - self._rec[0] + frame_dt) / timing.speed

    @property
    def span_s(self) -> float:
        """Recording time from the window's first frame to its last [s]."""
        return float(self._rec[-1] - self._rec[0])

    def __len__(self) -> int:
        """Frames per pass."""
        return int(self.indices.size)

    @property
    def duration_s(self) -> float | None:
        """Wall time of one whole replay [s] (first to last emission), None when looping forever."""
        if self.timing.loop:
            return None if self.timing.passes is None else float((self.timing.passes - 1) * self.period_s + self._wall[-1])
        return float(self._wall[-1])

    def tick(self, n: int) -> Tick | None:
        """The n-th emission (n >= 0), or None after the last one of a non-looping replay."""
        p, k = divmod(n, len(self))
        if p > 0 and (not self.timing.loop or (self.timing.passes is not None and p >= self.timing.passes)):
            return None
        return Tick(float(p * self.period_s + self._wall[k]), int(self.indices[k]), p, float(self._rec[k]))

    def __iter__(self) -> Iterator[Tick]:
        n = 0
        while (tick := self.tick(n)) is not None:
            yield tick
            n += 1

    def due(self, elapsed_s: float) -> int:
        """Number n of the latest emission due at ``elapsed_s`` after the start (clamped to the last one)."""
        if elapsed_s <= 0:
            return 0
        p = int(elapsed_s // self.period_s) if self.timing.loop else 0
        k = int(np.searchsorted(self._wall, elapsed_s - p * self.period_s + 1e-12, side="right")) - 1
        if not self.timing.loop:
            return min(max(k, 0), len(self) - 1)
        n = p * len(self) + max(k, 0)
        return n if self.timing.passes is None else min(n, self.timing.passes * len(self) - 1)
