"""Time-parameterise Jaco2 waypoints into a jerk-limited trajectory sampled at 100 Hz, with Ruckig per segment.

Why Ruckig, per segment, and not TOPP-RA: the velocity-controlled Kinova joints want a setpoint
stream whose velocity is the derivative of its position and whose acceleration changes smoothly, so
the trajectory must be jerk-limited; TOPP-RA (toppra) limits velocity and acceleration only (its
acceleration is piecewise constant on the path grid) and takes ~20–30 ms for 20 waypoints here,
against ~1 ms for this planner (scripts/bench_planning.py, same process, same waypoints). Ruckig's community version computes
intermediate waypoints only through its cloud API (checked: "could not reach cloud API server") — a
control host must not depend on that — so each waypoint-to-waypoint section is a separate
state-to-state Ruckig problem, time-synchronised across the six joints, with a duration rounded up
to whole 10 ms periods so every waypoint falls exactly on a sample.

The pass-through states (velocity, acceleration at each waypoint) are hand-written because Ruckig
needs them and no library supplies them: a clamped C² cubic spline through the waypoints (starting at
the measured velocity, ending at rest) on section times that are stretched until the spline's
velocity, acceleration and jerk stay within fractions of the limits; Ruckig then connects those
states exactly within the full limits. The trajectory's samples are evaluated in numpy from Ruckig's
constant-jerk phases (faster than one `at_time` call per sample).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import ruckig
from scipy.linalg.lapack import dgtsv

from services.trajectory_planning.limits import KinematicLimits, jaco2_limits
from services.trajectory_planning.validate import ValidationSettings, validate_state, validate_waypoints
from shared.errors import SolverError

_BIG_POSITION = 1e6  # Ruckig needs finite position limits; continuous joints get this [rad]
_PHASES = 9  # per section and joint: 2 brake phases + 7 constant-jerk phases


@dataclass(frozen=True)
class PlannerSettings:
    """Planner parameters.

    Attributes:
        dt_s: sample (and setpoint) period [s]; 0.01 for Kinova's 100 Hz velocity loop.
        velocity_fraction: the pass-through spline keeps |velocity| ≤ this × limit (room for Ruckig).
        acceleration_fraction: … |acceleration| ≤ this × limit.
        jerk_fraction: … |jerk| ≤ this × limit.
        stretch_iterations: at most this many stretches of the section times towards those bounds.
        stretch_tolerance: stop stretching once every section is within this factor of them (the
            stretch converges slowly near 1, and Ruckig enforces the full limits anyway).
        min_section_s: shortest section time the spline starts from [s].
        duplicate_rad: waypoints closer than this to the previous one are merged [rad].
    """

    dt_s: float = 0.01
    velocity_fraction: float = 0.8
    acceleration_fraction: float = 0.6
    jerk_fraction: float = 1.0
    stretch_iterations: int = 3
    stretch_tolerance: float = 1.05
    min_section_s: float = 0.05
    duplicate_rad: float = 1e-6

    def __post_init__(self) -> None:
        fractions = (self.velocity_fraction, self.acceleration_fraction, self.jerk_fraction)
        if not (self.dt_s > 0 and all(0 < f <= 1 for f in fractions) and self.min_section_s > 0):
            raise ValueError(f"PlannerSettings needs dt_s > 0, fractions in (0, 1], min_section_s > 0; got {self}")


class Trajectory(NamedTuple):
    """A sampled trajectory: sample k at times_s[k] = k·dt_s, holding at rest after the last one.

    positions, velocities [rad, rad/s] and accelerations [rad/s²] are (M, 6); waypoint_index[i] is
    the sample where waypoint i is passed exactly.
    """

    times_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    waypoint_index: np.ndarray
    dt_s: float

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])


def clamped_spline_velocities(times: np.ndarray, points: np.ndarray, v_start: np.ndarray, v_end: np.ndarray) -> np.ndarray:
    """Knot velocities of the C² cubic spline through `points` (K, 6) at `times` (K,), with clamped ends."""
    h = np.diff(times)
    delta = np.diff(points, axis=0) / h[:, None]
    v = np.empty_like(points)
    v[0], v[-1] = v_start, v_end
    if len(h) == 1:
        return v
    hl, hr = h[:-1], h[1:]  # left and right section of interior knots 1..K-2
    rhs = 3.0 * (hr[:, None] * delta[:-1] + hl[:, None] * delta[1:])
    rhs[0] -= hr[0] * v_start
    rhs[-1] -= hl[-1] * v_end
    # Row i: h_i·v[i-1] + 2(h_{i-1} + h_i)·v[i] + h_{i-1}·v[i+1] (de Boor); LAPACK's tridiagonal solver
    # directly, because scipy's solve_banded costs ~30× more for this size.
    if len(h) == 2:  # one interior knot: scipy's dgtsv wrapper refuses empty off-diagonals
        v[1] = rhs[0] / (2.0 * (hl[0] + hr[0]))
        return v
    *_, x, info = dgtsv(hr[1:], 2.0 * (hl + hr), hl[:-1], rhs, overwrite_b=1)
    if info != 0:
        raise SolverError(f"the pass-through spline system is singular (LAPACK dgtsv info={info})", problem=times)
    v[1:-1] = x
    return v


def pass_through_states(
    points: np.ndarray, v_start: np.ndarray, limits: KinematicLimits, settings: PlannerSettings
) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations (K, 6) to pass the K points with; the last is at rest.

    Section times start at distance / (fraction × speed limit) and are stretched (each by its own
    worst ratio: speed, √acceleration, ∛jerk — time scaling by λ divides them by λ, λ², λ³) while
    the clamped spline through the points exceeds the fractions of the limits on a section.
    """
    vmax = settings.velocity_fraction * limits.velocity
    amax = settings.acceleration_fraction * limits.acceleration
    jmax = settings.jerk_fraction * limits.jerk
    d = np.diff(points, axis=0)
    h = np.maximum((np.abs(d) / vmax).max(axis=1), settings.min_section_s)
    zero = np.zeros(6)
    for _ in range(settings.stretch_iterations):
        t = np.concatenate([[0.0], np.cumsum(h)])
        v = clamped_spline_velocities(t, points, v_start, zero)
        hc = h[:, None]
        delta = d / hc
        m0, m1 = v[:-1], v[1:]
        a0 = (6.0 * delta - 4.0 * m0 - 2.0 * m1) / hc
        a1 = (2.0 * m0 + 4.0 * m1 - 6.0 * delta) / hc
        jerk = 6.0 * (m0 + m1 - 2.0 * delta) / (hc * hc)
        v_mid = 1.5 * delta - 0.25 * (m0 + m1)
        speed = np.maximum(np.maximum(np.abs(m0), np.abs(m1)), np.abs(v_mid)) / vmax
        accel = np.sqrt(np.maximum(np.abs(a0), np.abs(a1)) / amax)
        ratio = np.maximum(np.maximum(speed, accel), np.cbrt(np.abs(jerk) / jmax)).max(axis=1)
        if ratio.max() <= settings.stretch_tolerance:
            break
        h = h * np.maximum(ratio, 1.0)
    a = np.vstack([a0, a1[-1:]])
    np.clip(v, -vmax, vmax, out=v)
    np.clip(a, -amax, amax, out=a)
    v[0] = v_start
    v[-1] = 0.0
    a[-1] = 0.0
    return v, a


class TrajectoryPlanner:
    """Plans Jaco2 trajectories; holds the limits and one Ruckig instance (not thread-safe)."""

    def __init__(
        self,
        limits: KinematicLimits | None = None,
        settings: PlannerSettings = PlannerSettings(),
        validation: ValidationSettings = ValidationSettings(),
    ) -> None:
        self.limits = limits if limits is not None else jaco2_limits()
        self.settings, self.validation = settings, validation
        self._otg = ruckig.Ruckig(6, settings.dt_s)
        inp = ruckig.InputParameter(6)
        inp.max_velocity = self.limits.velocity.tolist()
        inp.max_acceleration = self.limits.acceleration.tolist()
        inp.max_jerk = self.limits.jerk.tolist()
        wind = min(self.limits.winding_rad, _BIG_POSITION)
        inp.max_position = np.where(self.limits.continuous, wind, self.limits.position_upper).tolist()
        inp.min_position = np.where(self.limits.continuous, -wind, self.limits.position_lower).tolist()
        inp.synchronization = ruckig.Synchronization.Time
        inp.duration_discretization = ruckig.DurationDiscretization.Discrete
        self._inp = inp

    def plan(
        self,
        waypoints: object,
        current_position: object,
        current_velocity: object | None = None,
        current_acceleration: object | None = None,
    ) -> Trajectory:
        """Trajectory from the current joint state through every waypoint, ending at rest on the last.

        Args:
            waypoints: N×6 joint angles [rad] (joint_1..joint_6).
            current_position: measured joint angles [rad] (6,).
            current_velocity: measured joint velocities [rad/s] (6,); zeros when None.
            current_acceleration: [rad/s²] (6,); zeros when None (Kinova does not report it).

        Raises:
            WaypointError: the waypoints or the state were refused (see validate.py).
            SolverError: Ruckig failed on a section even from rest (carries its input).
        """
        q0, v0 = validate_state(current_position, current_velocity, self.limits)
        a0 = np.zeros(6) if current_acceleration is None else np.asarray(current_acceleration, dtype=float).reshape(6)
        w = validate_waypoints(waypoints, q0, self.limits, self.validation)
        points, knot_of = self._merge_duplicates(q0, v0, w)
        if len(points) == 1:
            return self._hold(q0, len(w))
        v, a = pass_through_states(points, v0, self.limits, self.settings)
        a[0] = a0
        sections, v, a = self._sections(points, v, a)
        return self._sample(sections, points, v, a, knot_of)

    def _merge_duplicates(self, q0: np.ndarray, v0: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Drop waypoints equal to the one before (a zero-length section has no direction to pass with).

        The first waypoint is kept when the arm is moving, since it must then stop and come back.
        Returns the knots (current state first) and, per waypoint, the knot it was merged into.
        """
        points = np.vstack([q0[None, :], w])
        keep = np.abs(np.diff(points, axis=0)).max(axis=1) > self.settings.duplicate_rad
        keep[0] |= bool(np.any(v0 != 0.0))
        knot_of = np.cumsum(keep)
        return points[np.concatenate([[True], keep])], knot_of


    def _hold(self, q0: np.ndarray, n: int) -> Trajectory:
        zeros = np.zeros((1, 6))
        return Trajectory(np.zeros(1), q0[None, :].copy(), zeros, zeros.copy(), np.zeros(n, dtype=np.int64), self.settings.dt_s)

    def _solve(self, p: list, v: list, a: list, k: int) -> ruckig.Trajectory:
        inp = self._inp
        inp.current_position, inp.current_velocity, inp.current_acceleration = p[k], v[k], a[k]
        inp.target_position, inp.target_velocity, inp.target_acceleration = p[k + 1], v[k + 1], a[k + 1]
        section = ruckig.Trajectory(6)
        result = self._otg.calculate(inp, section)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            return None
        return section

    def _sections(self, points: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[list, np.ndarray, np.ndarray]:
        """Ruckig sections between consecutive points, and the (velocity, acceleration) each starts from."""
        p, vl, al = points.tolist(), v.tolist(), a.tolist()
        rest = [0.0] * 6
        sections, k = [], 0
        while k < len(p) - 1:
            section = self._solve(p, vl, al, k)
            if section is None:
                # Rare: the pass-through state makes Ruckig overshoot a position limit. Arrive at rest
                # instead (a rest-to-rest section is monotone) and redo the section before.
                if vl[k + 1] == rest and al[k + 1] == rest and (k == 0 or (vl[k] == rest and al[k] == rest)):
                    raise SolverError(f"Ruckig found no trajectory for section {k}", problem=self._inp)
                vl[k + 1], al[k + 1] = rest, rest
                if k > 0:
                    vl[k], al[k] = rest, rest
                    sections.pop()
                    k -= 1
                continue
            sections.append(section)
            k += 1
        return sections, np.array(vl), np.array(al)

    def _sample(self, sections: list, points: np.ndarray, v: np.ndarray, a: np.ndarray, knot_of: np.ndarray) -> Trajectory:
        """Evaluate the sections' constant-jerk phases on the sample grid (vectorised over joints and samples).

        Only the phase durations and jerks are read from Ruckig; the state at each phase start is
        integrated from the section's start state (reading every profile array costs 3× more).
        """
        dt, n = self.settings.dt_s, len(sections)
        flat_phases: list[float] = []
        for section in sections:
            for profile in section.profiles[0]:
                flat_phases += profile.t
                flat_phases += profile.j
        tj = np.array(flat_phases).reshape(n, 6, 2, 7)
        t, jk = tj[:, :, 0], tj[:, :, 1]
        starts = np.concatenate([[0.0], np.cumsum([s.duration for s in sections])])
        p0, v0, a0 = points[:-1].copy(), v[:-1].copy(), a[:-1].copy()
        brake = np.zeros((5, 6, 2))  # start, p, v, a, j of section 0's brake phases per joint
        lead = np.zeros(6)
        for j, profile in enumerate(sections[0].profiles[0]):
            if profile.brake.duration > 0.0:  # the measured state exceeds a limit: Ruckig brakes first
                b = profile.brake
                lead[j] = b.duration
                brake[:, j] = [[0.0, b.t[0]], b.p, b.v, b.a, b.j]
                p0[0, j], v0[0, j], a0[0, j] = profile.p[0], profile.v[0], profile.a[0]
        # Constant jerk per phase: integrate the start state over the phases with exclusive cumsums.
        jt = jk * t
        phase_a = a0[..., None] + np.cumsum(jt, axis=2) - jt
        dv = t * (phase_a + 0.5 * jt)
        phase_v = v0[..., None] + np.cumsum(dv, axis=2) - dv
        dp = t * (phase_v + t * (0.5 * phase_a + jt / 6.0))
        phase_p = p0[..., None] + np.cumsum(dp, axis=2) - dp
        offset = np.cumsum(t, axis=2) - t
        offset[0] += lead[:, None]
        phase_start = starts[:-1, None, None] + offset
        # Per joint: [2 brake phases, then n×7 phases], in time order; flattened with a per-joint shift
        # so one searchsorted finds every (joint, sample) phase.
        stacked = np.stack([phase_start, phase_p, phase_v, phase_a, jk])  # (5, n, 6, 7)
        table = np.concatenate([brake, stacked.transpose(0, 2, 1, 3).reshape(5, 6, -1)], axis=2)
        n_samples = int(round(starts[-1] / dt)) + 1
        times = np.arange(n_samples) * dt
        # Samples are uniform and phases sorted per joint, so the phase of each sample follows from
        # the first sample index at or after each phase start (much cheaper than a searchsorted).
        first = np.clip(np.ceil(table[0] / dt - 1e-9), 0, n_samples).astype(np.int64)
        first[:, 0] = 0
        counts = np.diff(np.concatenate([first, np.full((6, 1), n_samples)], axis=1), axis=1).ravel()
        idx = np.repeat(np.arange(counts.size), counts)
        flat = table[0].ravel()
        query = np.tile(times, 6)
        tau = query - flat[idx]
        pp, vv, aa, jj = (x.ravel()[idx] for x in table[1:])
        positions = (pp + tau * (vv + tau * (aa / 2.0 + tau * jj / 6.0))).reshape(6, -1).T
        velocities = (vv + tau * (aa + tau * jj / 2.0)).reshape(6, -1).T
        accelerations = (aa + tau * jj).reshape(6, -1).T
        positions[-1], velocities[-1], accelerations[-1] = points[-1], 0.0, 0.0
        knot_sample = np.rint(starts / dt).astype(np.int64)
        return Trajectory(times, positions, velocities, accelerations, knot_sample[knot_of], dt)


def plan_trajectory(
    waypoints: object,
    current_position: object,
    current_velocity: object | None = None,
    limits: KinematicLimits | None = None,
    settings: PlannerSettings = PlannerSettings(),
) -> Trajectory:
    """One-shot `TrajectoryPlanner(limits, settings).plan(...)`; keep a planner to plan repeatedly."""
    return TrajectoryPlanner(limits, settings).plan(waypoints, current_position, current_velocity)
