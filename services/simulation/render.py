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
    path = Path(path)
    frames = max(1, int(round(duration_s * fps)))
    as_video = path.suffix.lower() == ".mp4"
    path.parent.mkdir(parents=True, exist_ok=True)
    if not as_video:
        path.mkdir(parents=True, exist_ok=True)
    with OffscreenRenderer(sim.model, settings) as renderer:
        writer = imageio.get_writer(path, "ffmpeg", fps=fps, macro_block_size=1) if as_video else None
        try:
            for i in range(frames):
                if control is not None:
                    control(sim)
                sim.step(1.0 / fps)
                frame = renderer.render(sim.data)
                if writer is not None:
                    writer.append_data(frame)
                else:
                    write_png(path / f"frame_{i:05d}.png", frame)
        finally:
            if writer is not None:
                writer.close()
    return path
