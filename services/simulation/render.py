"""Offscreen rendering of a simulation to PNG frames or an MP4 (imageio-ffmpeg).

MuJoCo picks its OpenGL backend when ``mujoco`` is first imported, from ``MUJOCO_GL``: a
headless process must set ``MUJOCO_GL=osmesa`` (with ``libosmesa6`` installed) before anything
imports mujoco; scripts/render_robots.py does. Software rendering of shadows and reflections
costs ~5x a plain frame with OSMesa, so both are off unless asked for.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np

from services.simulation.physics import Simulator
from shared.errors import MimicError


@dataclass(frozen=True)
class RenderSettings:
    """Frame size [px], camera (a scene camera name; None = MuJoCo's free camera) and effects."""

    width: int = 640
    height: int = 480
    camera: str | None = None
    shadows: bool = False
    reflections: bool = False

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise ValueError(f"width and height must be 16..4096 px, got {self.width}x{self.height}")


class OffscreenRenderer:
    """A mujoco.Renderer that is closed explicitly (its finaliser errors at interpreter exit).

    Use as a context manager, or call close().

    Raises:
        MimicError: no OpenGL context (MUJOCO_GL unset on a headless machine, libosmesa6
            missing), an unknown camera, or a frame larger than the model's offscreen buffer.
    """

    def __init__(self, model: mujoco.MjModel, settings: RenderSettings | None = None) -> None:
        self.settings = settings if settings is not None else RenderSettings()
        s = self.settings
        if s.camera is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, s.camera) < 0:
            cameras = [model.camera(i).name for i in range(model.ncam)]
            raise MimicError(f"unknown camera {s.camera!r}; this scene has: {', '.join(cameras) or 'none'}")
        try:
            self._renderer = mujoco.Renderer(model, height=s.height, width=s.width)
        except Exception as err:  # mujoco raises ValueError (buffer) or backend-specific errors
            raise MimicError(
                f"cannot open an offscreen renderer ({type(err).__name__}: {err}); set MUJOCO_GL=osmesa "
                "before importing mujoco, install libosmesa6, and keep the frame within the model's "
                "<visual><global offwidth/offheight>"
            ) from err

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """An RGB frame, (height, width, 3) uint8, of ``data`` as it is now."""
        r, s = self._renderer, self.settings
        r.update_scene(data, camera=-1 if s.camera is None else s.camera)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = s.shadows
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = s.reflections
        return r.render().copy()

    def close(self) -> None:
        """Release the OpenGL context; safe to call twice."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> "OffscreenRenderer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_png(path: str | Path, frame: np.ndarray) -> Path:
    """Write one RGB frame as a PNG; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.imwrite(path, frame)
    return path


class VideoSink:
    """Where rendered frames go: an MP4 (H.264 via imageio-ffmpeg) or a folder of PNG frames.

    Args:
        path: ``*.mp4`` for a video; anything else is a folder that receives ``frame_00000.png``, ...
        fps: frames per second of the video [Hz] (ignored for PNG frames).

    Raises:
        MimicError: the file or folder cannot be created (names the path and why).
    """

    def __init__(self, path: str | Path, fps: float) -> None:
        self.path = Path(path)
        self.as_video = self.path.suffix.lower() == ".mp4"
        self.frames = 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.as_video:
                self._writer = imageio.get_writer(self.path, "ffmpeg", fps=fps, macro_block_size=1)
            else:
                self.path.mkdir(parents=True, exist_ok=True)
                self._writer = None
        except OSError as err:
            raise MimicError(f"cannot write frames to {self.path}: {err}") from err

    def add(self, frame: np.ndarray) -> None:
        """Append one RGB frame."""
        if self._writer is not None:
            self._writer.append_data(frame)
        else:
            write_png(self.path / f"frame_{self.frames:05d}.png", frame)
        self.frames += 1

    def close(self) -> None:
        """Finish the video (safe to call twice)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def record(
    sim: Simulator,
    path: str | Path,
    duration_s: float,
    *,
    fps: float = 30.0,
    settings: RenderSettings | None = None,
    control: Callable[[Simulator], None] | None = None,
) -> Path:
    """Simulate ``duration_s`` and write it as a video (``.mp4``) or PNG frames (a folder).

    Args:
        sim: the simulator, in the state the video starts from.
        path: ``*.mp4`` for a video (H.264 via imageio-ffmpeg); anything else is a folder that
            receives ``frame_00000.png``, ...
        duration_s: simulated time [s].
        fps: frames per simulated second.
        settings: frame size, camera, effects.
        control: called before each frame's physics, e.g. to send commands.

    Returns:
        The video file or the frame folder.
    """
    frames = max(1, int(round(duration_s * fps)))
    with OffscreenRenderer(sim.model, settings) as renderer:
        sink = VideoSink(path, fps)
        try:
            for _ in range(frames):
                if control is not None:
                    control(sim)
                sim.step(1.0 / fps)
                sink.add(renderer.render(sim.data))
        finally:
            sink.close()
    return sink.path
