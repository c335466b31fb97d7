"""Render videos of the simulated robots: the NAO standing, the Jaco2 moving (offscreen, MP4 + a PNG still).

The NAO is commanded its standing pose every frame (balanced by its own servos, nothing else);
the Jaco2 sweeps joints 1, 2, 3 and 5 around its home pose (sinusoids of 5 s period, amplitudes
0.4, 0.25, 0.3, 0.5 rad; below its speed limits). Commands go through the same safety gate as
the simulation service's. Beside each video a PNG of its last frame is written, to check the
camera at a glance.

Usage::

    .venv/bin/python scripts/render_robots.py                      # both, 5 s each, into runs/videos/
    .venv/bin/python scripts/render_robots.py --robot nao --seconds 5 --out /tmp/sim_videos/nao_stand.mp4
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")  # before mujoco is imported: headless rendering

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from services.simulation.physics import Simulator  # noqa: E402
from services.simulation.render import OffscreenRenderer, RenderSettings, record, write_png  # noqa: E402

SWEEP_JOINTS = ("joint_1", "joint_2", "joint_3", "joint_5")
SWEEP_AMPLITUDE_RAD = np.array([0.4, 0.25, 0.3, 0.5])
SWEEP_PERIOD_S = 5.0
NAMES = {"nao": "nao_stand.mp4", "jaco2": "jaco2_move.mp4"}


def control_for(sim: Simulator):
    """The per-frame command: NAO stand pose; Jaco2 sweep around home."""
    if sim.spec.name == "nao":
        return lambda s: s.command(s.spec.commanded, s.spec.home)
    index = [sim.spec.commanded.index(j) for j in SWEEP_JOINTS]
    home = sim.spec.home[index]

    def sweep(s: Simulator) -> None:
        s.command(SWEEP_JOINTS, home + SWEEP_AMPLITUDE_RAD * np.sin(2 * np.pi * s.time_s / SWEEP_PERIOD_S))

    return sweep


def render_robot(robot: str, out: Path, seconds: float, fps: float, settings: RenderSettings) -> None:
    sim = Simulator(robot)
    if settings.camera is None:
        settings = RenderSettings(settings.width, settings.height, sim.spec.camera)
    start = time.perf_counter()
    record(sim, out, seconds, fps=fps, settings=settings, control=control_for(sim))
    wall = time.perf_counter() - start
    snap = sim.snapshot()
    with OffscreenRenderer(sim.model, settings) as renderer:
        still = write_png(out.with_suffix(".png"), renderer.render(sim.data))
    size = out.stat().st_size if out.is_file() else sum(p.stat().st_size for p in out.glob("*.png"))
    state = f"fallen={snap.fallen}" + (f", torso z={snap.base_position[2]:.3f} m" if snap.base_position is not None else "")
    print(f"{robot}: {out} ({int(round(seconds * fps))} frames, {size / 1e6:.2f} MB, camera {settings.camera}, "
          f"{wall:.1f} s wall); still {still}; at the end {state}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", choices=["nao", "jaco2", "both"], default="both")
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per video")
    parser.add_argument("--fps", type=float, default=25.0)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--camera", default=None, help="scene camera (default: nao 'track', jaco2 'front')")
    parser.add_argument("--out", type=Path, default=None, help="*.mp4 or a PNG folder (one robot only)")
    parser.add_argument("--out-dir", type=Path, default=Path("runs/videos"), help="where --robot both writes")
    args = parser.parse_args()
    if args.out is not None and args.robot == "both":
        parser.error("--out names one video; give --robot nao or jaco2, or use --out-dir")
    settings = RenderSettings(args.width, args.height, args.camera)
    robots = ("nao", "jaco2") if args.robot == "both" else (args.robot,)
    for robot in robots:
        out = args.out if args.out is not None else args.out_dir / NAMES[robot]
        render_robot(robot, out, args.seconds, args.fps, settings)


if __name__ == "__main__":
    main()
