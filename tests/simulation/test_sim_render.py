"""Offscreen rendering writes real images: a non-uniform PNG and a readable MP4 with every frame."""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(
    ctypes.util.find_library("OSMesa") is None,
    reason="libOSMesa not found: install it with `apt-get update && apt-get install -y libosmesa6` "
    "(scripts/test does); offscreen rendering needs it",
)


def run_with_osmesa(code: str) -> None:
    """MuJoCo picks its GL backend at import, so rendering runs in a fresh interpreter with MUJOCO_GL=osmesa."""
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_png_and_mp4_of_the_nao_are_written(tmp_path: Path) -> None:
    """A PNG frame folder and a 0.3 s MP4 at 20 fps of the standing NAO come out non-empty: the PNG
    shows more than one colour and the MP4 decodes to 6 frames of the requested size."""
    run_with_osmesa(f"""
        from services.simulation.physics import Simulator
        from services.simulation.render import RenderSettings, record
        sim = Simulator("nao")
        settings = RenderSettings(width=160, height=120, camera="track")
        record(sim, {str(tmp_path / 'frames')!r}, 0.1, fps=10, settings=settings)
        record(sim, {str(tmp_path / 'nao.mp4')!r}, 0.3, fps=20, settings=settings)
    """)
    pngs = sorted((tmp_path / "frames").glob("frame_*.png"))
    assert len(pngs) == 1 and pngs[0].stat().st_size > 0
    image = imageio.imread(pngs[0])
    assert image.shape == (120, 160, 3) and np.unique(image.reshape(-1, 3), axis=0).shape[0] > 10
    video = tmp_path / "nao.mp4"
    assert video.stat().st_size > 0
    reader = imageio.get_reader(video, "ffmpeg")
    frames = [frame for frame in reader]  # not list(reader): its len() is inf for a stream
    reader.close()
    assert len(frames) == 6 and frames[0].shape == (120, 160, 3)


def test_unknown_camera_is_refused_with_the_valid_ones(tmp_path: Path) -> None:
    """Asking for a camera the scene lacks raises an error naming the scene's cameras."""
    run_with_osmesa("""
        from services.simulation.physics import Simulator
        from services.simulation.render import OffscreenRenderer, RenderSettings
        from shared.errors import MimicError
        sim = Simulator("jaco2")
        try:
            OffscreenRenderer(sim.model, RenderSettings(camera="nope"))
        except MimicError as err:
            assert "front" in str(err) and "side" in str(err), err
        else:
            raise SystemExit("no error")
    """)


def test_render_robots_script_writes_a_video_and_a_still_of_the_moving_jaco2(tmp_path: Path) -> None:
    """scripts/render_robots.py (the documented video command) writes an MP4 with one frame per
    1/fps of the requested time and a PNG still beside it; the arm moves between first and last frame."""
    out = tmp_path / "jaco2.mp4"
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    done = subprocess.run([sys.executable, "scripts/render_robots.py", "--robot", "jaco2", "--seconds", "0.8", "--fps", "10",
                           "--width", "96", "--height", "72", "--out", str(out)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    reader = imageio.get_reader(out, "ffmpeg")
    frames = [frame for frame in reader]
    reader.close()
    assert len(frames) == 8 and frames[0].shape == (72, 96, 3)
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).max() > 30
    assert imageio.imread(out.with_suffix(".png")).shape == (72, 96, 3)
