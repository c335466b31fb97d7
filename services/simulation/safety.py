"""The command gate between any sender and the robot's servos: validation, limits, rate limit, watchdog.

Every command, whoever sent it, passes here before it reaches an actuator:

* rejected whole, with a reason, when a name is unknown or repeated, the lengths differ, or a
  value is NaN/inf (nothing of a rejected command is applied);
* positions clamped to the joint limits, velocities to ±vmax (the clamped joints are reported);
* the setpoint sent to the servo moves towards the target by at most vmax·dt per physics step,
  so a position jump becomes a ramp at the vendor's maximum speed; the ramp speeds up and slows
  down at vmax / accel_time_s (a joint reaches vmax in 100 ms) and stops on the target, so a
  servo driven into its joint limit at full speed does not overshoot it;
* a velocity, when given, is a first-order hold: the target moves on at that velocity until the
  next command (still clamped to the limits);
* watchdog: when no command has been accepted for more than ``watchdog_s`` (100 ms), the target
  freezes where the setpoint can stop: the last clamped, rate-limited setpoint plus its
  braking distance at the acceleration limit (zero when it was at rest) — not the measured
  pose, which would let a robot that sags under gravity sink step by step — and the velocity
  hold stops. The next accepted command clears it.

Time is the caller's clock (the simulator passes its simulation time), so lockstep runs are
deterministic.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Verdict:
    """What the gate did with one command.

    Attributes:
        accepted: False when the command was rejected whole.
        reason: why it was rejected ("" when accepted).
        clamped: joints whose position or velocity was clamped to its limits.
    """

    accepted: bool
    reason: str = ""
    clamped: tuple[str, ...] = ()


@dataclass
class GateCounters:
    """Running counts since construction: commands accepted, rejected, clamped; watchdog trips."""

    accepted: int = 0
    rejected: int = 0
    clamped: int = 0
    watchdog_trips: int = 0


class CommandGate:
    """Validates, clamps and rate-limits joint commands for one robot; holds the pose on silence.

    Args:
        names: commandable joints, the order of every vector here.
        lower, upper: position limits [rad] per joint.
        vmax: speed limits [rad/s] per joint, > 0.
        aliases: extra names a command may use for a joint (follower -> leader); the leader's
            value wins when both are in one command.
        watchdog_s: silence [s] after which the pose is held.
        accel_time_s: time [s] the setpoint takes to reach vmax from rest (acceleration limit
            vmax / accel_time_s).
    """

    def __init__(
        self,
        names: Sequence[str],
        lower: np.ndarray,
        upper: np.ndarray,
        vmax: np.ndarray,
        *,
        aliases: Mapping[str, str] | None = None,
        watchdog_s: float = 0.1,
        accel_time_s: float = 0.1,
    ) -> None:
        self.names = tuple(names)
        self.lower = np.asarray(lower, dtype=float).copy()
        self.upper = np.asarray(upper, dtype=float).copy()
        self.vmax = np.asarray(vmax, dtype=float).copy()
        n = len(self.names)
        if not (self.lower.shape == self.upper.shape == self.vmax.shape == (n,)):
            raise ValueError(f"expected {n} lower/upper/vmax values, one per joint")
        if not (np.all(self.lower <= self.upper) and np.all(self.vmax > 0) and np.all(np.isfinite(self.vmax))):
            raise ValueError("expected lower <= upper and finite vmax > 0 for every joint")
        if not watchdog_s > 0:
            raise ValueError(f"watchdog_s must be > 0 [s], got {watchdog_s}")
        if not accel_time_s > 0:
            raise ValueError(f"accel_time_s must be > 0 [s], got {accel_time_s}")
        self.watchdog_s = float(watchdog_s)
        self.amax = self.vmax / float(accel_time_s)
        self._two_amax = 2.0 * self.amax
        self._index = {name: i for i, name in enumerate(self.names)}
        self.aliases = dict(aliases or {})
        for follower, leader in self.aliases.items():
            if leader not in self._index:
                raise ValueError(f"alias {follower!r} -> {leader!r}: {leader!r} is not a commandable joint")
        self.counters = GateCounters()
        self.reset(np.clip(np.zeros(n), self.lower, self.upper), now_s=0.0)

    def reset(self, positions: np.ndarray, now_s: float) -> None:
        """Hold ``positions`` (clamped) as setpoint and target from ``now_s``; counters are kept."""
        pos = np.clip(np.asarray(positions, dtype=float), self.lower, self.upper)
        self.setpoint = pos.copy()
        self.rate = np.zeros_like(pos)
        self._target = pos.copy()
        self._velocity = np.zeros_like(pos)
        self._command_s = float(now_s)
        self._last_accepted_s = float(now_s)
        self._commanded = False
        self.holding = False

    @property
    def target(self) -> np.ndarray:
        """The clamped target positions [rad] the setpoint is moving to (copy)."""
        return self._target.copy()

    def submit(
        self,
        names: Sequence[str],
        positions: Sequence[float],
        velocities: Sequence[float] | None = None,
        *,
        now_s: float,
    ) -> Verdict:
        """Take one command at time ``now_s`` [s]; joints it omits keep their targets."""
        verdict = self._check(names, positions, velocities)
        if verdict is not None:
            self.counters.rejected += 1
            return verdict
        index, pos, vel = self._resolve(names, positions, velocities)
        clamped_pos = np.clip(pos, self.lower[index], self.upper[index])
        clamped_vel = np.clip(vel, -self.vmax[index], self.vmax[index])
        hit = (clamped_pos != pos) | (clamped_vel != vel)
        # Re-base the velocity hold of the joints not named at "now", so they keep their course.
        self._target = self._held(now_s)
        self._target[index] = clamped_pos
        self._velocity[index] = clamped_vel
        self._command_s = self._last_accepted_s = float(now_s)
        self._commanded, self.holding = True, False
        clamped = tuple(self.names[i] for i in index[hit])
        self.counters.accepted += 1
        self.counters.clamped += bool(clamped)
        return Verdict(accepted=True, clamped=clamped)

    def advance(self, now_s: float, dt_s: float) -> np.ndarray:
        """The setpoint [rad] for the physics step that starts at ``now_s`` and lasts ``dt_s``."""
        if not self.holding and now_s - self._last_accepted_s > self.watchdog_s:
            braking = self.rate * np.abs(self.rate) / (2.0 * self.amax)
            self._target = np.clip(self.setpoint + braking, self.lower, self.upper)
            self._velocity[:] = 0.0
            self.holding = True
            self.counters.watchdog_trips += self._commanded
        desired = self._held(now_s + dt_s)
        remaining = desired - self.setpoint
        if not remaining.any() and not self.rate.any():
            return self.setpoint  # at rest on the target: nothing to ramp (the common case, standing)
        # np.minimum/np.maximum rather than np.clip: same result, a fraction of the per-call cost
        # on these 6-25 element vectors, and this runs once per physics step.
        dv = self.amax * dt_s
        # Speed cap: vmax, and the speed from which amax still stops on the target.
        distance = np.abs(remaining)
        cap = np.minimum(self.vmax, np.sqrt(self._two_amax * distance))
        rate = np.minimum(np.maximum(remaining / dt_s, -cap), cap)
        rate = np.minimum(np.maximum(rate, self.rate - dv), self.rate + dv)
        new = self.setpoint + rate * dt_s
        # A step that would pass the target (the discrete stop) lands on it instead.
        land = (distance <= self.vmax * dt_s) & (distance <= np.abs(rate) * dt_s + 1e-15)
        new = np.minimum(np.maximum(np.where(land, desired, new), self.lower), self.upper)
        self.rate = (new - self.setpoint) / dt_s
        self.setpoint = new
        return self.setpoint

    def _held(self, t_s: float) -> np.ndarray:
        if not self._velocity.any():
            return self._target.copy()
        return np.minimum(np.maximum(self._target + self._velocity * (t_s - self._command_s), self.lower), self.upper)

    def _check(self, names, positions, velocities) -> Verdict | None:
        names = tuple(names)
        if not names:
            return Verdict(False, "command names no joints")
        if not all(isinstance(n, str) for n in names):
            return Verdict(False, "joint names must be strings")
        unknown = [n for n in names if n not in self._index and n not in self.aliases]
        if unknown:
            valid = ", ".join(self.names + tuple(self.aliases))
            return Verdict(False, f"unknown joint(s) {unknown}; commandable joints are: {valid}")
        if len(set(names)) != len(names):
            return Verdict(False, "joint names repeat")
        for label, values in (("positions", positions), ("velocities", velocities)):
            if values is None:
                continue
            try:
                arr = np.asarray(values, dtype=float).reshape(-1)
            except (TypeError, ValueError) as err:
                return Verdict(False, f"{label} are not numbers: {err}")
            if arr.shape != (len(names),):
                return Verdict(False, f"{len(names)} names but {arr.size} {label}")
            if not np.all(np.isfinite(arr)):
                bad = [names[i] for i in np.flatnonzero(~np.isfinite(arr))]
                return Verdict(False, f"non-finite {label} for {bad}; only finite numbers are accepted")
        return None

    def _resolve(self, names, positions, velocities) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        names = tuple(names)
        pos = np.asarray(positions, dtype=float).reshape(-1)
        vel = np.zeros_like(pos) if velocities is None else np.asarray(velocities, dtype=float).reshape(-1)
        keep = [i for i, n in enumerate(names) if not (n in self.aliases and self.aliases[n] in names)]
        index = np.array([self._index[self.aliases.get(names[i], names[i])] for i in keep], dtype=int)
        return index, pos[keep], vel[keep]
