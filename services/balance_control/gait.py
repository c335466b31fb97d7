"""Walking gait: footsteps -> ZMP reference -> preview-control CoM, plus swing-foot trajectories, sampled per period."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from services.balance_control.footsteps import Footstep, FootstepSettings, Stance, WalkCommand, plan_footsteps, wrap
from services.balance_control.preview import GRAVITY, PreviewSettings, preview_com, start_response
from services.balance_control.support import SIDES, other
from services.balance_control.transitions import Phase, SwingTarget, TickPlan
from shared.errors import ModelError


@dataclass(frozen=True)
class GaitSettings:
    """Attributes (times [s], lengths [m]): single_s / double_s per step; start_s / end_s double support
    before the first and after the last step; step_height_m swing apex; swing_speed cap [m/s] of the
    swing-foot feedback; footsteps, preview: their settings (preview's dt and CoM height are set by the gait).
    0.5 s + 0.2 s per step (1.4 Hz; NAOqi walks at up to ~2 Hz) with the 4 cm steps of
    FootstepSettings: 1 m in ~20 s. It needs qp.leg_velocity_scale 0.6: at 0.4 the swing foot's
    equality became infeasible (knee rate at its cap), the QP held and the NAO fell (8 cm foot
    strides, 1 m walk). 0.45 s + 0.15 s walked the long test walks but, tried together with faster
    arms (qp.upper_velocity_scale 0.8), fell on punch and dance_a in scripts/bench_imitation_inprocess.py.
    Alone (arms as they are), 0.45 s + 0.15 s and 10 cm steps (footsteps.max_step_x_m), each and both,
    left walk, kick and dance_a unchanged and moved punch by -.004 to +.012 (noise seeds 0-2): the
    judged frames end before a faster walk would show (the clip's 1 s tail).

    max_com_height_m: the highest CoM a walk runs at, over the soles [m]; None: the stand pose's
    (knees bent 0.7 rad, NAOqi's walk-init posture; BalanceController works it out from its model).
    A walk holds its CoM at the height it starts at, lowered to this: a person standing straight
    maps to straight knees, and a walk planned at that height (1 cm higher) kept the stance leg
    straight under the swing, a singular leg: the NAO fell on a plain 0.3 m walk."""

    single_s: float = 0.5
    double_s: float = 0.2
    start_s: float = 0.8
    end_s: float = 1.0
    step_height_m: float = 0.02
    swing_speed: float = 0.3
    max_com_height_m: float | None = None
    footsteps: FootstepSettings = field(default_factory=FootstepSettings)
    preview: PreviewSettings = field(default_factory=PreviewSettings)


LIPM_HEIGHT_STEP_M = 0.001


def preview_model(settings: GaitSettings, dt_s: float, height_m: float) -> PreviewSettings:
    """The preview model of a walk whose CoM starts ``height_m`` over the soles, the height rounded to
    ``LIPM_HEIGHT_STEP_M``. Its gains (a Riccati solve, 1.7 ms) are cached per model; at the measured
    height itself every walk missed that cache inside the control period that starts it. 0.5 mm of
    ~260 mm moves the pendulum's time constant by 0.1 %."""
    p = settings.preview
    height = round(height_m / LIPM_HEIGHT_STEP_M) * LIPM_HEIGHT_STEP_M
    return PreviewSettings(dt_s, height, p.horizon_s, p.q_error, p.r_jerk)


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
    """A whole walk, planned before it starts (at once, or ``in_stages`` and then ``rebase``d to the
    CoM it starts from) and read one period at a time; ``stop`` ends it early.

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
        for _ in self._plan(left, right, command, com, ground_z, sole_offset, dt_s, settings):
            pass

    @classmethod
    def in_stages(
        cls, left: Footstep, right: Footstep, command: WalkCommand, com: np.ndarray, ground_z: float,
        sole_offset: dict[str, np.ndarray], dt_s: float, settings: GaitSettings = GaitSettings(),
    ) -> Iterator[Gait | None]:
        """The plan ``Gait(...)`` makes, one stage per ``next()``: the footsteps, the ZMP layout, the CoM's
        preview, the swing profiles. Yields None after each stage but the last, then the gait.
        balance-control runs one stage per control period while a walk waits to start, so that no
        period carries the whole plan (2-5 ms for 15-51 steps), and ``rebase``s it at the start."""
        gait = cls.__new__(cls)
        for _ in gait._plan(left, right, command, com, ground_z, sole_offset, dt_s, settings):
            yield None
        yield gait

    def _plan(self, left, right, command, com, ground_z, sole_offset, dt_s, settings) -> Iterator[None]:
        self.settings, self.dt, self.ground_z = settings, dt_s, ground_z
        self.steps = plan_footsteps(left, right, command, settings.footsteps)
        self.com_height = float(com[2])
        self._model = preview_model(settings, dt_s, self.com_height - ground_z)
        self.stopped_at: int | None = None
        self._start_feet = {"left": left, "right": right}
        self._com0 = np.asarray(com[:2], dtype=float)
        self._offset = sole_offset
        self._n = {name: max(1, int(round(t / dt_s))) for name, t in
                   (("start", settings.start_s), ("single", settings.single_s), ("double", settings.double_s),
                    ("end", settings.end_s))}
        yield
        zmp_ref, swing, starts, feet = self._layout(self.steps)
        yield
        traj = preview_com(zmp_ref, self._com0, self._model)
        yield
        self._set(zmp_ref, swing, starts, feet, traj.position, traj.velocity, traj.zmp)

    def rebase(self, com: np.ndarray) -> None:
        """Start the plan, not walked yet, from ``com`` (x, y, z) [m] instead of the CoM it was planned from.

        The CoM plan is linear in its start, which enters only the initial state and the start
        shift's ZMP ramp (from the CoM to the first stance foot), so adding the response to a unit
        start offset (``start_response``, cached per model) gives the plan ``Gait(..., com, ...)``
        makes, provided both heights round to the same preview model (``preview_model``): the model
        is kept, the CoM height reference becomes ``com``'s.

        Raises:
            ModelError: the gait has been stopped (its plan is no longer the start's) or has no steps
                (its only ZMP ramp, the end shift, starts from the CoM as well).
        """
        if self.stopped_at is not None or not self.steps:
            raise ModelError("only a gait with steps that has not been stopped can be rebased")
        delta = np.asarray(com[:2], dtype=float) - self._com0
        n = self._n["start"]
        unit = start_response(self._model, n)
        m = min(len(unit.position), self.length)
        self.com_xy[:m] += unit.position[:m, None] * delta
        self.com_vel[:m] += unit.velocity[:m, None] * delta
        self.zmp[:m] += unit.zmp[:m, None] * delta
        self.zmp_ref[:n] += (1.0 - np.arange(1, n + 1) / n)[:, None] * delta
        self._com0 = self._com0 + delta
        self.com_height = float(com[2])

    def _center(self, f: Footstep) -> np.ndarray:
        """The sole centre of a placement (the ZMP target while it stands alone)."""
        c, s = math.cos(f.yaw), math.sin(f.yaw)
        ox, oy = self._offset[f.side][:2].tolist()
        return np.array([f.x + c * ox - s * oy, f.y + s * ox + c * oy])

    def _layout(self, steps: list[Footstep]) -> tuple[np.ndarray, list, list, dict[str, Footstep]]:
        """ZMP reference, swing side per period, (swing start period, from, to) per step and the
        final feet for ``steps`` from the start feet. Step j's periods depend on j only, so two
        plans that share their first steps share their layout up to the first step they differ in."""
        n = self._n
        feet = dict(self._start_feet)
        zmp, swing, starts = [], [], []
        prev = self._com0
        ramps = {m: (np.arange(1, m + 1) / m)[:, None] for m in (n["start"], n["double"])}  # shared by every step
        hold = np.ones((n["single"], 1))
        for j, step in enumerate(steps):
            stance = self._center(feet[other(step.side)])
            n_move = n["start"] if j == 0 else n["double"]
            zmp.append(prev + (stance - prev) * ramps[n_move])
            swing += [None] * n_move
            zmp.append(hold * stance)
            starts.append((len(swing), feet[step.side], step))
            swing += [step.side] * n["single"]
            feet[step.side] = step
            prev = stance
        final = (self._center(feet["left"]) + self._center(feet["right"])) / 2
        zmp.append(self._end_ramp(prev, final))
        swing += [None] * n["end"]
        return np.vstack(zmp), swing, starts, feet

    def _end_ramp(self, prev: np.ndarray, final: np.ndarray) -> np.ndarray:
        """The end phase's ZMP reference: linear from prev to final over end_s."""
        n = self._n["end"]
        return prev + (final - prev) * (np.arange(1, n + 1) / n)[:, None]

    def _set(self, zmp_ref, swing, starts, feet, com_xy, com_vel, zmp) -> None:
        settings, ground_z, dt_s = self.settings, self.ground_z, self.dt
        self.zmp_ref, self.com_xy, self.com_vel, self.zmp = zmp_ref, com_xy, com_vel, zmp
        self.swing_side = swing
        self.final = feet
        self._starts = starts
        k = len(swing)
        n_ss = self._n["single"]
        self.swing_pos = np.full((k, 3), np.nan)
        self.swing_vel = np.full((k, 3), np.nan)
        self.swing_yaw = np.full(k, np.nan)
        if starts:  # every swing has the same profile in time: all steps at once, (steps, n_ss)
            s = (np.arange(1, n_ss + 1)) / n_ss
            sxy = _smooth((s - 0.15) / 0.7)  # lift first, travel, then set down
            i0 = np.array([st[0] for st in starts])
            ends = np.array([(a.x, a.y, a.yaw, b.x, b.y, b.yaw) for _, a, b in starts]).T
            ax, ay, ayaw, bx, by, byaw = ends[:, :, None]
            rows = i0[:, None] + np.arange(n_ss)
            pos = np.empty((len(starts), n_ss + 1, 3))  # with the lift-off point first, for the velocity
            pos[:, 0, 0], pos[:, 0, 1], pos[:, 0, 2] = ends[0], ends[1], ground_z
            pos[:, 1:, 0] = ax + sxy * (bx - ax)
            pos[:, 1:, 1] = ay + sxy * (by - ay)
            pos[:, 1:, 2] = ground_z + settings.step_height_m * np.sin(np.pi * s) ** 2
            self.swing_pos[rows] = pos[:, 1:]
            self.swing_yaw[rows] = ayaw + sxy * np.arctan2(np.sin(byaw - ayaw), np.cos(byaw - ayaw))
            self.swing_vel[rows] = np.diff(pos, axis=1) / dt_s
        self.length = k

    def stop(self, k: int, landing: Callable[[str], Stance] | None = None) -> bool:
        """Stop the walk early, from period k on (the next period to run): the step in the air (or
        whose swing starts at k) is finished, the steps after it are dropped, and the other foot is
        set down beside the last one landed (stance width, same yaw) or, with ``landing``, where
        landing(side) puts it relative to that foot (BalanceSettings.walk_stop_at_targets: the
        person's stance from the mapped leg targets, clamped to a step); then the end_s shift of the
        CoM to between the feet. Stopped before the first swing, the CoM goes back between the
        feet. The CoM is re-planned by preview control from its planned state at k (position,
        velocity, acceleration, ZMP error integral), so its reference stays continuous; periods
        before k are unchanged. Returns False (nothing changed) when the walk is already in its
        last step or end phase, stopped, or over.
        """
        if self.stopped_at is not None or k >= self.length or k < 0:
            return False
        m = sum(1 for i0, _, _ in self._starts if i0 <= k)
        if m == len(self.steps):
            return False
        if m == 0:
            steps: list[Footstep] = []
            feet = dict(self._start_feet)
            final = (self._center(feet["left"]) + self._center(feet["right"])) / 2
            n_end = self._n["end"]
            tail = self._end_ramp(self.zmp_ref[k], final)
            zmp_ref = np.vstack([self.zmp_ref[:k], tail])
            swing, starts = self.swing_side[:k] + [None] * n_end, []
        else:
            steps = list(self.steps[:m])
            last = steps[-1]
            side = other(last.side)
            sign = 1.0 if side == "left" else -1.0
            width = self.settings.footsteps.stance_width_m
            beside = Footstep(side, last.x - sign * width * math.sin(last.yaw), last.y + sign * width * math.cos(last.yaw),
                              last.yaw)
            if landing is not None:  # the targets' stance relative to the foot landed last
                rel = landing(side)
                c, sn = math.cos(last.yaw), math.sin(last.yaw)
                beside = Footstep(side, last.x + c * rel.dx_m - sn * rel.dy_m, last.y + sn * rel.dx_m + c * rel.dy_m,
                                  wrap(last.yaw + rel.dyaw_rad))
            placed = self._start_feet[side]
            for st in steps:
                if st.side == side:
                    placed = st
            if math.hypot(beside.x - placed.x, beside.y - placed.y) > 1e-6 or abs(wrap(beside.yaw - placed.yaw)) > 1e-6:
                steps.append(beside)
            zmp_new, swing_new, starts, feet = self._layout(steps)
            zmp_ref, swing = np.vstack([self.zmp_ref[:k], zmp_new[k:]]), self.swing_side[:k] + swing_new[k:]
        g = GRAVITY
        zc = self._model.com_height_m  # the plan's cart-table height (its ZMP arrays were made with it)
        acc = (self.com_xy[k] - self.zmp[k]) * g / zc  # the cart-table ZMP is com - zc / g * acc
        err = np.sum(self.zmp[:k] - self.zmp_ref[:k], axis=0)
        traj = preview_com(zmp_ref[k:], self.com_xy[k], self._model, self.com_vel[k], acc, err)
        self.steps = steps
        self._set(zmp_ref, swing, starts, feet, np.vstack([self.com_xy[:k], traj.position]),
                  np.vstack([self.com_vel[:k], traj.velocity]), np.vstack([self.zmp[:k], traj.zmp]))
        self.stopped_at = k
        return True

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
