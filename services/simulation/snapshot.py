"""The robot state snapshot and how it is read off MuJoCo: joints, base, CoM, FSRs, support polygon, links."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from services.simulation.robot import RobotSpec
from services.simulation.support import convex_hull_ccw
from shared.errors import ModelError


@dataclass(frozen=True)
class LinkFrame:
    """A body frame in the world: position [m] and orientation quaternion (w, x, y, z)."""

    position: np.ndarray
    quaternion: np.ndarray


@dataclass(frozen=True, eq=False)
class RobotSnapshot:
    """The simulated robot at one instant.

    Attributes:
        robot: "nao" or "jaco2".
        sim_time_s: simulation clock [s].
        names: vendor joint names (RobotSpec.joints), the order of the joint vectors.
        positions, velocities: joint positions [rad] and velocities [rad/s] (NAO hands: 0..1).
        setpoints: the servo setpoints after the safety gate [rad], per name (a NAO RHipYawPitch
            reports its leader's setpoint).
        holding: True while the watchdog holds the pose (no command for > watchdog_s).
        base_position, base_quaternion: floating base (root body) in the world [m], (w, x, y, z);
            None for a fixed-base robot.
        com_world: whole-body centre of mass in the world [m].
        fsr_left_n, fsr_right_n: normal force [N] on each foot's FSRs (FL, FR, RL, RR); empty
            for a robot without feet.
        contact_left, contact_right: FSR-like foot contact — total FSR force above the spec's
            ``contact_threshold_n``.
        support_polygon_world: (M, 2) convex hull [m], counter-clockwise in world xy, of the floor
            contact points of the soles of the feet in contact; M < 3 when degenerate, 0 when none.
        links: world frame of each RobotSpec.link_bodies body, by body name.
        fallen: the spec's FallCriterion applied to the root body (False for a fixed base).
    """

    robot: str
    sim_time_s: float
    names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    setpoints: np.ndarray
    holding: bool
    base_position: np.ndarray | None
    base_quaternion: np.ndarray | None
    com_world: np.ndarray
    fsr_left_n: np.ndarray
    fsr_right_n: np.ndarray
    contact_left: bool
    contact_right: bool
    support_polygon_world: np.ndarray
    links: dict[str, LinkFrame]
    fallen: bool


def _sensor_adr(model: mujoco.MjModel, names: tuple[str, ...]) -> np.ndarray:
    adr = []
    for name in names:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name) < 0:
            raise ModelError(f"model has no sensor {name!r}; expected a touch sensor per FSR site")
        adr.append(model.sensor(name).adr[0])
    return np.array(adr, dtype=int)


class StateReader:
    """Reads RobotSnapshots of one robot off an MjData whose derived quantities are current."""

    def __init__(self, spec: RobotSpec, model: mujoco.MjModel) -> None:
        self.spec, self.model = spec, model
        self._qadr = np.array([model.joint(j).qposadr[0] for j in spec.joints], dtype=int)
        self._vadr = np.array([model.joint(j).dofadr[0] for j in spec.joints], dtype=int)
        self._root = model.body(spec.root_body).id
        self._links = {b: model.body(b).id for b in spec.link_bodies}
        self._fsr_l = _sensor_adr(model, spec.fsr_left)
        self._fsr_r = _sensor_adr(model, spec.fsr_right)
        # Per geom: which foot's sole it is (0 left, 1 right, -1 none), and whether it belongs to
        # the environment (a body welded to the world tree root): what a sole stands on.
        self._sole_of = np.full(model.ngeom, -1, dtype=int)
        for side, g in enumerate(spec.sole_geoms):
            self._sole_of[model.geom(g).id] = side
        self._env_geom = model.body_rootid[model.geom_bodyid] == 0
        self._link_ids = np.array(list(self._links.values()), dtype=int)
        # Index into spec.commanded for each joint; aliases (NAO RHipYawPitch) read their leader.
        order = {j: i for i, j in enumerate(spec.commanded)}
        self._setpoint_index = np.array([order[spec.aliases.get(j, j)] for j in spec.joints], dtype=int)

    def read(self, data: mujoco.MjData, setpoints: np.ndarray, holding: bool) -> RobotSnapshot:
        """The snapshot of ``data`` (after mj_forward) with the gate's setpoints (spec.commanded order)."""
        m, spec = self.model, self.spec
        fsr_l = data.sensordata[self._fsr_l].copy()
        fsr_r = data.sensordata[self._fsr_r].copy()
        contact_l = bool(fsr_l.sum() > spec.contact_threshold_n) if len(fsr_l) else False
        contact_r = bool(fsr_r.sum() > spec.contact_threshold_n) if len(fsr_r) else False
        base_pos = base_quat = None
        fallen = False
        if spec.floating:
            base_pos = data.xpos[self._root].copy()
            base_quat = data.xquat[self._root].copy()
            tilt = float(np.arccos(np.clip(data.xmat[self._root][8], -1.0, 1.0)))
            fallen = spec.fall.fallen(float(base_pos[2]), tilt) if spec.fall is not None else False
        link_pos, link_quat = data.xpos[self._link_ids], data.xquat[self._link_ids]
        links = {name: LinkFrame(link_pos[k], link_quat[k]) for k, name in enumerate(self._links)}
        return RobotSnapshot(
            robot=spec.name,
            sim_time_s=float(data.time),
            names=spec.joints,
            positions=data.qpos[self._qadr].copy(),
            velocities=data.qvel[self._vadr].copy(),
            setpoints=np.asarray(setpoints, dtype=float)[self._setpoint_index],
            holding=bool(holding),
            base_position=base_pos,
            base_quaternion=base_quat,
            com_world=data.subtree_com[self._root].copy(),
            fsr_left_n=fsr_l,
            fsr_right_n=fsr_r,
            contact_left=contact_l,
            contact_right=contact_r,
            support_polygon_world=self._support_polygon(data, (contact_l, contact_r)),
            links=links,
            fallen=fallen,
        )

    def _support_polygon(self, data: mujoco.MjData, loaded: tuple[bool, bool]) -> np.ndarray:
        """Hull of the sole-vs-environment contact points of the loaded feet (MuJoCo puts one per
        touching sole-box corner on a plane, so a flat foot gives its four sole corners)."""
        if data.ncon == 0 or not any(loaded):
            return np.zeros((0, 2))
        contact = data.contact
        geom = contact.geom
        side = self._sole_of[geom]
        env = self._env_geom[geom]
        ok = np.array([loaded[0], loaded[1], False])  # index -1 (not a sole) -> False
        on_loaded_sole = ok[side]
        touching = (contact.dist <= 0) & ((on_loaded_sole[:, 0] & env[:, 1]) | (on_loaded_sole[:, 1] & env[:, 0]))
        return convex_hull_ccw(contact.pos[touching, :2]) if touching.any() else np.zeros((0, 2))
