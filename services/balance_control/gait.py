"""Walking gait: footsteps -> ZMP reference -> preview-control CoM, plus swing-foot trajectories, sampled per period."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from services.balance_control.footsteps import Footstep, FootstepSettings, WalkCommand, plan_footsteps
from services.balance_control.preview import PreviewSettings, preview_com
from services.balance_control.support import SIDES, other
from services.balance_control.transitions import Phase, SwingTarget, TickPlan


@dataclass(frozen=True)
class GaitSettings:
    """Attributes (times [s], lengths [m]): single_s / double_s per step; start_s / end_s double support
    before the first and after the last step; step_height_m swing apex; swing_speed cap [m/s] of the
    swing-foot feedback; footsteps, preview: their settings (preview's dt and CoM height are set by the gait).
    0.5 s + 0.2 s per step (1.4 Hz; NAOqi walks at up to ~2 Hz) with the 4 cm steps of
    FootstepSettings: 1 m in ~20 s. It needs qp.leg_velocity_scale 0.6: at 0.4 the swing foot's
    equality became infeasible (knee rate at its cap), the QP held and the NAO fell (8 cm foot
    strides, 1 m walk). 0.45 s + 0.15 s walked the long test walks but, tried together with faster
    arms (qp.upper_velocity_scale 0.8), fell on punch and dance_a in scripts/bench_imitation_inprocess.py."""

    single_s: float = 0.5
    double_s: float = 0.2
    start_s: float = 0.8
    end_s: float = 1.0
    step_height_m: float = 0.02
    swing_speed: float = 0.3
    footsteps: FootstepSettings = field(default_factory=FootstepSettings)
    preview: PreviewSettings = field(default_factory=PreviewSettings)


def _rotz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _smooth(s: np.ndarray) -> np.ndarray:
    """Quintic 0 -> 1 with zero speed and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s * s)


class GaitSample(NamedTuple):
    """One period of the gait: swing side (None in double support) and the references."""

    swing: str | None
    com: np.ndarray
    com_velocity: np.ndarray
    swing_position: np.ndarray | None
    swing_velocity: np.ndarray | None
    swing_yaw: float | None


class Gait:
    """A whole walk, planned at its start and read one period at a time.

    Args:
        left, right: the feet's current placements (sole sites) [m, rad].
        command: the displacement to walk.
        com: current CoM (x, y, z) [m]; its height is the LIPM height.
        ground_z: height of the soles [m].
        sole_offset: sole-centre offset (x, y) from the sole site in each foot frame [m] (the ZMP target).
        dt_s: control period [s].
    """

    def __init__(
        self, left: Footstep, right: Footstep, command: WalkCommand, com: np.ndarray, ground_z: float,
        sole_offset: dict[str, np.ndarray], dt_s: float, settings: GaitSettings = GaitSettings(),
    ) -> None:
        self.settings, self.dt, self.ground_z = settings, dt_s, ground_z
        self.steps = plan_footsteps(left, right, command, settings.footsteps)
        self.com_height = float(com[2])
        feet = {"left": left, "right": right}

        def center(f: Footstep) -> np.ndarray:
            return np.array([f.x, f.y]) + _rotz(f.yaw)[:2, :2] @ sole_offset[f.side]

        n_start, n_ss, n_ds, n_end = (max(1, int(round(t / dt_s))) for t in
                                      (settings.start_s, settings.single_s, settings.double_s, settings.end_s))
        zmp, swing, starts = [], [], []
        prev = np.asarray(com[:2], dtype=float)
        for j, step in enumerate(self.steps):
            stance = center(feet[other(step.side)])
            n_move = n_start if j == 0 else n_ds
            zmp.append(prev + (stance - prev) * (np.arange(1, n_move + 1) / n_move)[:, None])
            swing += [None] * n_move
            zmp.append(np.repeat(stance[None], n_ss, axis=0))
            starts.append((len(swing), feet[step.side], step))
            swing += [step.side] * n_ss
            feet[step.side] = step
            prev = stance
        final = (center(feet["left"]) + center(feet["right"])) / 2
        zmp.append(prev + (final - prev) * (np.arange(1, n_end + 1) / n_end)[:, None])
        swing += [None] * n_end
        zmp_ref = np.vstack(zmp)
        preview = PreviewSettings(dt_s, self.com_height - ground_z, settings.preview.horizon_s,
                                  settings.preview.q_error, settings.preview.r_jerk)
        traj = preview_com(zmp_ref, np.asarray(com[:2], dtype=float), preview)
        self.zmp_ref, self.com_xy, self.com_vel, self.zmp = zmp_ref, traj.position, traj.velocity, traj.zmp
        self.swing_side = swing
        self.final = feet
        k = len(swing)
        self.swing_pos = np.full((k, 3), np.nan)
        self.swing_vel = np.full((k, 3), np.nan)
        self.swing_yaw = np.full(k, np.nan)
        for i0, a, b in starts:
            s = (np.arange(1, n_ss + 1)) / n_ss
            sxy = _smooth((s - 0.15) / 0.7)  # lift first, travel, then set down
            yaw = a.yaw + sxy * math.atan2(math.sin(b.yaw - a.yaw), math.cos(b.yaw - a.yaw))
            self.swing_pos[i0:i0 + n_ss, 0] = a.x + sxy * (b.x - a.x)
            self.swing_pos[i0:i0 + n_ss, 1] = a.y + sxy * (b.y - a.y)
            self.swing_pos[i0:i0 + n_ss, 2] = ground_z + settings.step_height_m * np.sin(np.pi * s) ** 2
            self.swing_yaw[i0:i0 + n_ss] = yaw
            seg = np.vstack([[a.x, a.y, ground_z], self.swing_pos[i0:i0 + n_ss]])
            self.swing_vel[i0:i0 + n_ss] = np.diff(seg, axis=0) / dt_s
        self.length = k

    def sample(self, k: int) -> GaitSample:
        """The references of period k (clamped to the last period)."""
        k = min(max(k, 0), self.length - 1)
        side = self.swing_side[k]
        if side is None:
            return GaitSample(None, self.com_xy[k], self.com_vel[k], None, None, None)
        return GaitSample(side, self.com_xy[k], self.com_vel[k], self.swing_pos[k], self.swing_vel[k],
                          float(self.swing_yaw[k]))

    def tick(self, k: int) -> TickPlan:
        """The balancer's constraint set at period k: stance feet fixed, swing foot and CoM tracked."""
        g = self.sample(k)
        com = np.array([g.com[0], g.com[1]])
        if g.swing is None:
            return TickPlan(Phase.WALK, SIDES, None, 0.0, com_target=com, com_velocity=g.com_velocity,
                            imitate_legs=False, com_height=self.com_height)
        swing = SwingTarget(g.swing, g.swing_position, _rotz(g.swing_yaw), g.swing_velocity,
                            self.settings.swing_speed)
        return TickPlan(Phase.WALK, (other(g.swing),), None, 0.0, com_target=com, com_velocity=g.com_velocity,
                        swing=swing, imitate_legs=False, com_height=self.com_height, swing_hard=True)

    def done(self, k: int) -> bool:
        return k >= self.length
