"""The Simulator: one robot in MuJoCo at ≥ 500 Hz behind the command gate, stepped by duration."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from services.simulation.robot import RobotSpec, robot_spec
from services.simulation.safety import CommandGate, Verdict
from services.simulation.snapshot import RobotSnapshot, StateReader
from shared.errors import ModelError

MIN_PHYSICS_HZ = 500.0
"""Slowest physics rate the simulator accepts [Hz]."""


@dataclass(frozen=True)
class SimSettings:
    """Simulator settings.

    Attributes:
        physics_hz: physics rate [Hz], ≥ 500; sets the model's timestep to 1 / physics_hz.
        watchdog_s: command silence [s] after which the pose is held (see safety.py).
        accel_time_s: time [s] a setpoint ramp takes to reach vmax (see safety.py).
    """

    physics_hz: float = 500.0
    watchdog_s: float = 0.1
    accel_time_s: float = 0.1

    def __post_init__(self) -> None:
        if not (np.isfinite(self.physics_hz) and self.physics_hz >= MIN_PHYSICS_HZ):
            raise ValueError(f"physics_hz must be >= {MIN_PHYSICS_HZ} [Hz], got {self.physics_hz}")
        for name in ("watchdog_s", "accel_time_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0 [s], got {value}")


class Simulator:
    """One simulated robot: commands go through a CommandGate, physics steps at ``physics_hz``.

    The gate runs on simulation time, once per physics step, so a run is a pure function of its
    reset, its commands and the durations stepped (lockstep determinism). Not thread-safe: one
    thread (the adapter's loop) owns it.

    Args:
        robot: a robot name ("nao", "jaco2") or a RobotSpec.
        settings: physics rate and watchdog.
    """

    def __init__(self, robot: str | RobotSpec, settings: SimSettings | None = None) -> None:
        self.spec = robot_spec(robot) if isinstance(robot, str) else robot
        self.settings = settings if settings is not None else SimSettings()
        self.model = self.spec.load_model()
        self.model.opt.timestep = 1.0 / self.settings.physics_hz
        self.data = mujoco.MjData(self.model)
        self.gate = CommandGate(
            self.spec.commanded, self.spec.lower, self.spec.upper, self.spec.vmax,
            aliases=self.spec.aliases, watchdog_s=self.settings.watchdog_s,
            accel_time_s=self.settings.accel_time_s,
        )
        self._reader = StateReader(self.spec, self.model)
        self._actuators = np.array([self.model.actuator(j).id for j in self.spec.commanded], dtype=int)
        self._commanded_qadr = np.array([self.model.joint(j).qposadr[0] for j in self.spec.commanded], dtype=int)
        self._residual_s = 0.0
        self.reset()

    @property
    def timestep_s(self) -> float:
        """Physics timestep [s]."""
        return float(self.model.opt.timestep)

    @property
    def time_s(self) -> float:
        """Simulation time [s] since the last reset."""
        return float(self.data.time)

    def keyframes(self) -> tuple[str, ...]:
        """Names of the scene's keyframes."""
        return tuple(self.model.key(i).name for i in range(self.model.nkey))

    def reset(self, keyframe: str | None = None) -> RobotSnapshot:
        """Restart from a keyframe (default: the spec's, else its home pose) and hold that pose.

        Raises:
            ModelError: unknown keyframe name (lists the scene's keyframes).
        """
        name = self.spec.keyframe if keyframe is None else keyframe
        if name is not None:
            key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, name)
            if key < 0:
                raise ModelError(f"unknown keyframe {name!r}; this scene has: {', '.join(self.keyframes()) or 'none'}")
            mujoco.mj_resetDataKeyframe(self.model, self.data, key)
            hold = self.data.ctrl[self._actuators].copy()
        else:
            mujoco.mj_resetData(self.model, self.data)
            hold = np.clip(self.spec.home, self.spec.lower, self.spec.upper)
            self.data.qpos[self._commanded_qadr] = hold
            self.data.ctrl[self._actuators] = hold
        self.gate.reset(hold, now_s=self.time_s)
        self._residual_s = 0.0
        mujoco.mj_forward(self.model, self.data)
        return self.snapshot()

    def command(
        self,
        names: Sequence[str],
        positions: Sequence[float],
        velocities: Sequence[float] | None = None,
    ) -> Verdict:
        """Send joint setpoints through the safety gate at the current simulation time."""
        return self.gate.submit(names, positions, velocities, now_s=self.time_s)

    def apply_force(self, body: str, force_world_n: Sequence[float], torque_world_nm: Sequence[float] = (0, 0, 0)) -> None:
        """Apply a constant external wrench at ``body``'s CoM until replaced (zeros remove it)."""
        wrench = np.concatenate([np.asarray(force_world_n, float), np.asarray(torque_world_nm, float)])
        if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
            raise ModelError("force_world_n and torque_world_nm must be 3 finite numbers each [N], [N·m]")
        if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body) < 0:
            raise ModelError(f"unknown body {body!r}; link bodies are: {', '.join(self.spec.link_bodies)}")
        self.data.xfrc_applied[self.model.body(body).id] = wrench

    def step(self, duration_s: float) -> int:
        """Advance the physics by ``duration_s`` [s] in whole timesteps; returns the steps taken.

        A duration that is not a whole number of timesteps carries its remainder to the next call,
        so many short steps add up to the same time as one long one.
        """
        if not (np.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"duration_s must be finite and >= 0 [s], got {duration_s}")
        dt = self.timestep_s
        total = self._residual_s + duration_s
        n = int(np.floor(total / dt + 1e-9))
        self._residual_s = max(0.0, total - n * dt)
        m, d, gate, act = self.model, self.data, self.gate, self._actuators
        for _ in range(n):
            d.ctrl[act] = gate.advance(d.time, dt)
            mujoco.mj_step(m, d)
        if n:
            # Bring positions, contacts and sensors up to date with the integrated state.
            mujoco.mj_forward(m, d)
        return n

    def snapshot(self) -> RobotSnapshot:
        """The current state (derived quantities are current after reset() and step())."""
        return self._reader.read(self.data, self.gate.setpoint, self.gate.holding)
