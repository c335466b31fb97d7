"""A render job: the next N seconds of a running simulation, rendered on its own thread into a video.

The simulation loop must keep its pace while a video is made (OSMesa renders a 640x480 frame in
tens of milliseconds, several physics periods), so the loop only copies the joint state
(``qpos``) at each frame time into a queue; a worker thread owns the OpenGL context, its own
MjData (kinematics recomputed with ``mj_forward``), the renderer and the video sink. Frame times
are ``t0 + i / fps`` in simulation time; the loop offers its state once per publish period, so a
frame shows the first period end at or after its time (exact when the publish rate is a multiple
of ``fps``, e.g. 25 fps at 100 Hz). A reset during a job (the clock going back) continues the
video from the reset state.
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from services.simulation.render import OffscreenRenderer, RenderSettings, VideoSink
from shared.errors import MimicError

_DONE = None


@dataclass(frozen=True)
class RenderStatus:
    """Progress of a render job: target path, frames taken and written, finished, error ("" if none)."""

    path: str
    frames_total: int
    frames_offered: int
    frames_written: int
    done: bool
    error: str


class RenderJob:
    """Renders ``seconds`` of simulation from the first ``offer`` on, at ``fps``, to ``path``.

    The constructor starts the worker and waits until its renderer and sink exist, so a bad
    camera, a missing OpenGL backend or an unwritable path raise here, not later.

    Args:
        model: the simulated model (read only; shared with the simulation thread).
        path: ``*.mp4`` or a folder for PNG frames.
        seconds: simulated time to render [s], > 0.
        fps: frames per simulated second [Hz], > 0.
        settings: frame size and camera.
        ready_timeout_s: how long to wait for the worker's renderer [s].

    Raises:
        MimicError: the renderer or the sink could not be made (the reason is the worker's).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        path: str | Path,
        seconds: float,
        fps: float,
        settings: RenderSettings,
        *,
        ready_timeout_s: float = 30.0,
    ) -> None:
        if not (np.isfinite(seconds) and seconds > 0 and np.isfinite(fps) and fps > 0):
            raise MimicError(f"seconds and fps must be > 0, got {seconds} s at {fps} fps")
        self.model, self.path, self.fps = model, Path(path), float(fps)
        self.frames_total = max(1, int(round(seconds * fps)))
        self._settings = settings
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._ready = threading.Event()
        self._start_s: float | None = None
        self._last_s = float("-inf")
        self._offered = 0
        self._written = 0
        self._done = False
        self._error = ""
        self._thread = threading.Thread(target=self._work, name=f"render-{self.path.name}", daemon=True)
        self._thread.start()
        if not self._ready.wait(ready_timeout_s):
            raise MimicError(f"the renderer for {self.path} did not start in {ready_timeout_s:g} s")
        if self._error:
            self._thread.join(5.0)
            raise MimicError(self._error)

    @property
    def taking(self) -> bool:
        """True while frames are still to be offered."""
        return self._offered < self.frames_total and not self._error

    def offer(self, time_s: float, qpos: np.ndarray) -> None:
        """Called by the simulation thread after each period with the simulation time [s] and qpos."""
        if not self.taking:
            return
        if self._start_s is None:
            self._start_s = float(time_s)
        elif time_s < self._last_s:  # a reset restarted the clock: the video goes on from there
            self._start_s = float(time_s) - self._offered / self.fps
        self._last_s = float(time_s)
        # One frame per offer at most; a frame is due once its time has come (1e-9: float slack).
        if time_s + 1e-9 >= self._start_s + self._offered / self.fps:
            self._queue.put((float(time_s), np.array(qpos, dtype=float)))
            self._offered += 1
            if self._offered == self.frames_total:
                self._queue.put(_DONE)

    def finish(self) -> None:
        """Stop taking frames, write out what was taken, and wait for the worker (service shutdown)."""
        if self._offered < self.frames_total:
            self._offered = self.frames_total
            self._queue.put(_DONE)
        self._thread.join(60.0)

    def status(self) -> RenderStatus:
        return RenderStatus(str(self.path), self.frames_total, self._offered, self._written, self._done, self._error)

    def _work(self) -> None:
        renderer = sink = None
        try:
            try:
                renderer = OffscreenRenderer(self.model, self._settings)
                sink = VideoSink(self.path, self.fps)
            except MimicError as err:
                self._error = str(err)
                return
            finally:
                self._ready.set()
            data = mujoco.MjData(self.model)
            while (item := self._queue.get()) is not _DONE:
                data.time, data.qpos[:] = item
                mujoco.mj_forward(self.model, data)
                sink.add(renderer.render(data))
                self._written += 1
        except Exception as err:  # a worker fault is reported in the status, never raised into the loop
            self._error = f"rendering {self.path} failed after {self._written} frames: {type(err).__name__}: {err}"
        finally:
            if sink is not None:
                try:
                    sink.close()
                except Exception as err:  # ffmpeg failing to finish the file
                    self._error = self._error or f"finishing {self.path} failed: {type(err).__name__}: {err}"
            if renderer is not None:
                renderer.close()
            self._done = True
