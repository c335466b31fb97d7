"""Per-robot simulation specs: model, vendor joint order, limits, link bodies, feet and fall criterion."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from shared.errors import ModelError
from shared.robots import jaco2, nao

ROBOTS: tuple[str, ...] = ("nao", "jaco2")
"""The robots the simulator knows."""


@dataclass(frozen=True)
class FallCriterion:
    """When a floating-base robot counts as fallen.

    Fallen while the root body's origin is below ``min_height_m`` above the floor, or its z axis
    is tilted from the world vertical by more than ``max_tilt_rad``. NAO defaults: its torso origin
    stands at 0.32 m (crouched about 0.25 m, lying on the floor below 0.1 m), so 0.18 m is well
    below any standing or crouching pose; no balanced NAO pose tilts the torso past 50°.
    The flag is the current state, not latched: a robot that gets up again is no longer fallen.
    """

    min_height_m: float = 0.18
    max_tilt_rad: float = float(np.deg2rad(50.0))

    def fallen(self, height_m: float, tilt_rad: float) -> bool:
        """True when the height is below the threshold or the tilt above it."""
        return bool(height_m < self.min_height_m or tilt_rad > self.max_tilt_rad)


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """Everything the simulator needs to know about one robot.

    Attributes:
        name: "nao" or "jaco2".
        joints: vendor joint names, the order of every joint vector in the state.
        commanded: joints a command may name that drive an actuator (actuator name = joint name).
        aliases: joints a command may name that follow another one (NAO RHipYawPitch ->
            LHipYawPitch, one motor); the leader's value wins when both are named.
        lower, upper: position limits [rad] of ``commanded``; a continuous joint gets its
            actuator's control range.
        vmax: speed limits [rad/s] of ``commanded``.
        load_model: compiles the scene (robot + floor/table).
        keyframe: the scene keyframe a reset starts from, or None for ``home``.
        home: positions [rad] of ``commanded`` used when there is no keyframe.
        root_body: the robot's root body (CoM subtree, base pose, fall check).
        floating: True when the root body carries a free joint.
        link_bodies: bodies whose world frames the state reports (evaluation links).
        fsr_left, fsr_right: touch sensor names under each foot (front-left, front-right,
            rear-left, rear-right), empty for a robot without feet.
        sole_geoms: (left, right) foot sole geoms whose floor contacts span the support polygon.
        contact_threshold_n: total FSR force [N] above which a foot counts as loaded.
        fall: fall criterion, None for a fixed-base robot.
        camera: the scene camera videos use unless told otherwise (None: MuJoCo's free camera).
    """

    name: str
    joints: tuple[str, ...]
    commanded: tuple[str, ...]
    aliases: dict[str, str]
    lower: np.ndarray
    upper: np.ndarray
    vmax: np.ndarray
    load_model: Callable[[], mujoco.MjModel]
    keyframe: str | None
    home: np.ndarray
    root_body: str
    floating: bool
    link_bodies: tuple[str, ...]
    fsr_left: tuple[str, ...] = ()
    fsr_right: tuple[str, ...] = ()
    sole_geoms: tuple[str, ...] = ()
    contact_threshold_n: float = 2.0
    fall: FallCriterion | None = None
    camera: str | None = None


NAO_LINK_BODIES: tuple[str, ...] = (
    "torso", "Head", "LBicep", "LForeArm", "RBicep", "RForeArm",
    "LThigh", "LTibia", "RThigh", "RTibia", "LFoot", "RFoot",
)
"""NAO bodies reported as link frames: torso, head, upper arms (after ShoulderRoll), lower arms
(after ElbowRoll), thighs (after HipPitch), tibias (after KneePitch) and feet (after AnkleRoll)."""

JACO2_LINK_BODIES: tuple[str, ...] = ("base", "shoulder", "arm", "forearm", "wrist_1", "wrist_2", "hand")
"""Jaco2 bodies reported as link frames: the base and the link after each joint."""


def _nao_spec() -> RobotSpec:
    model = nao.load_model(scene=False)
    limits = nao.joint_limits(model)
    vmax = nao.velocity_limits(model)
    commanded = nao.ACTUATED_JOINTS
    # A NAO contact threshold of 2 N is 4 % of its 52 N weight: a foot resting on the floor
    # without carrying weight is not "in contact", as with the robot's FSR-based foot contact.
    return RobotSpec(
        name="nao",
        joints=nao.NAO_JOINTS,
        commanded=commanded,
        aliases={"RHipYawPitch": "LHipYawPitch"},
        lower=np.array([limits[j][0] for j in commanded]),
        upper=np.array([limits[j][1] for j in commanded]),
        vmax=np.array([vmax[j] for j in commanded]),
        load_model=lambda: nao.load_model(scene=True),
        keyframe="stand",
        home=np.array([nao.stand_pose()[j] for j in commanded]),
        root_body="torso",
        floating=True,
        link_bodies=NAO_LINK_BODIES,
        fsr_left=tuple(s for s in nao.FSR_SITES if s.startswith("L")),
        fsr_right=tuple(s for s in nao.FSR_SITES if s.startswith("R")),
        sole_geoms=("l_sole", "r_sole"),
        contact_threshold_n=2.0,
        fall=FallCriterion(),
        camera="track",
    )


def _jaco2_scene_gravity_compensated() -> mujoco.MjModel:
    """The Jaco2 scene with MuJoCo gravity compensation (``gravcomp = 1``) on every arm body.

    Kinova's joint controller compensates the arm's weight (it holds any pose with no sag and
    tracks position commands without steady-state error); the model's plain position servos
    would sag by up to 0.05 rad under gravity. ``gravcomp`` is a compile-time size in MuJoCo,
    so it is set on the MjSpec before compiling rather than on the compiled model.
    """
    path = jaco2.MODEL_DIR / "scene.xml"
    if not path.is_file():
        raise ModelError(f"Jaco2 scene {path} is missing; expected models/jaco2/scene.xml")
    spec = mujoco.MjSpec.from_file(str(path))
    stack = [spec.body("base")]
    while stack:
        body = stack.pop()
        body.gravcomp = 1.0
        stack.extend(body.bodies)
    return spec.compile()


def _jaco2_spec() -> RobotSpec:
    model = jaco2.load_model(scene=False)
    limits = jaco2.joint_limits(model)
    lower, upper = np.array(limits.lower, dtype=float), np.array(limits.upper, dtype=float)
    for i, name in enumerate(jaco2.JACO2_JOINTS):
        if not (np.isfinite(lower[i]) and np.isfinite(upper[i])):
            actuator = model.actuator(name)
            if not model.actuator_ctrllimited[actuator.id]:
                raise ModelError(f"Jaco2 continuous joint {name!r} needs a control range on its actuator")
            lower[i], upper[i] = actuator.ctrlrange
    return RobotSpec(
        name="jaco2",
        joints=jaco2.JACO2_JOINTS,
        commanded=jaco2.JACO2_JOINTS,
        aliases={},
        lower=lower,
        upper=upper,
        vmax=np.asarray(jaco2.velocity_limits(model), dtype=float),
        load_model=_jaco2_scene_gravity_compensated,
        keyframe=None,
        home=np.asarray(jaco2.home_pose(model), dtype=float),
        root_body="base",
        floating=False,
        link_bodies=JACO2_LINK_BODIES,
        camera="front",
    )


_BUILDERS: dict[str, Callable[[], RobotSpec]] = {"nao": _nao_spec, "jaco2": _jaco2_spec}


def robot_spec(name: str) -> RobotSpec:
    """The spec of robot ``name``.

    Raises:
        ModelError: unknown robot name (lists the valid ones).
    """
    if name not in _BUILDERS:
        raise ModelError(f"unknown robot {name!r}; simulated robots are: {', '.join(ROBOTS)}")
    return _BUILDERS[name]()
