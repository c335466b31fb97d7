"""BalanceController: joint targets + mode (+ walk command) -> a stable NAO joint command, once per control period."""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import mujoco
import numpy as np

from services.balance_control.footsteps import (
    Footstep, Stance, WalkCommand, clamp_stance, compose, inverse, relative, split, within_limits,
)
from services.balance_control.gait import Gait, GaitSettings, preview_model
from services.balance_control.preview import closed_loop
from services.balance_control.qp import Equality, Inequality, Problem, QpSettings, Task, WholeBodyQp, relax, rotation_error
from services.balance_control.support import SIDES, Feet, FootPose, Mode, Polygon, parse_mode
from services.balance_control.transitions import (
    Phase, Snapshot, SupportMachine, TickPlan, TransitionSettings, flat, mode_from_contacts,
)
from shared.errors import ModelError, SolverError
from shared.robots.nao import ACTUATED_JOINTS, NAO_JOINTS, joint_vector, load_model, stand_pose

POLYGON_ROWS = 8
"""CoM-polygon inequality rows per period (a hull of two soles has at most 8 edges)."""

ANKLE_GOAL_SHARE = 0.8
"""The one-foot CoM goal stays this far within the ankle's reach (BalanceSettings.ankle_torque_share)."""

LEG_JOINTS = tuple(n for n in NAO_JOINTS if any(k in n for k in ("Hip", "Knee", "Ankle")))
WALK_STOPS = ("off", "single", "mode")
"""BalanceSettings.walk_stop values: when a walk under way is stopped early (Gait.stop)."""

ARM_JOINTS = tuple(n for n in NAO_JOINTS if any(k in n for k in ("Shoulder", "Elbow", "Wrist")))


@dataclass(frozen=True)
class BalanceSettings:
    """Attributes: dt_s control period [s]; target_gain fraction of the target error closed per period;
    foot_gain / task_gain feedback per period on fixed-foot drift / task errors; *_weight task weights
    (joint tracking has weight 1); polygon_time_s: the CoM may approach a polygon edge at
    (distance / polygon_time_s), so it slows down smoothly (no jerk that tips the real robot);
    com_time_s: time constant of the CoM tasks' feedback [s]; com_speed cap [m/s] of CoM motion toward a (shrunk) polygon it is outside of;
    max_com_speed / max_walk_com_speed [m/s] (and qp.max_base_rate) keep motion quasi-static
    (max_walk_com_speed applies while the CoM follows a planned path: walking, the transition shift)
    (seed 2 §5 treats imitation as quasi-static: faster motion topples the robot in physics even
    with the static CoM inside the polygon); droop_compensation: add the static gravity torque /
    servo kp to each setpoint (position servos sag under load; NAO's hip roll by ~2 deg on one leg);
    hold_leg_weight / place_leg_weight: the leg joints' tracking weight while the support machine or
    the gait holds them (target rate 0: they move only as far as the feet, CoM and torso tasks
    need), ramped back to 1 over leg_blend_s; place_leg_weight while the free foot is set flat and
    lowered (FLATTEN, LOWER), hold_leg_weight in the other held phases (shift, lift, walking).
    While walking the knees' target is the stand pose's bend (0.7 rad), not their rate 0, and on
    (or shifting onto) one leg its knee's target is at least that: on straight knees (a person
    standing straight) a walk kept the stance knee straight, singular, and fell, and so did a
    one-leg stand (with QpSettings.knee_min_rad and GaitSettings.max_com_height_m; README,
    balance-control).
    Why 0.2 (was 0.1 for all): the held legs bend less for the torso-tilt and CoM tasks, so they
    stay nearer the person's (measured, scripts/bench_imitation_inprocess.py --tilt on --no-bypass,
    noise seeds 0, 1, 2, 0 falls: double-support WBF/LLF walk +.002-.003/+.004-.005, punch
    +.006-.012/+.002-.005, every clip's all-frame WBF and LLF equal or higher). Why 0.1 while
    placing: 0.2-0.3 there made the foot bounce at touch-down (the physical CoM 35-44 mm outside
    the contacts for a period or two on the walk clip; the one-leg physics test failed at 0.25);
    0.3 everywhere raised walk further but failed the one-leg physics test at touch-down, 0.5 and
    1.0 let the physical CoM leave the feet by 9-59 mm on walk, punch and dance_a (seed 0); 0.3 with
    0.1 while placing gave walk and punch +.001-.002 with the torso tilt but walk WBF -.005 without.
    leg_blend_s: when the legs go back to imitating (single support reached, back in double
    support) their target rates and weights ramp up over this time [s]: a leg that snapped back to
    its target at full rate rocks the support foot onto an edge in physics;
    walk_arm_speed: cap [rad/s] on the arms' target rates while walking, None: none beyond the
    QP's joint bounds (qp.upper_velocity_scale of the vendor speeds: 2.9-3.3 rad/s at the shoulders
    and elbows). The ZMP gait models a point mass, and arms swung at full speed while walking once
    toppled the NAO in the dance_a clip, so the cap was 2.0. Since the ankle-reach bound
    (ankle_torque_share) and the landing settle, the NAO without a cap fell in none of 39 clip runs
    (scripts/bench_imitation_inprocess.py --no-bypass: the four clips at noise seeds 0-2 with the
    torso tilt on and off, walk at speeds 0.25, 0.3 and 0.4 (with a cap of 4, which binds the wrist
    yaws only: the same figures as with 2, and as with none at 0.3), kick, punch and dance_a at 0.5
    and 0.25), with the same least physical CoM margins at speed 1 (dance_a at 0.5: -28 -> -7 mm).
    Against 2.0 at speed 1, all frames: WBF kick +.007-.010, punch +.008-.015, dance_a
    +.003-.010, LLF +.005-.010; double support: punch +.013-.039, kick +.007-.009, dance_a
    -.007-.016 (its arms chase targets that cross the shoulders' unreachable back); single support
    +.011-.031; walk unchanged (its arms are slow);
    walk_settle_s: a queued walk starts once the robot has stood in double support this long [s]
    (a walk started in the period the free foot touched down toppled the NAO in the punch clip).
    walk_queue_max: walks kept waiting behind the one under way. A command that arrives while the
    robot walks (the person's next locomotion loop, ~1 s later, long before the ~6 cm/s gait has
    covered the last) is composed with the last one waiting (footsteps.compose: the robot then
    ends where the person's loops add up to) while that stays within the planner's max_command,
    else it waits as a walk of its own; one beyond walk_queue_max waiting walks is dropped and
    counted (walks_dropped). Before, a new command replaced the one waiting, so a person who
    walked three loops moved the robot by the first and the last only.
    walk_stop: when a walk under way ends early (Gait.stop: the step in the air lands, the other
    foot is set beside it, the CoM returns between the feet; the walks waiting are dropped) after the
    mode messages said "walking": "single": at a one-leg mode message (the person stands on one
    leg: a kick, a punch's lunge); "mode": at any mode message that is not walking (also the
    loop start at which the person has stopped travelling); "off": every walk runs to its end
    (the behaviour before). Why: the gait covers ~6 cm/s (4 cm increments at 0.7 s a step), the
    person in the DeepMimic clips up to 1.3 m and 2.7 rad in one 1 s locomotion loop, so one
    command became a 15-37 s walk and the robot walked through the person's kicks and punches
    (66-80 % of the judged frames). Measured (scripts/bench_imitation_inprocess.py --tilt on
    --no-bypass --set walk_stop=..., noise seeds 0, 1, 2, 0 falls in all): "single" raised the
    all-frame WBF of every clip at every seed over "off" (walk +.007-.009, kick +.008, punch
    +.002-.004, dance_a +.012-.014) and cut the robot's walking share (walk 67 -> 27 %, kick
    66 -> 52 %, punch 78 -> 69 %, dance_a 80 -> 66 %); "mode" cut it further (walk, kick 1 %) and
    gave kick +.015-.020 but cost walk .008-.011 (the robot then steps through the walking
    person's FSR single-support phases instead of walking).
    polygon_slack_linear / polygon_slack_quadratic: the CoM-polygon rows are soft: each may give by
    a slack s >= 0 [m/s] at a cost linear * s + 1/2 quadratic * s^2. Why soft: as hard rows, a CoM
    already outside the shrunk polygon near a corner of feet turned in the world (after a walk
    with a turn) needs a CoM speed beyond max_com_speed along an axis, so the QP was infeasible
    (OSQP primal-infeasible in 2 of 19 demo runs); soft, the QP is feasible whenever the feet,
    clearance and limit rows are, and moves the CoM back in as fast as they allow. The linear
    weight is above the rows' multipliers, so the slack stays 0 where the hard formulation is
    feasible (an exact penalty: DAQP on the soft QP of every 5th period of scripts/bench_balance_qp.py's
    sequence, 73 of 490 with a polygon row active, left every slack at 0).
    torso_tilt_weight: weight of the task that turns the torso to the person's tilt (roll and pitch
    relative to gravity, yaw free; step's torso_tilt) outside walking, 0: off; torso_tilt_max_rad:
    each angle is clipped to +-this [rad]; torso_tilt_rate: cap [rad/s] on the task's angular
    velocity. A task, not a constraint: the feet, CoM and limit rows win, so the robot leans only
    as far as its balance allows. torso_tilt_walk_max_rad: while walking the gait's torso task
    (torso_weight) turns the torso to the feet's mean heading and this tilt, clipped to +-this [rad]
    (0: upright, the ZMP gait's point-mass model).
    walk_stop_at_targets: a stopped walk (walk_stop) sets its last foot down where the mapped leg
    targets put it relative to the foot landed before it (target_stance: the person's stance on the
    NAO's legs, clamped to the gait's step limits and 1 cm between the soles), not beside it. Measured
    (scripts/bench_imitation_inprocess.py --tilt on --no-bypass, noise seeds 0, 1, 2, 0 falls, the
    same mode switches): punch, the only clip whose walks are stopped after a step, double support
    WBF/LLF +.003-.004/+.006-.007, single and walking within -.001 WBF and +.002-.005 LLF; walk, kick,
    dance_a unchanged (their walks are stopped before the first step or outlast the clip). Tried and
    not kept (the same bench): every single -> double landing at the targets' stance (walk double
    support -.026/-.012 and -.027/-.011 at seeds 0 and 2: the person's stance in the walk clip flips
    from 17 cm behind to 18 cm ahead within a step, so a foot placed 4 cm ahead is on the wrong side
    at the next pass start; punch -.014/-.004 at seed 2), the same with the sideways and turn parts
    only (punch double -.022/-.007, seed 0), and a stance step in double support when the targets'
    stance stayed off by > 2 cm / 0.1 rad for 0.2 s (seed 0: walk unchanged, its double supports last
    1-2 frames; punch double -.011/-.005; after 0 s the physical CoM left the feet by 38 mm on walk).
    walk_plan_in_stages: a queued walk is planned one stage per period while it waits in double
    support (Gait.in_stages: footsteps, ZMP layout, CoM preview, swing profiles) and moved to the
    CoM of the period it starts in (Gait.rebase, exact), instead of whole in that period: planning
    a 15-51-step walk took 2-5 ms on top of the period's 2.5-3 ms, which held up the command that
    answered any targets arriving meanwhile (balance-control's capture -> command p99). A walk
    queued after the robot has already stood walk_settle_s starts 3 periods later than before.
    foot_speed_max [m/s] / foot_rate_max [rad/s]: caps on each support foot's drift correction
    (foot_gain error / dt; above 1 mm / 6 mrad of error). Uncapped, a foot set down 0.013 rad off
    flat with its ankle roll at the limit asked 0.66 rad/s of the other joints in one period, more
    than they could give, and the QP had no solution: scripts/bench_qp_failures.py --clips walk
    --seeds 0-39 (--uncapped) failed in 21 of 40 runs uncapped, in none capped (the development clips' judged
    figures the same within .0005, scripts/bench_imitation_inprocess.py --seed 0).
    relax_failed_qp: when the QP has no solution, solve its relaxed problem (qp.relax: the feet's
    drift correction, and the swing foot's planned twist, cut to the share alpha the joints can
    give; a hard row v = 0 breaks made soft) before holding the last stable pose. Holding leaves the
    QP model where it was, so the same problem failed again every period: the walk clip replayed at
    10/3 speed with 0-30 ms delivery jitter (scripts/bench_qp_failures.py --clips walk --seeds 0-39 --uncapped,
    before foot_rate_max capped the correction that failed there) failed in 21 of 40 runs and held 9-122 periods in each (in one case examined
    a quick lift and lower had set the foot down 0.013 rad off flat with its ankle roll at the limit); relaxed,
    the same runs solved 1-3 periods relaxed (alpha 0.43-0.99) and held none. No fall either way;
    punch (seeds 0-19) had no failed period. False: hold at once, as seed 2 prescribes.
    walk_chain_correction / walk_end_correction: when a walk ends, what the robot fell short of it
    (_correct_walk: the feet's planar displacement in the QP model, which walks its plan exactly,
    against the measured robot's) is added to the walk waiting, or walked before it when the two do
    not fit the planner's limits (chain); with none waiting it is walked on its own when beyond
    walk_correction_min (end; not after a walk stopped early or after such a correction). The
    physical steps land 1-4 mm short of the plan (servo compliance; measured over a 1 m walk: each
    foot moved 946-949 of the model's 1000 mm in the air and slid 9-12 mm on the ground), so a walk
    ended ~5 % short and a chain gathered every walk's shortfall. deepmimic:walk:cycles=4 (five
    commands adding up to 4.88 m ahead, 0.05 m right, 0.20 rad; scripts/bench_imitation_inprocess.py
    --clips walk:cycles=4 --passes 1 --tail-s 115 --no-bypass), the torso: open loop 4.74 m ahead,
    0.31 m right, turned 0.11 rad; chain 4.86 m, 0.12 m, 0.16 rad (five corrections of 2-26 mm and
    up to 0.017 rad, two walked on their own); chain and end 4.89 m, 0.12 m, 0.19 rad, the feet's
    midpoint 4.877 m ahead and 0.093 m right, 1.7 mm from where the commands end composed from the
    feet's start stance (turned -0.0079 rad: the stand pose). A 1 m walk: 0.945 m open loop, within 3.1 mm with the end correction
    (a 2-step walk, ~3 s more). walk_correction_max: a shortfall beyond ±(dx, dy [m], dtheta [rad])
    is not one (a slip, a push) and is left alone.
    ankle_torque_share: on one foot, the CoM is also kept within the reach of the stance ankle's
    servos: its ground point at most share x tau_max / (m g) from the ankle along the foot's x (the
    pitch servo's torque limit) and y (roll), the static load one servo carries alone. The sole
    reaches 105 mm ahead of the ankle, but the ankle pitch servo's 3.0 N·m holds the 5.3 kg robot's
    CoM only 58 mm ahead (roll: 3.3 N·m, 64 mm); share 0.3: 17 mm and 19 mm. The transitions' CoM
    goal, the sole's centre (25 mm ahead), is brought within ANKLE_GOAL_SHARE of that reach
    (_one_foot_centre; sent to the centre, the CoM met the bound as the foot lifted). Without it, following
    deepmimic walk at 0.25-0.4 speed (the person stands 1-2.4 s on one leg while the free leg
    reaches forward) the QP put its model CoM up to 40 mm ahead of the ankle, inside the sole; the
    physical ankle pitch sagged and rocked under the load, the measured CoM ran past 58 mm, the servo
    saturated and the robot fell forward in 9 of 9 runs (speeds 0.25, 0.3, 0.4, noise seeds 0-2;
    scripts/bench_imitation_inprocess.py --clips walk --speed S --seed N). Now 2 of 9 (0.3 speed,
    seeds 0 and 2); share 0.6 fell in 7 of 9, 0.4 in 3. At speed 1 (seed 0, 0 falls either way)
    the double-support WBF of punch drops .882 -> .873, the other clips' judged figures are within
    .002, and the least physical CoM margin rises (walk 1.1 -> 22.3 mm, punch 5.6 -> 26.1). None:
    the sole alone (and the transitions' CoM goal the sole's centre).
    """

    dt_s: float = 0.01
    target_gain: float = 0.1
    foot_gain: float = 0.5
    foot_speed_max: float = 0.05
    foot_rate_max: float = 0.3
    task_gain: float = 0.3
    polygon_time_s: float = 0.25
    com_time_s: float = 0.3
    com_speed: float = 0.03
    max_com_speed: float = 0.03
    max_walk_com_speed: float = 0.4
    com_weight: float = 100.0
    com_height_weight: float = 30.0
    swing_weight: float = 300.0
    torso_weight: float = 10.0
    hold_leg_weight: float = 0.2
    place_leg_weight: float = 0.1
    leg_blend_s: float = 2.0
    walk_arm_speed: float | None = None
    walk_settle_s: float = 0.3
    walk_queue_max: int = 4
    walk_stop: str = "single"
    droop_compensation: bool = True
    polygon_slack_linear: float = 1e3
    polygon_slack_quadratic: float = 1e4
    torso_tilt_weight: float = 3.0
    torso_tilt_max_rad: float = 0.6
    torso_tilt_rate: float = 0.2
    torso_tilt_walk_max_rad: float = 0.35
    walk_stop_at_targets: bool = True
    walk_plan_in_stages: bool = True
    relax_failed_qp: bool = True
    walk_chain_correction: bool = True
    walk_end_correction: bool = True
    walk_correction_min: tuple[float, float, float] = (0.01, 0.01, 0.03)
    walk_correction_max: tuple[float, float, float] = (0.15, 0.1, 0.3)
    ankle_torque_share: float | None = 0.3
    qp: QpSettings = field(default_factory=QpSettings)
    transitions: TransitionSettings = field(default_factory=TransitionSettings)
    gait: GaitSettings = field(default_factory=GaitSettings)

    def __post_init__(self) -> None:
        if abs(self.qp.dt_s - self.dt_s) > 1e-12:
            object.__setattr__(self, "qp", QpSettings(**{**self.qp.__dict__, "dt_s": self.dt_s}))
        if not (self.foot_speed_max > 0 and self.foot_rate_max > 0):
            raise ModelError(f"BalanceSettings: foot_speed_max and foot_rate_max must be > 0, got {self.foot_speed_max}, {self.foot_rate_max}")
        if not (0 < self.target_gain <= 1 and 0 < self.foot_gain <= 1 and 0 < self.task_gain <= 1):
            raise ModelError("BalanceSettings: target_gain, foot_gain and task_gain must lie in (0, 1]")
        if self.walk_arm_speed is not None and not self.walk_arm_speed > 0:
            raise ModelError(f"BalanceSettings: walk_arm_speed must be > 0 [rad/s], got {self.walk_arm_speed}")
        if self.walk_stop not in WALK_STOPS:
            raise ModelError(f"BalanceSettings: walk_stop must be one of {WALK_STOPS}, got {self.walk_stop!r}")
        if not self.walk_settle_s >= 0:
            raise ModelError(f"BalanceSettings: walk_settle_s must be >= 0 [s], got {self.walk_settle_s}")
        if not (isinstance(self.walk_queue_max, int) and self.walk_queue_max >= 1):
            raise ModelError(f"BalanceSettings: walk_queue_max must be an integer >= 1, got {self.walk_queue_max!r}")
        if not (0 < self.hold_leg_weight <= 1 and 0 < self.place_leg_weight <= 1):
            raise ModelError("BalanceSettings: hold_leg_weight and place_leg_weight must lie in (0, 1], got "
                             f"{self.hold_leg_weight} and {self.place_leg_weight}")
        if not self.leg_blend_s > 0:
            raise ModelError(f"BalanceSettings: leg_blend_s must be > 0 [s], got {self.leg_blend_s}")
        if not (self.torso_tilt_weight >= 0 and self.torso_tilt_rate > 0
                and 0 <= self.torso_tilt_max_rad <= math.pi / 2 and 0 <= self.torso_tilt_walk_max_rad <= math.pi / 2):
            raise ModelError("BalanceSettings: need torso_tilt_weight >= 0, torso_tilt_rate > 0 and the tilt limits in [0, pi/2]")
        for name in ("walk_correction_min", "walk_correction_max"):
            limits = getattr(self, name)
            if len(limits) != 3 or not all(v >= 0 for v in limits):
                raise ModelError(f"BalanceSettings: {name} must be three limits >= 0 (dx, dy [m], dtheta [rad]), got {limits!r}")
        if self.ankle_torque_share is not None and not 0 < self.ankle_torque_share <= 1:
            raise ModelError(f"BalanceSettings: ankle_torque_share must lie in (0, 1] or be None, got {self.ankle_torque_share}")
        if not (self.polygon_slack_linear > 0 and self.polygon_slack_quadratic > 0):
            raise ModelError("BalanceSettings: polygon_slack_linear and polygon_slack_quadratic must be > 0")


class MeasuredState(NamedTuple):
    """What the robot reports: joint angles (mapping or 26 in NAO_JOINTS order), torso pose or None."""

    q: Mapping[str, float] | np.ndarray
    base_pos: np.ndarray | None = None
    base_quat: np.ndarray | None = None


class Diagnostics(NamedTuple):
    """phase/mode now; com_margin_m: QP model's CoM distance inside the (unshrunk) support polygon [m];
    measured_com_margin_m: the same for the measured state (nan without a base pose); qp_status;
    solve_time_s; held: the QP failed and the last stable pose was held; error: the failed QP's
    message (also when its relaxed problem was solved); correction: 1 when the QP was solved as
    posed, alpha < 1 when only its relaxed problem was (qp.relax: the share of the feet's drift
    correction made), nan when held."""

    phase: str
    mode: str
    com_margin_m: float
    measured_com_margin_m: float
    qp_status: str
    solve_time_s: float
    held: bool
    error: str | None
    com_world: np.ndarray
    correction: float = 1.0


class ControlOutput(NamedTuple):
    """The command for ACTUATED_JOINTS: servo setpoints [rad] (Theta_S plus the droop compensation),
    velocities [rad/s] (theta_dot_S), the stable pose Theta_S itself [rad], and diagnostics."""

    names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    stable: np.ndarray
    diagnostics: Diagnostics


def _rotz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _clip_norm(v: np.ndarray, cap: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= cap else v * (cap / n)


class BalanceController:
    """Whole-body balancer of seeds 1-2 with support transitions and ZMP walking; call step() every dt_s."""

    def __init__(self, settings: BalanceSettings = BalanceSettings(), model: mujoco.MjModel | None = None) -> None:
        self.settings = settings
        self.model = load_model(scene=False) if model is None else model
        self.qp = WholeBodyQp(self.model, settings.qp)
        self.feet = Feet(self.model)
        self.machine = SupportMachine(settings.transitions, settings.dt_s)
        self._fk = mujoco.MjData(self.model)
        self._act = np.array([NAO_JOINTS.index(n) for n in ACTUATED_JOINTS])
        self._legs = np.array([NAO_JOINTS.index(n) for n in LEG_JOINTS])
        self._arms = np.array([NAO_JOINTS.index(n) for n in ARM_JOINTS])
        self._site = self.feet.site
        act_ids = [self.model.actuator(n).id for n in ACTUATED_JOINTS]
        self._kp = self.model.actuator_gainprm[act_ids, 0].copy()
        self._ctrl_lo, self._ctrl_hi = self.model.actuator_ctrlrange[act_ids].T.copy()
        self._ankle_reach = self._ankle_reaches()
        self._lhyp, self._rhyp = NAO_JOINTS.index("LHipYawPitch"), NAO_JOINTS.index("RHipYawPitch")
        self.gait: Gait | None = None
        self._k = 0
        self._walks: deque[WalkCommand] = deque()  # waiting to be walked, the next first (queue_walk)
        self.walks_dropped = 0  # commands dropped on a full queue (BalanceSettings.walk_queue_max)
        self._chain_height: float | None = None  # CoM height of the walks back to back (_walk_com)
        self._walk_from: tuple[WalkCommand, WalkCommand | None] | None = None  # stance (model, measured) a walk began at
        self.walks_corrected = 0  # shortfalls added to the next walk or walked on their own (_correct_walk)
        self._end_correction: WalkCommand | None = None  # the last shortfall queued as a walk of its own
        self._correcting = False  # the walk under way is such a correction
        self.last_shortfall: WalkCommand | None = None
        self._planning: tuple[WalkCommand, Iterator[Gait | None]] | None = None  # a staged plan of `pending`
        self._planned: Gait | None = None
        self._told_walking = False  # the mode messages said walking since the last stop (walk_stop)
        self.refs: dict[str, FootPose] = {}
        self.targets = joint_vector(stand_pose())
        self.torso_tilt: tuple[float, float] | None = None
        self.last_error: SolverError | None = None
        self.last_problem: Problem | None = None
        self.ground_z = 0.0
        self.initialized = False
        self._polygons: dict[tuple[str, ...], object] = {}
        self._last_sides: tuple[str, ...] | None = None
        self._last_measured: MeasuredState | None = None
        self._stand = joint_vector(stand_pose())  # the knees' least reference walking and on one leg (_objective)
        self._knees = np.array([NAO_JOINTS.index(n) for n in ("LKneePitch", "RKneePitch")])
        cap = settings.gait.max_com_height_m
        self.walk_com_height_max = self._stand_com_height() if cap is None else float(cap)

    # --- state ---------------------------------------------------------------------------
    def reset(self, q=None, base_pos=None, base_quat=None) -> None:
        """Put the QP model at joint angles q (default the stand pose) with the soles on z = 0 (or at
        the given torso pose), both feet fixed where they are, phase double."""
        vec = joint_vector(stand_pose() if q is None else q)
        d = self.qp.data
        d.qpos[:] = 0.0
        d.qpos[3] = 1.0
        d.qpos[self.qp.qadr] = vec
        if base_quat is not None:
            quat = np.asarray(base_quat, dtype=float)
            d.qpos[3:7] = quat / np.linalg.norm(quat)
        self.qp.forward()
        if base_pos is not None:
            d.qpos[:3] = base_pos
        else:
            d.qpos[2] -= min(self.feet.corners(d, s)[:, 2].min() for s in SIDES)
        self.qp.forward()
        self.ground_z = float(min(self.feet.corners(d, s)[:, 2].min() for s in SIDES))
        self.refs = {s: self.feet.pose(d, s) for s in SIDES}
        self.targets = vec.copy()
        self.machine = SupportMachine(self.settings.transitions, self.settings.dt_s)
        self.gait, self.initialized = None, True
        self._walks.clear()
        self._chain_height = self._walk_from = self._end_correction = None
        self._correcting = False
        self._planning = self._planned = None
        self._told_walking = False
        self._leg_blend = 1.0
        self._double_s = self.settings.walk_settle_s  # standing since the reset: a walk may start at once
        # the preview gains of a walk from this stance, computed now rather than in the period a walk starts
        closed_loop(preview_model(self.settings.gait, self.settings.dt_s, float(self._walk_com()[2]) - self.ground_z))

    # --- walks waiting ------------------------------------------------------------------------
    @property
    def pending(self) -> WalkCommand | None:
        """The walk that starts next (from double support), None when none waits."""
        return self._walks[0] if self._walks else None

    @property
    def queued_walks(self) -> tuple[WalkCommand, ...]:
        """Every walk waiting, the next first."""
        return tuple(self._walks)

    def queue_walk(self, command: WalkCommand) -> None:
        """Queue a locomotion command (BalanceSettings.walk_queue_max): composed with the last one
        waiting while the two stay within the planner's max_command, else queued after it; dropped
        and counted when walk_queue_max walks already wait."""
        command = WalkCommand(*(float(v) for v in command))
        limits = self.settings.gait.footsteps.max_command
        if self._walks and within_limits(joined := compose(self._walks[-1], command), limits):
            self._walks[-1] = joined
        elif len(self._walks) < self.settings.walk_queue_max:
            self._walks.append(command)
        else:
            self.walks_dropped += 1

    def walk_pieces(self, command: WalkCommand) -> list[WalkCommand]:
        """``command`` as walks the footstep planner takes (footsteps.split), at most as many as the
        controller holds (the one under way and walk_queue_max waiting).

        Raises:
            ModelError: it would take more walks than that, is not finite, or turns a full circle.
        """
        return split(command, self.settings.gait.footsteps.max_command, self.settings.walk_queue_max + 1)

    def drop_walks(self) -> None:
        """Forget every walk waiting (not the one under way)."""
        self._walks.clear()

    @property
    def walk_started_from(self) -> WalkCommand | None:
        """The measured robot's stance (feet midpoint x, y [m] and heading [rad] in the world) when the
        walk under way, or the last one, began; None before any walk or without a measured torso pose."""
        return None if self._walk_from is None else self._walk_from[1]

    @property
    def stable_pose(self) -> np.ndarray:
        """Theta_S in NAO_JOINTS order [rad]."""
        return self.qp.joints

    def _update_targets(self, targets: Mapping[str, float] | None) -> None:
        if targets is None:
            return
        unknown = sorted(set(targets) - set(NAO_JOINTS))
        if unknown:
            raise ModelError(f"unknown NAO joint(s) {unknown}; NAO joints are: {', '.join(NAO_JOINTS)}")
        vec = self.targets.copy()
        for name, value in targets.items():
            vec[NAO_JOINTS.index(name)] = float(value)
        if name_bad := [n for n, x in zip(NAO_JOINTS, vec) if not math.isfinite(x)]:
            raise ModelError(f"non-finite joint target(s) for {name_bad}")
        if "LHipYawPitch" in targets:
            vec[NAO_JOINTS.index("RHipYawPitch")] = vec[NAO_JOINTS.index("LHipYawPitch")]
        self.targets = vec

    # --- one period ----------------------------------------------------------------------
    def step(
        self,
        targets: Mapping[str, float] | None,
        mode: object = Mode.DOUBLE,
        walk: WalkCommand | None = None,
        measured: MeasuredState | None = None,
        contacts: tuple[bool, bool] | None = None,
        margins: bool = True,
        torso_tilt: tuple[float, float] | None = None,
    ) -> ControlOutput:
        """One control period.

        Args:
            targets: latest joint targets Theta_T by name [rad] (omitted joints keep their last
                target; None keeps all).
            mode: requested support mode (Mode, "double"/"left"/"right"/"walking" or the mapper's enum).
            walk: a locomotion command; walked from double support, queued while busy (queue_walk).
            measured: robot state; initialises the QP model on the first call and gives the measured CoM margin.
            contacts: FSR (left, right) of the demonstrator; when given it decides the mode (seed 1 Table 2).
            margins: compute the diagnostics' CoM margins now (model and measured: about a third of a
                period's work); False leaves them NaN, for a caller that sends the command first
                and asks ``margins()`` afterwards (balance-control does, off the latency path).
            torso_tilt: the person's torso (roll, pitch) relative to gravity [rad] (JointTargets.torso_tilt);
                None keeps the last one (none before the first: no torso task).

        Returns:
            ControlOutput with Theta_S for ACTUATED_JOINTS. A QP failure holds the last stable pose
            (held=True, the SolverError kept in last_error).

        Raises:
            ModelError: unknown joint names, non-finite targets or an unknown mode.
        """
        if not self.initialized:
            if measured is not None:
                self.reset(measured.q, measured.base_pos, measured.base_quat)
            else:
                self.reset()
        self._update_targets(targets)
        if torso_tilt is not None:
            roll, pitch = (float(x) for x in torso_tilt)
            if not (math.isfinite(roll) and math.isfinite(pitch)):
                raise ModelError(f"non-finite torso tilt {torso_tilt}")
            self.torso_tilt = (roll, pitch)
        requested = parse_mode(mode)
        self._stop_walk(requested)
        if contacts is not None:
            requested = mode_from_contacts(bool(contacts[0]), bool(contacts[1]), self.machine.mode)
        if requested == Mode.WALKING:
            requested = Mode.DOUBLE
        if walk is not None:
            self.queue_walk(walk)
        if self.gait is None and self._walks:
            planned = self._plan_walk(self._walks[0]) if self.machine.phase == Phase.DOUBLE else None
            if planned is not None and self._double_s >= self.settings.walk_settle_s - 1e-9:
                self._correcting = self._walks[0] is self._end_correction
                self._start_walk(planned, measured)
                self._walks.popleft()
            else:
                requested = Mode.DOUBLE
        qp, d = self.qp, self.qp.data
        self._polygons = {}  # hulls of the model's soles in this period's pre-solve state, by sides
        if self.gait is not None:
            plan = self.gait.tick(self._k)
            self._k += 1
        else:
            snap = Snapshot(qp.com(), {s: self.feet.pose(d, s) for s in SIDES}, self._polygon,
                            self._measured_heights(measured) if self.machine.phase == Phase.LOWER else None,
                            self._one_foot_centre)
            plan = self.machine.update(requested, snap)
        self._fix_feet(plan)
        self._leg_blend = min(1.0, self._leg_blend + self.settings.dt_s / self.settings.leg_blend_s) \
            if plan.imitate_legs else 0.0
        rates, tasks = self._objective(plan)
        eqs, ineqs = self._constraints(plan)
        problem = qp.build(rates, eqs, ineqs, tasks, joint_weights=self._weights(plan))
        self.last_problem = problem
        held, error, status, elapsed, correction = False, None, "", 0.0, 1.0
        v = np.zeros(qp.nv)
        started = time.perf_counter()
        try:
            sol = qp.solve(problem)
            v, status, elapsed = sol.v, sol.status, sol.solve_time_s
        except SolverError as exc:
            self.last_error, error = exc, str(exc)
            sol = self._solve_relaxed(problem) if self.settings.relax_failed_qp else None
            if sol is None:
                held, status, correction = True, "failed", math.nan
            else:
                v, elapsed, correction = sol.v, time.perf_counter() - started, float(sol.slack[0])
                status = f"relaxed: {correction:.2f} of the feet's correction ({sol.status})"
        if not held:
            qp.integrate(v)
        if self.gait is not None and self.gait.done(self._k):
            stopped = self.gait.stopped_at is not None
            self.gait = None
            self.machine.phase = Phase.DOUBLE
            self._correct_walk(measured, stopped)
            if not self._walks:
                self._chain_height = None  # the next walk starts a chain of its own
        self._double_s = self._double_s + self.settings.dt_s if plan.phase == Phase.DOUBLE else 0.0
        self._last_sides, self._last_measured = plan.polygon or plan.fixed, measured
        com = qp.com()
        margin, measured_margin = self.margins() if margins else (math.nan, math.nan)
        diag = Diagnostics(plan.phase.value, self.machine.mode.value if self.gait is None else Mode.WALKING.value,
                           margin, measured_margin, status, elapsed, held, error, com, correction)
        q = qp.joints[self._act]
        cmd = q + self._droop(plan.fixed) if self.settings.droop_compensation else q
        cmd = np.clip(cmd, self._ctrl_lo, self._ctrl_hi)
        return ControlOutput(ACTUATED_JOINTS, cmd, v[qp.dof][self._act], q, diag)

    def margins(self) -> tuple[float, float]:
        """(model, measured) CoM distance inside the support polygon of the last step's feet [m]
        (Diagnostics.com_margin_m / measured_com_margin_m; nan before a step or without a torso pose)."""
        sides = self._last_sides
        if sides is None:
            return math.nan, math.nan
        d = self.qp.data
        return (self.feet.polygon(d, sides).distance_inside(self.qp.com()),
                self._measured_margin(self._last_measured, sides))

    def _solve_relaxed(self, problem: Problem):
        """The relaxed problem of one that has no solution (qp.relax), or None when it fails too."""
        s = self.settings
        try:
            return self.qp.solve(relax(problem, soft=(s.polygon_slack_linear, s.polygon_slack_quadratic)), hard_first=False)
        except SolverError:
            return None

    def _polygon(self, sides: tuple[str, ...]):
        """Support polygon of ``sides`` in the QP model's pre-solve state, built once per period
        (the support machine and the CoM constraint ask for the same hull)."""
        key = tuple(sides)
        poly = self._polygons.get(key)
        if poly is None:
            poly = self._polygons[key] = self.feet.polygon(self.qp.data, key)
        return poly

    def _ankle_reaches(self) -> dict[str, tuple[float, float]] | None:
        """Per foot, how far (x, y) [m] from the ankle the static CoM may stand on that foot alone
        (BalanceSettings.ankle_torque_share of the ankle servos' torque limits over m g); None when
        off or the model's ankle actuators have no torque limit."""
        share = self.settings.ankle_torque_share
        if share is None:
            return None
        weight = float(self.model.body_mass.sum()) * float(np.linalg.norm(self.model.opt.gravity))
        reaches = {}
        for side in SIDES:
            taus = []
            for axis in ("AnklePitch", "AnkleRoll"):
                a = self.model.actuator(f"{side[0].upper()}{axis}")
                if not a.forcelimited[0]:
                    return None
                taus.append(float(min(-a.forcerange[0], a.forcerange[1])))
            reaches[side] = (share * taus[0] / weight, share * taus[1] / weight)
        return reaches

    def _one_foot_polygon(self, poly: Polygon, side: str) -> Polygon:
        """``poly`` cut to the stance ankle's reach (BalanceSettings.ankle_torque_share): four more
        half-planes along the foot's x and y about its ankle, in the QP model's pre-solve state."""
        if self._ankle_reach is None:
            return poly
        foot = self.feet.pose(self.qp.data, side)
        fx = flat(foot.rotation)[:2, 0]
        fx = fx / np.linalg.norm(fx)
        fy = np.array([-fx[1], fx[0]])
        rx, ry = self._ankle_reach[side]
        normals = np.array([fx, -fx, fy, -fy])
        offsets = normals @ foot.position[:2] + np.array([rx, rx, ry, ry])
        return Polygon(poly.vertices, np.vstack([poly.normals, normals]), np.concatenate([poly.offsets, offsets]))

    def _one_foot_centre(self, side: str) -> np.ndarray:
        """Where the transitions send the CoM over one sole: its centre, brought within
        ANKLE_GOAL_SHARE of the stance ankle's reach (the sole's centre is 25 mm ahead of the ankle,
        beyond share 0.3's 17 mm: a CoM sent there met the bound as the foot lifted, a jerk)."""
        centre = self._polygon((side,)).centroid()
        if self._ankle_reach is None:
            return centre
        foot = self.feet.pose(self.qp.data, side)
        rot = flat(foot.rotation)[:2, :2]
        reach = ANKLE_GOAL_SHARE * np.array(self._ankle_reach[side])
        return foot.position[:2] + rot @ np.clip(rot.T @ (centre - foot.position[:2]), -reach, reach)

    def _droop(self, support: tuple[str, ...]) -> np.ndarray:
        """Setpoint offsets tau / kp [rad] that make the servos hold Theta_S under the static gravity
        load. The feet's wrenches balance the base; on two feet each one's share of the load
        follows the CoM's place between the soles (lever rule), so the load moves onto the support
        leg as the CoM shifts over it, and a foot just set down takes its load as the CoM comes
        back (an even split made the landing leg push the body off the stance foot in physics)."""
        m, d, qp = self.model, self.qp.data, self.qp
        bias = np.zeros(m.nv)
        mujoco.mj_rne(m, d, 0, bias)  # qvel = 0 in the QP model: gravity only
        J = np.vstack([qp.site_jacobian(self._site[s]) for s in support])
        b = slice(qp.base_dof, qp.base_dof + 6)
        scale = np.ones(J.shape[0])
        if len(support) == 2:
            a, c = (self.feet.sole_center(d, s)[:2] for s in support)
            axis = c - a
            x = float(np.clip((qp.com()[:2] - a) @ axis / max(float(axis @ axis), 1e-9), 0.0, 1.0))
            share = np.array([1.0 - x, x])
            scale = np.repeat(np.maximum(share, 0.02), 6)
        # wrench = scale * u with u of least norm: a foot's wrench grows with its share
        u = np.linalg.lstsq((J[:, b].T * scale), bias[b], rcond=None)[0]
        wrench = scale * u
        tau = (bias - J.T @ wrench)[qp.dof]
        tau[self._lhyp] += tau[self._rhyp]  # one motor drives both (the equality transmits the rest)
        return tau[self._act] / self._kp

    def _stop_walk(self, requested: Mode) -> None:
        """BalanceSettings.walk_stop: end the walk under way early once the mode messages, having
        said walking, say otherwise (an edge, so a caller that walks while sending "double"
        throughout, as the walk tests do, walks to the end)."""
        if requested == Mode.WALKING:
            self._told_walking = True
            return
        rule = self.settings.walk_stop
        if not self._told_walking or rule == "off" or (rule == "single" and requested == Mode.DOUBLE):
            return
        self._told_walking = False
        if self.gait is not None:
            self.gait.stop(self._k, self.target_stance if self.settings.walk_stop_at_targets else None)
        self._walks.clear()
        self._chain_height = None

    def _plan_walk(self, command: WalkCommand) -> Gait | None:
        """The gait of ``command`` from the fixed feet and the CoM of this period, or None while it is
        being planned in stages (one per call: walk_plan_in_stages), or at once otherwise."""
        if self._planning is None or self._planning[0] is not command:
            d = self.qp.data
            feet = {s: self.refs.get(s, self.feet.pose(d, s)) for s in SIDES}
            steps = {s: Footstep(s, float(f.position[0]), float(f.position[1]), f.yaw) for s, f in feet.items()}
            offsets = {s: self.feet.sole_offset(s) for s in SIDES}
            stages = Gait.in_stages(steps["left"], steps["right"], command, self._walk_com(), self.ground_z, offsets,
                                    self.settings.dt_s, self.settings.gait)
            self._planning, self._planned = (command, stages), None
        if self._planned is None:
            for gait in self._planning[1]:
                if gait is not None:
                    self._planned = gait
                if gait is not None or self.settings.walk_plan_in_stages:
                    break
        return self._planned

    def _walk_com(self) -> np.ndarray:
        """The CoM a walk is planned from: the model's now, at the height of the chain's first walk when
        it follows another back to back (walks queued while one ran), and never higher than
        ``walk_com_height_max`` over the soles (GaitSettings.max_com_height_m). Each walk holds the
        CoM at the height it started at, and each ended ~1.5-2 mm higher than that: re-measured per
        walk, the height ratcheted up 5.5 mm over a five-walk chain (deepmimic:walk:cycles=4; held,
        the five starts stay within 2 mm)."""
        com = self.qp.com()
        if self._chain_height is not None:
            com[2] = self._chain_height
        com[2] = min(com[2], self.ground_z + self.walk_com_height_max)
        return com

    def _stand_com_height(self) -> float:
        """The stand pose's CoM height over its lowest sole corner [m], on the model."""
        d = self._fk
        d.qpos[:] = 0.0
        d.qpos[3] = 1.0
        d.qpos[self.qp.qadr] = joint_vector(stand_pose())
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        sole = min(self.feet.corners(d, s)[:, 2].min() for s in SIDES)
        return float(d.subtree_com[self.qp.torso][2] - sole)

    def _start_walk(self, gait: Gait, measured: MeasuredState | None = None) -> None:
        self._planning = self._planned = None
        if gait.steps:
            self._walk_from = (self._stance(self.qp.data), self._measured_stance(measured))
            gait.rebase(self._walk_com())  # planned from the CoM of the period its planning began in
            self.gait, self._k = gait, 0
            self.machine.phase = Phase.WALK
            if self._chain_height is None:
                self._chain_height = gait.com_height

    def _stance(self, d) -> WalkCommand:
        """The planar pose of the feet in ``d``: their sole sites' midpoint (x, y) and mean heading."""
        left, right = self.feet.pose(d, "left"), self.feet.pose(d, "right")
        mid = 0.5 * (left.position + right.position)
        yaw = math.atan2(math.sin(left.yaw) + math.sin(right.yaw), math.cos(left.yaw) + math.cos(right.yaw))
        return WalkCommand(float(mid[0]), float(mid[1]), yaw)

    def _measured_stance(self, measured: MeasuredState | None) -> WalkCommand | None:
        """_stance of the measured robot, None without a torso pose."""
        d = self._measured_kinematics(measured)
        return None if d is None else self._stance(d)

    def _correct_walk(self, measured: MeasuredState | None, stopped: bool) -> None:
        """A walk just ended: what the robot fell short of it (the feet's planar displacement in the QP
        model, which walks the plan exactly, against the measured robot's) is added to the walk
        waiting (walk_chain_correction), so a chain ends where its commands add up to instead of
        gathering every walk's shortfall; with none waiting it is walked on its own when beyond
        walk_correction_min (walk_end_correction), unless the walk was stopped early (the person
        stands on one leg) or was itself such a correction."""
        s = self.settings
        chain = bool(self._walks)
        if not (s.walk_chain_correction if chain else (s.walk_end_correction and not stopped and not self._correcting)):
            return
        now = self._measured_stance(measured)
        if self._walk_from is None or self._walk_from[1] is None or now is None:
            return
        model_from, measured_from = self._walk_from
        planned = relative(model_from, self._stance(self.qp.data))
        short = compose(inverse(relative(measured_from, now)), planned)
        self.last_shortfall = short
        if not within_limits(short, s.walk_correction_max):
            return  # not a shortfall: a slip, a push, a fall; left to the person's next commands
        if not chain:
            if within_limits(short, s.walk_correction_min):
                return  # close enough: a walk of a few millimetres is all start and end shift
            self._walks.append(short)
            self._end_correction = short
        elif within_limits(joined := compose(short, self._walks[0]), s.gait.footsteps.max_command):
            self._walks[0] = joined
        else:  # a walk of its own before the next (one past walk_queue_max at most: one per walk's end)
            self._walks.appendleft(short)
        self.walks_corrected += 1

    def _fix_feet(self, plan: TickPlan) -> None:
        """Keep references for fixed feet; a foot that just became fixed is pinned flat on the ground."""
        d = self.qp.data
        for s in SIDES:
            if s not in plan.fixed:
                self.refs.pop(s, None)
            elif s not in self.refs:
                pose = self.feet.pose(d, s)
                pos = pose.position.copy()
                pos[2] = min(self.ground_z, pos[2])  # a foot pressed below the model's ground (to reach the measured one) stays there
                self.refs[s] = FootPose(pos, flat(pose.rotation))

    def _weights(self, plan: TickPlan) -> np.ndarray:
        w = np.ones(len(NAO_JOINTS))
        s = self.settings
        hold = s.place_leg_weight if plan.phase in (Phase.FLATTEN, Phase.LOWER) else s.hold_leg_weight
        w[self._legs] = hold + (1.0 - hold) * self._leg_blend
        return w

    def _objective(self, plan: TickPlan) -> tuple[np.ndarray, list[Task]]:
        s, qp, dt = self.settings, self.qp, self.settings.dt_s
        rates = qp.target_rates(self.targets, s.target_gain)
        rates[self._legs] *= self._leg_blend
        if plan.phase == Phase.WALK:
            if s.walk_arm_speed is not None:
                rates[self._arms] = np.clip(rates[self._arms], -s.walk_arm_speed, s.walk_arm_speed)
            rates[self._knees] = qp.target_rates(self._stand, s.target_gain)[self._knees]
        side = self.machine.side if plan.phase not in (Phase.DOUBLE, Phase.WALK) else None
        if side is not None:  # on (or shifting onto) one leg: its knee bent at least as in the stand pose
            k = self._knees[0 if side == "left" else 1]
            if self.targets[k] < self._stand[k]:
                rates[k] = qp.target_rates(self._stand, s.target_gain)[k]
        tasks: list[Task] = []
        jcom = qp.com_jacobian()
        com = qp.com()
        if plan.com_target is not None:
            ff = np.zeros(2) if plan.com_velocity is None else plan.com_velocity
            cap = s.com_speed if plan.com_velocity is None else 1.0
            fb = _clip_norm((plan.com_target - com[:2]) / s.com_time_s, cap)
            tasks.append(Task(jcom[:2], ff + fb, s.com_weight if plan.com_weight is None else plan.com_weight))
        if plan.com_height is not None:
            tasks.append(Task(jcom[2:3], np.array([s.task_gain * (plan.com_height - com[2]) / dt]), s.com_height_weight))
        if plan.swing is not None and not plan.swing_hard:
            tasks.append(Task(qp.site_jacobian(self._site[plan.swing.side]), self._swing_velocity(plan), s.swing_weight))
        if plan.phase != Phase.WALK and self.torso_tilt is not None and s.torso_tilt_weight > 0:
            tasks.append(self._tilt_task())
        if plan.phase == Phase.WALK:
            yaws = [self.feet.pose(qp.data, f).yaw for f in SIDES]
            yaw = yaws[0] + 0.5 * math.atan2(math.sin(yaws[1] - yaws[0]), math.cos(yaws[1] - yaws[0]))
            rot = qp.data.xmat[qp.torso].reshape(3, 3)
            err = rotation_error(rot, _rotz(yaw) @ self._tilt_rotation(s.torso_tilt_walk_max_rad))
            rate = s.task_gain * err / dt
            if s.torso_tilt_walk_max_rad > 0 and self.torso_tilt is not None:  # a noisy tilt must not jerk the walking torso
                rate = _clip_norm(rate, s.torso_tilt_rate)
            tasks.append(Task(qp.body_rotation_jacobian(qp.torso), rate, s.torso_weight))
        return rates, tasks

    def _tilt_task(self) -> Task:
        """Torso roll and pitch toward the person's (clipped), about the world's horizontal axes only:
        the target keeps the torso's own heading (ZYX yaw) and the task leaves the vertical rate free."""
        s, qp = self.settings, self.qp
        rot = qp.data.xmat[qp.torso].reshape(3, 3)
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        err = rotation_error(rot, _rotz(yaw) @ self._tilt_rotation(s.torso_tilt_max_rad))
        rate = _clip_norm(s.task_gain * err[:2] / s.dt_s, s.torso_tilt_rate)
        return Task(qp.body_rotation_jacobian(qp.torso)[:2], rate, s.torso_tilt_weight)

    def _tilt_rotation(self, limit: float) -> np.ndarray:
        """Ry(pitch) Rx(roll) of the person's torso tilt, each angle clipped to +-limit (identity without one)."""
        if self.torso_tilt is None or limit <= 0:
            return np.eye(3)
        roll, pitch = (float(np.clip(a, -limit, limit)) for a in self.torso_tilt)
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        return np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])

    def _swing_velocity(self, plan: TickPlan) -> np.ndarray:
        """Desired free-foot twist: feed-forward plus capped feedback toward the target pose."""
        s, sw = self.settings, plan.swing
        pose = self.feet.pose(self.qp.data, sw.side)
        lin = sw.velocity + _clip_norm(s.task_gain * (sw.position - pose.position) / s.dt_s, sw.max_speed)
        ang = _clip_norm(s.task_gain * rotation_error(pose.rotation, sw.rotation) / s.dt_s, 2.0)
        return np.concatenate([lin, ang])

    def _constraints(self, plan: TickPlan) -> tuple[list[Equality], list[Inequality]]:
        s, qp, dt = self.settings, self.qp, self.settings.dt_s
        eqs: list[Equality] = []
        for side in plan.fixed:
            ref, pose = self.refs[side], self.feet.pose(qp.data, side)
            lin = _clip_norm(s.foot_gain * (ref.position - pose.position) / dt, s.foot_speed_max)
            ang = _clip_norm(s.foot_gain * rotation_error(pose.rotation, ref.rotation) / dt, s.foot_rate_max)
            eqs.append(Equality(qp.site_jacobian(self._site[side]), np.concatenate([lin, ang])))
        if plan.swing is not None and plan.swing_hard:
            eqs.append(Equality(qp.site_jacobian(self._site[plan.swing.side]), self._swing_velocity(plan)))
        ineqs: list[Inequality] = []
        cap = s.com_speed
        jxy = qp.com_jacobian()[:2]
        # a planned CoM path (ZMP gait, transition shift) carries its own speed profile
        vmax = s.max_walk_com_speed if (plan.phase == Phase.WALK or plan.com_velocity is not None) else s.max_com_speed
        ineqs.append(Inequality(np.vstack([jxy, -jxy]), np.full(4, vmax)))
        # fixed row counts (polygon padded to POLYGON_ROWS, a clearance row always) keep the QP's
        # shape constant within a support mode, so the OSQP back end reuses its set-up solver.
        G, h = np.zeros((POLYGON_ROWS, qp.nv)), np.full(POLYGON_ROWS, 1e3)
        if plan.polygon is not None:
            poly = self._polygon(plan.polygon).shrunk(plan.margin_m)
            if len(plan.polygon) == 1:
                poly = self._one_foot_polygon(poly, plan.polygon[0])
            com = qp.com()
            rows = np.arange(POLYGON_ROWS) % len(poly.offsets)
            dist = poly.offsets[rows] - poly.normals[rows] @ com[:2]
            G[:] = poly.normals[rows] @ jxy
            h[:] = np.maximum(dist / s.polygon_time_s, -cap)
        ineqs.append(Inequality(G, h, (s.polygon_slack_linear, s.polygon_slack_quadratic)))
        Gc, hc = np.zeros((1, qp.nv)), np.full(1, 1e3)
        if plan.clearance is not None:
            lowest = min(self.feet.corners(qp.data, plan.clearance)[:, 2])
            gap = lowest - (self.ground_z + s.transitions.clearance_m)
            Gc[0] = -qp.site_jacobian(self._site[plan.clearance])[2]
            hc[0] = max(gap / s.polygon_time_s, -cap)
        ineqs.append(Inequality(Gc, hc))
        return eqs, ineqs

    def target_stance(self, side: str, clamp: bool = True) -> Stance:
        """Where the mapped leg targets put foot ``side`` relative to the other one (the person's stance
        on the NAO's legs): forward kinematics of the target joints with the torso at the person's
        tilt (upright without one), the sole site in the other sole's level frame; clamped (default)
        to a step the NAO can land (footsteps.clamp_stance with the gait's limits)."""
        d = self._fk
        d.qpos[:] = 0.0
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self._tilt_rotation(self.settings.torso_tilt_max_rad).flatten())
        d.qpos[3:7] = quat
        d.qpos[self.qp.qadr] = self.targets
        mujoco.mj_kinematics(self.model, d)
        foot, ref = self.feet.pose(d, side), self.feet.pose(d, "right" if side == "left" else "left")
        base = flat(ref.rotation)
        rel = base.T @ (foot.position - ref.position)
        turn = base.T @ flat(foot.rotation)
        stance = Stance(float(rel[0]), float(rel[1]), float(math.atan2(turn[1, 0], turn[0, 0])))
        if not clamp:
            return stance
        offsets = {s: self.feet.sole_offset(s) for s in SIDES}
        return clamp_stance(stance, side, self.model.geom_size[self.feet.sole[side], :2], offsets,
                            self.settings.gait.footsteps)

    def _measured_heights(self, measured: MeasuredState | None) -> dict[str, float] | None:
        """Each foot's lowest sole corner above ground_z [m] in the measured robot (None without a torso pose)."""
        d = self._measured_kinematics(measured)
        return None if d is None else {s: float(self.feet.corners(d, s)[:, 2].min()) - self.ground_z for s in SIDES}

    def _measured_kinematics(self, measured: MeasuredState | None):
        """The forward-kinematics MjData posed as the measured robot (its joints and torso pose), None without a torso pose."""
        if measured is None or measured.base_pos is None or measured.base_quat is None:
            return None
        d = self._fk
        d.qpos[:3] = measured.base_pos
        d.qpos[3:7] = np.asarray(measured.base_quat, dtype=float) / np.linalg.norm(measured.base_quat)
        d.qpos[self.qp.qadr] = joint_vector(measured.q)
        mujoco.mj_kinematics(self.model, d)
        return d

    def _measured_margin(self, measured: MeasuredState | None, sides: tuple[str, ...]) -> float:
        d = self._measured_kinematics(measured)
        if d is None:
            return float("nan")
        mujoco.mj_comPos(self.model, d)
        return self.feet.polygon(d, sides).distance_inside(d.subtree_com[self.qp.torso])
