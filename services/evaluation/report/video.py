"""The run's video: the robot as simulated (MuJoCo offscreen) beside the person's skeleton, frame by frame (MP4).

The robot panel renders the logged state (base pose + joint angles) in the NAO scene from a camera
that faces the robot and follows its torso; the skeleton panel draws the 25 Kinect joints as the
sensor saw them (front view: the person's left on the image's right, as the robot's left is in
the robot panel). Drawn with PIL, not matplotlib: one frame costs ~1 ms instead of ~50 ms.
Needs an OpenGL context: MUJOCO_GL=osmesa (set before mujoco is imported) on a headless machine.
"""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
from PIL import Image, ImageDraw

from services.evaluation.report.align import timeline
from services.evaluation.report.load import RunLog
from shared.errors import MimicError
from shared.robots.nao import NAO_JOINTS, load_model
from shared.skeleton import JOINT_INDEX

#: Kinect v2 bones (parent, child) by joint name, as the SDK's body drawing sample connects them
BONES: tuple[tuple[str, str], ...] = (
    ("Head", "Neck"), ("Neck", "SpineShoulder"), ("SpineShoulder", "SpineMid"), ("SpineMid", "SpineBase"),
    ("SpineShoulder", "ShoulderRight"), ("SpineShoulder", "ShoulderLeft"), ("SpineBase", "HipRight"), ("SpineBase", "HipLeft"),
    ("ShoulderRight", "ElbowRight"), ("ElbowRight", "WristRight"), ("WristRight", "HandRight"), ("HandRight", "HandTipRight"),
    ("WristRight", "ThumbRight"), ("ShoulderLeft", "ElbowLeft"), ("ElbowLeft", "WristLeft"), ("WristLeft", "HandLeft"),
    ("HandLeft", "HandTipLeft"), ("WristLeft", "ThumbLeft"), ("HipRight", "KneeRight"), ("KneeRight", "AnkleRight"),
    ("AnkleRight", "FootRight"), ("HipLeft", "KneeLeft"), ("KneeLeft", "AnkleLeft"), ("AnkleLeft", "FootLeft"),
)
_LEFT = {n for n in JOINT_INDEX if n.endswith("Left")}
PERSON_HEIGHT_M = 2.0
"""Height of the skeleton panel's view [m] (a person fills ~85 %)."""


def skeleton_panel(points: np.ndarray, tracked: np.ndarray, size: tuple[int, int], label: str = "") -> np.ndarray:
    """(H, W, 3) uint8 front view of one skeleton: (25, 3) camera-frame points [m]; untracked joints hollow.

    The view is centred on the hips' midpoint; x (to the sensor's left) maps to the image's left.
    """
    w, h = size
    img = Image.new("RGB", (w, h), (250, 250, 250))
    draw = ImageDraw.Draw(img)
    scale = h / PERSON_HEIGHT_M
    centre = points[JOINT_INDEX["SpineBase"], :2]
    floor_y = np.nanmin(points[:, 1]) if np.isfinite(points[:, 1]).any() else centre[1] - 0.9

    def px(p: np.ndarray) -> tuple[float, float]:
        return (w / 2 - (p[0] - centre[0]) * scale, h * 0.92 - (p[1] - floor_y) * scale)

    draw.line([(0, h * 0.92), (w, h * 0.92)], fill=(180, 180, 180), width=1)
    for a, b in BONES:
        pa, pb = points[JOINT_INDEX[a]], points[JOINT_INDEX[b]]
        if np.all(np.isfinite(pa)) and np.all(np.isfinite(pb)):
            colour = (200, 60, 60) if b in _LEFT else (40, 90, 200) if b.endswith("Right") else (60, 60, 60)
            draw.line([px(pa), px(pb)], fill=colour, width=3)
    for name, i in JOINT_INDEX.items():
        if not np.all(np.isfinite(points[i])):
            continue
        x, y = px(points[i])
        r = 3
        if tracked[i]:
            draw.ellipse([x - r, y - r, x + r, y + r], fill=(20, 20, 20))
        else:
            draw.ellipse([x - r, y - r, x + r, y + r], outline=(20, 20, 20))
    if label:
        draw.text((6, 4), label, fill=(0, 0, 0))
    return np.asarray(img)


class RobotPanel:
    """Renders logged NAO states in the NAO scene; close() (or a with block) releases the GL context."""

    def __init__(self, size: tuple[int, int]) -> None:
        self.model = load_model(scene=True)
        self.data = mujoco.MjData(self.model)
        w, h = size
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, w)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, h)
        try:
            self._renderer = mujoco.Renderer(self.model, height=h, width=w)
        except Exception as err:  # mujoco raises backend-specific errors without a GL context
            raise MimicError(f"cannot open an offscreen renderer for the video ({type(err).__name__}: {err}); "
                             "set MUJOCO_GL=osmesa before mujoco is imported and install libosmesa6") from err
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in NAO_JOINTS])
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation, self.camera.distance = 180.0, -12.0, 1.25

    def render(self, q: np.ndarray, base_pos: np.ndarray, base_quat: np.ndarray, label: str = "") -> np.ndarray:
        """(H, W, 3) uint8 of the robot at joint angles q (26, NAO_JOINTS order; NaN keeps 0) [rad] and torso pose."""
        d = self.data
        d.qpos[:] = self.model.qpos0
        if np.all(np.isfinite(base_pos)) and np.all(np.isfinite(base_quat)):
            d.qpos[:3], d.qpos[3:7] = base_pos, base_quat / np.linalg.norm(base_quat)
        d.qpos[self._qadr] = np.where(np.isfinite(q), q, 0.0)
        mujoco.mj_forward(self.model, d)
        self.camera.lookat[:] = (d.qpos[0], d.qpos[1], 0.25)
        self._renderer.update_scene(d, camera=self.camera)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # ~5x cheaper with OSMesa
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        frame = self._renderer.render().copy()
        if label:
            img = Image.fromarray(frame)
            ImageDraw.Draw(img).text((6, 4), label, fill=(255, 255, 255))
            frame = np.asarray(img)
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> "RobotPanel":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_video(run: RunLog, path: str | Path, max_frames: int = 150, size: tuple[int, int] = (320, 240)) -> Path:
    """Robot | skeleton, side by side, at up to ``max_frames`` motion loops spread evenly over the run.

    The frame rate makes the video last as long as the run (between 2 and 30 frames per second).

    Raises:
        MimicError: no OpenGL context, or the run has no capture frame answered by a robot state.
    """
    path = Path(path)
    tl = timeline(run)
    sk, st = run["capture/skeleton"], run["nao/state"]
    if not len(sk) or not len(st):
        raise MimicError(f"{run.path}: a video needs skeleton frames and robot states; the log has "
                         f"{len(sk)} frames and {len(st)} states")
    lookup = {int(f): i for i, f in reversed(list(enumerate(sk.frame_index.tolist())))}
    usable = [t for t in range(len(tl)) if tl.state[t] >= 0 and int(tl.frame_index[t]) in lookup]
    if not usable:
        raise MimicError(f"{run.path}: no capture frame was answered by a robot state; nothing to film")
    pick = np.unique(np.linspace(0, len(usable) - 1, min(max_frames, len(usable))).round().astype(int))
    chosen = [usable[k] for k in pick]
    span = float(tl.time_s[chosen[-1]] - tl.time_s[chosen[0]])
    fps = float(np.clip((len(chosen) - 1) / span, 2.0, 30.0)) if span > 0 else 10.0
    path.parent.mkdir(parents=True, exist_ok=True)
    with RobotPanel(size) as robot:
        writer = imageio.get_writer(path, "ffmpeg", fps=fps, macro_block_size=1)
        try:
            for t in chosen:
                s, i = int(tl.state[t]), lookup[int(tl.frame_index[t])]
                fallen = " FALLEN" if st.fallen[s] else ""
                left = robot.render(st.positions[s], st.base_pos[s], st.base_quat[s],
                                    f"robot  t={tl.time_s[t]:6.2f} s  {tl.mode[t]}{fallen}")
                right = skeleton_panel(sk.positions[i], sk.tracking[i] == 2, size, f"person  frame {int(tl.frame_index[t])}")
                writer.append_data(np.concatenate([left, right], axis=1))
        finally:
            writer.close()
    return path
