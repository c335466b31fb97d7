"""Time-parameterise Jaco2 waypoints into a jerk-limited trajectory sampled at 100 Hz: a C² spline, Ruckig at its ends.

Why this and not TOPP-RA: the velocity-controlled Kinova joints want a setpoint stream whose velocity
is the derivative of its position and whose acceleration changes smoothly, so the trajectory must be
jerk-limited; TOPP-RA (toppra) limits velocity and acceleration only (its acceleration is piecewise
constant on the path grid) and takes ~25–50 ms (median) for 20 waypoints here (scripts/bench_planning.py,
same process, same waypoints). Ruckig's community version computes intermediate waypoints only through
its cloud API (checked: "could not reach cloud API server") — a control host must not depend on that.

How (sections="spline", the default). A clamped C² cubic spline through the current position and the
waypoints (starting at the measured velocity, ending at rest) is itself a jerk-limited trajectory: its
acceleration is continuous and its jerk constant per section. Its section times start at distance /
speed limit, are rounded up to whole 10 ms periods (so every waypoint falls exactly on a sample) and
are stretched, each by its own worst ratio (exact maxima of each cubic: speed at an end or at the
vertex, √acceleration at the ends, ∛jerk), until every interior section is within the full limits
(`spline_sections`); after the first stretch a section still over is stretched by its ratio squared
(`spline_restretch_power`: a section whose jerk hangs on its neighbours' knot velocities crept up by
the plain ratio in up to 7 solves; 1 000 bench sets: 3.22 → 2.98 solves on average, 3 fallbacks for
non-convergence → 0, trajectories 0.17 % longer at the median, 1.1 % at most). The first and the last section are replaced by Ruckig: from the measured state
(which may carry an acceleration the spline ignores, or a speed over a limit that Ruckig brakes) onto
the spline's state at the first waypoint, and from its state at the second-to-last knot to rest on the
last waypoint, both time-synchronised across the six joints and rounded up to whole periods. The
spline and Ruckig's sections join with equal position, velocity and acceleration. Samples that would
leave a position limit (a spline section bulging past joint 2 or 3's range), a Ruckig failure at an
end, or stretching that does not converge in `spline_iterations` solves, make the planner fall back to
sections="ruckig" and count it (`fallbacks`; 0 of the 300 bench sets).

sections="ruckig" (the design before, and the fallback): the same spline, with fractions of the limits
as room, only supplies pass-through states (velocity, acceleration at each waypoint), and every
waypoint-to-waypoint section is a state-to-state Ruckig problem between them. Ruckig's sections are
time-optimal given those states, the spline's are not, yet the durations come out the same (median
11.62 s against 11.63 s on the bench sets) because the spline runs against the full limits while the
pass-through states keep 20–40 % room. The spline design costs ~42 % fewer instructions per plan
(callgrind, OPENBLAS_NUM_THREADS=1: 4.29 M → 2.48 M): 20 Ruckig solves (~27 % of the old plan) and reading their 120 phase
profiles back into Python (~22 %) become 2 of each. The pass-through states and the spline are
hand-written because no library supplies a limit-stretched clamped spline with this sampling.

Both ways sample constant-jerk phases (faster than one `at_time` call per sample). The loops —
checking and unwrapping the waypoints, stretching the spline (its tridiagonal system by the Thomas
algorithm), integrating Ruckig's phases, sampling — are compiled with numba (`kernels.py`): in numpy,
on 6×20 arrays, each call's overhead outweighed its arithmetic and a plan took 0.53–0.91 ms (median),
its p99 over 1 ms when the VM ran slow; compiled, 0.22–0.35 ms, p99 0.30–0.47 ms (1 000 bench sets,
both versions interleaved in one process, three runs: 0.39–0.47×), the same trajectories to 3e-13 and the same
durations and waypoint samples. `TrajectoryPlanner.warm_up` loads (or, once per install and CPU,
compiles) them before the service reports ready.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import lru_cache
from itertools import chain
from operator import attrgetter, itemgetter
from typing import NamedTuple

import numpy as np
import ruckig

from services.trajectory_planning import kernels
from services.trajectory_planning.limits import KinematicLimits, jaco2_limits
from services.trajectory_planning.validate import ValidationSettings, validate_state, validated_path
from shared.errors import SolverError

_BIG_POSITION = 1e6  # Ruckig needs finite position limits; continuous joints get this [rad]
_PHASES = 9  # per section and joint: 2 brake phases + 7 constant-jerk phases


@dataclass(frozen=True)
class PlannerSettings:
    """Planner parameters.

    Attributes:
        dt_s: sample (and setpoint) period [s]; 0.01 for Kinova's 100 Hz velocity loop.
        sections: "spline" (default): the interior sections are the C² spline itself, kept within
            the full limits, and Ruckig plans only the first and the last section; "ruckig": every
            section is a Ruckig problem between the spline's pass-through states (also the fallback
            when the spline does not fit the limits, see the module docstring).
        spline_iterations: at most this many stretches of the spline sections towards the full limits.
        spline_restretch_power: every stretch after the first multiplies a section still over its limits by
            its ratio to this power. A section's jerk depends on its neighbours' knot velocities, which
            move as it stretches, so by the plain ratio it converged linearly (a section next to the
            last: 1.11, 1.07, 1.04, 1.02, 1.01 over 7 solves, the bench's slowest plans); squared
            it overshoots the few sections still over by a few per cent instead.
        velocity_fraction: in the "ruckig" sections, the pass-through spline keeps |velocity| ≤ this ×
            limit (room for Ruckig); the fractions do not apply to the spline sections.
        acceleration_fraction: … |acceleration| ≤ this × limit.
        jerk_fraction: … |jerk| ≤ this × limit.
        stretch_iterations: at most this many stretches of the section times towards those bounds.
        stretch_tolerance: stop stretching once every section is within this factor of them (the
            stretch converges slowly near 1, and Ruckig enforces the full limits anyway).
        min_section_s: shortest section time the spline starts from [s].
        duplicate_rad: waypoints closer than this to the previous one are merged [rad].
    """

    dt_s: float = 0.01
    sections: str = "spline"
    spline_iterations: int = 8
    spline_restretch_power: float = 2.0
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
        if self.sections not in ("spline", "ruckig") or self.spline_iterations < 1 or self.spline_restretch_power < 1:
            raise ValueError(f"PlannerSettings needs sections 'spline' or 'ruckig', spline_iterations ≥ 1 and "
                             f"spline_restretch_power ≥ 1; got {self}")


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


@lru_cache(maxsize=32)
def _spline_bounds(limits: KinematicLimits, settings: PlannerSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vmax, amax) as (6, 1) columns, and per row of `_COMBINE` and joint what its magnitude is divided by
    (vmax for the speeds, amax for acceleration·h, jmax/6 for jerk·h²/6), (6, 6, 1).
    Cached per (limits, settings): KinematicLimits hashes by identity, PlannerSettings by value."""
    vmax = settings.velocity_fraction * limits.velocity
    amax = settings.acceleration_fraction * limits.acceleration
    jmax = settings.jerk_fraction * limits.jerk
    divisor = np.stack([vmax, vmax, vmax, amax, amax, jmax / 6.0])[:, :, None]
    vmax, amax = vmax[:, None], amax[:, None]
    for array in (vmax, amax, divisor):
        array.setflags(write=False)
    return vmax, amax, divisor


# Rows: m0, m1, v_mid, a0·h, a1·h, jerk·h²/6 of each section's cubic, from (delta, m0, m1) — the
# section's mean slope and its end velocities — in one matrix product instead of ~20 small ufuncs.
_COMBINE = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.5, -0.25, -0.25], [6.0, -4.0, -2.0], [-6.0, 2.0, 4.0], [-2.0, 1.0, 1.0]])
_MAX = np.maximum.reduce


def _spline_knot_velocities(h: np.ndarray, delta: np.ndarray, v: np.ndarray) -> None:
    """Fill v[:, 1:-1] with the knot velocities of the C² cubic spline through the knots, clamped to
    v[:, 0] and v[:, -1] = 0 at the ends; h (K,) are the section times, delta (6, K) the sections'
    mean slopes (`kernels._knot_velocities`, the solve the spline sections use).

    Raises:
        SolverError: a pivot vanished (section times that are not all positive).
    """
    n = len(h)
    if not kernels._knot_velocities(h, delta, v, np.empty(n), np.empty(n)):
        times = np.concatenate([[0.0], np.cumsum(h)])
        raise SolverError("the pass-through spline system is singular (a zero pivot)", problem=times)


def pass_through_states(
    points: np.ndarray, v_start: np.ndarray, limits: KinematicLimits, settings: PlannerSettings
) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations (K, 6) to pass the K points with; the last is at rest.

    Section times start at distance / (fraction × speed limit) and are stretched (each by its own
    worst ratio: speed, √acceleration, ∛jerk — time scaling by λ divides them by λ, λ², λ³) while
    the clamped C² cubic spline through the points exceeds the fractions of the limits on a section.
    Computed joint-major, (6, K): numpy's reductions over the six joints are then over the outer axis.
    (The returned arrays are (K, 6) views of those.)
    """
    vmax, amax, divisor = _spline_bounds(limits, settings)
    pt = points.T
    d = pt[:, 1:] - pt[:, :-1]
    n = d.shape[1]
    h = np.maximum(_MAX(np.abs(d) / vmax, axis=0), settings.min_section_s)
    v = np.empty((6, n + 1))
    v[:, 0], v[:, -1] = v_start, 0.0
    x = np.empty((3, 6, n))  # delta, m0, m1 per joint and section
    for _ in range(settings.stretch_iterations):
        np.divide(d, h, out=x[0])
        _spline_knot_velocities(h, x[0], v)
        x[1], x[2] = v[:, :-1], v[:, 1:]
        cubic = np.matmul(_COMBINE, x.reshape(3, -1)).reshape(6, 6, n)
        worst = np.abs(cubic)
        worst /= divisor
        ratio = np.sqrt(_MAX(worst[3:5].reshape(12, n), axis=0) / h)
        np.maximum(ratio, _MAX(worst[:3].reshape(18, n), axis=0), out=ratio)
        np.maximum(ratio, np.cbrt(_MAX(worst[5], axis=0) / (h * h)), out=ratio)
        last_h = h
        if _MAX(ratio) <= settings.stretch_tolerance:
            break
        h = h * np.maximum(ratio, 1.0)
    a = np.empty((6, n + 1))
    np.divide(cubic[3], last_h, out=a[:, :-1])
    a[:, -1] = 0.0
    np.maximum(v, -vmax, out=v)
    np.minimum(v, vmax, out=v)
    np.maximum(a, -amax, out=a)
    np.minimum(a, amax, out=a)
    v[:, 0] = v_start
    v[:, -1] = 0.0
    return v.T, a.T


class SplineSections(NamedTuple):
    """The clamped C² cubic spline through the knots as constant-jerk sections, joint-major.

    h (n,) section times (whole sample periods); v (6, n + 1) knot velocities; a (6, n) and j (6, n)
    each section's start acceleration and (constant) jerk: on section i, p(τ) = p_i + v_i·τ + a_i·τ²/2
    + j_i·τ³/6.
    """

    h: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray


def spline_sections(points: np.ndarray, v_start: np.ndarray, limits: KinematicLimits, settings: PlannerSettings) -> SplineSections | None:
    """The spline through `points` from `v_start` to rest, its interior sections within the full limits.

    Section times start at distance / speed limit, are rounded up to whole periods (so the knots fall
    on samples) and are stretched, each by its worst ratio (speed, √acceleration, ∛jerk, exact maxima
    of each cubic: velocity at its vertex, acceleration at its ends), until every interior section
    (all but the first and the last, which Ruckig replaces) is within the limits. The first and last
    sections are stretched too: their times shape the spline's end conditions. Returns None when that
    takes more than `settings.spline_iterations` spline solves. (The loop: `kernels.spline_sections`.)
    """
    inv_v, inv_a, inv_j = _inverse_limits(limits)
    d = np.ascontiguousarray((points[1:] - points[:-1]).T)
    ok, h, v, a, j = kernels.spline_sections(d, np.ascontiguousarray(v_start, dtype=np.float64), inv_v, inv_a, inv_j, settings.dt_s,
                                             settings.min_section_s, settings.spline_iterations, settings.spline_restretch_power)
    return SplineSections(h, v, a, j) if ok else None


@lru_cache(maxsize=32)
def _inverse_limits(limits: KinematicLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """1 / (velocity, acceleration, jerk limits) as read-only (6,) arrays, cached per limits object."""
    out = tuple(1.0 / np.asarray(x, dtype=np.float64) for x in (limits.velocity, limits.acceleration, limits.jerk))
    for array in out:
        array.setflags(write=False)
    return out


_PROFILES = attrgetter("profiles")
_FIRST = itemgetter(0)
_T_J = attrgetter("t", "j")
_DURATION = attrgetter("duration")
_BRAKE_DURATION = attrgetter("brake.duration")
_RUCKIG_OK = frozenset({int(ruckig.Result.Working), int(ruckig.Result.Finished)})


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
        self._lower = np.asarray(inp.min_position)  # the positions samples must stay within (as Ruckig's)
        self._upper = np.asarray(inp.max_position)
        self._pool: list[ruckig.Trajectory] = []  # one Ruckig trajectory per section, reused
        self.plans = 0  # trajectories planned (holds included)
        self.fallbacks = 0  # of them, planned with Ruckig sections throughout although sections="spline"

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
        path, step = validated_path(waypoints, q0, self.limits, self.validation)
        points, knot_of = self._merge_duplicates(path, step, v0)
        self.plans += 1
        if len(points) == 1:
            return self._hold(q0, len(path) - 1)
        if self.settings.sections == "spline" and len(points) > 3:
            spline = spline_sections(points, v0, self.limits, self.settings)
            if spline is not None:
                trajectory = self._spline_plan(points, spline, a0, knot_of)
                if trajectory is not None:
                    return trajectory
            self.fallbacks += 1
        v, a = pass_through_states(points, v0, self.limits, self.settings)
        a[0] = a0
        sections, v, a = self._sections(points, v, a)
        return self._sample(sections, points, v, a, knot_of)

    def warm_up(self) -> float:
        """Plan a fixed five-waypoint move both ways (spline sections, and Ruckig sections as the fallback
        does) so the compiled kernels are loaded — or compiled, the first time on an install — before the
        first goal; the service calls it before it reports ready. Not counted in `plans` or `fallbacks`.
        Returns the seconds it took.
        """
        started = time.perf_counter()
        lower, upper = self.limits.position_lower, self.limits.position_upper
        limited = np.isfinite(lower)
        centre = np.zeros(6)
        centre[limited] = 0.5 * (lower[limited] + upper[limited])  # mid-range; continuous joints at 0
        step = min(0.05, 0.5 * self.validation.max_step_rad, 0.5 * self.validation.max_start_step_rad)  # within any bounds set
        waypoints = centre + step * np.arange(1, 6)[:, None] * np.array([1.0, 1.0, -1.0, 1.0, -1.0, 1.0])
        counts = self.plans, self.fallbacks
        self.plan(waypoints, centre)
        TrajectoryPlanner(self.limits, replace(self.settings, sections="ruckig"), self.validation).plan(waypoints, centre)
        self.plans, self.fallbacks = counts
        return time.perf_counter() - started

    def stop(self, current_position: object, current_velocity: object, current_acceleration: object | None = None) -> Trajectory:
        """The shortest jerk-limited trajectory from a moving state to rest, wherever that is (a cancelled goal).

        Ruckig's velocity interface with target velocity and acceleration zero, time-synchronised across
        the joints so the arm brakes along the line it was moving on, sampled every period; the last
        sample is at rest. Braking from a setpoint of a planned trajectory stays within the limits the
        plan was timed for, so the positions are not checked against the joint ranges again.

        Raises:
            SolverError: Ruckig found no braking trajectory (carries its input).
        """
        q0, v0 = validate_state(current_position, current_velocity, self.limits)
        a0 = np.zeros(6) if current_acceleration is None else np.asarray(current_acceleration, dtype=float).reshape(6)
        inp = ruckig.InputParameter(6)
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.max_velocity, inp.max_acceleration = self.limits.velocity.tolist(), self.limits.acceleration.tolist()
        inp.max_jerk = self.limits.jerk.tolist()
        inp.current_position, inp.current_velocity, inp.current_acceleration = q0.tolist(), v0.tolist(), a0.tolist()
        inp.target_velocity, inp.target_acceleration = [0.0] * 6, [0.0] * 6
        inp.synchronization = ruckig.Synchronization.Time
        inp.duration_discretization = ruckig.DurationDiscretization.Discrete
        brake = ruckig.Trajectory(6)
        if int(self._otg.calculate(inp, brake)) not in _RUCKIG_OK:
            raise SolverError("Ruckig found no trajectory to rest", problem=inp)
        dt = self.settings.dt_s
        n = int(round(brake.duration / dt)) + 1
        samples = np.array([list(map(list, brake.at_time(min(k * dt, brake.duration)))) for k in range(n)])  # (n, 3, 6)
        samples[-1, 1:] = 0.0
        return Trajectory(np.arange(n, dtype=np.float64) * dt, samples[:, 0].copy(), samples[:, 1].copy(),
                          samples[:, 2].copy(), np.zeros(0, dtype=np.int64), dt)

    def _merge_duplicates(self, points: np.ndarray, step: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Drop waypoints equal to the one before (a zero-length section has no direction to pass with).

        `points` are the current state then the waypoints, `step` the largest joint change into each
        waypoint. The first waypoint is kept when the arm is moving, since it must then stop and come
        back. Returns the knots (current state first) and, per waypoint, the knot it was merged into.
        """
        keep = step > self.settings.duplicate_rad
        if keep.all():
            return points, np.arange(1, len(points))
        keep[0] |= bool(np.any(v0 != 0.0))
        knot_of = np.cumsum(keep)
        return points[np.concatenate([[True], keep])], knot_of

    def _hold(self, q0: np.ndarray, n: int) -> Trajectory:
        zeros = np.zeros((1, 6))
        return Trajectory(np.zeros(1), q0[None, :].copy(), zeros, zeros.copy(), np.zeros(n, dtype=np.int64), self.settings.dt_s)

    def _sections(self, points: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[list, np.ndarray, np.ndarray]:
        """Ruckig sections between consecutive points, and the (velocity, acceleration) each starts from.

        The ruckig.Trajectory objects are reused from plan to plan (their profiles are copied out when
        sampled, before the next plan overwrites them).
        """
        p, vl, al = points.tolist(), v.tolist(), a.tolist()
        inp, calculate, pool = self._inp, self._otg.calculate, self._pool
        while len(pool) < len(p) - 1:
            pool.append(ruckig.Trajectory(6))
        rest = [0.0] * 6
        k, changed = 0, False
        while k < len(p) - 1:
            inp.current_position, inp.current_velocity, inp.current_acceleration = p[k], vl[k], al[k]
            inp.target_position, inp.target_velocity, inp.target_acceleration = p[k + 1], vl[k + 1], al[k + 1]
            if int(calculate(inp, pool[k])) not in _RUCKIG_OK:
                # Rare: the pass-through state makes Ruckig overshoot a position limit. Arrive at rest
                # instead (a rest-to-rest section is monotone) and redo the section before.
                if vl[k + 1] == rest and al[k + 1] == rest and (k == 0 or (vl[k] == rest and al[k] == rest)):
                    raise SolverError(f"Ruckig found no trajectory for section {k}", problem=inp)
                vl[k + 1], al[k + 1], changed = rest, rest, True
                if k > 0:
                    vl[k], al[k] = rest, rest
                    k -= 1
                continue
            k += 1
        sections = pool[: len(p) - 1]
        return (sections, np.array(vl), np.array(al)) if changed else (sections, v, a)

    def _sample(self, sections: list, points: np.ndarray, v: np.ndarray, a: np.ndarray, knot_of: np.ndarray) -> Trajectory:
        """Every section a Ruckig section: sample their phases."""
        starts = np.empty(len(sections) + 1)
        starts[0] = 0.0
        np.add.accumulate(np.fromiter(map(_DURATION, sections), np.float64, len(sections)), out=starts[1:])
        table = np.empty((5, 6, 2 + 7 * len(sections)))
        self._ruckig_phases(sections, points[:-1].T, v[:-1].T, a[:-1].T, starts[:-1], table)
        return self._evaluate(table, starts, points[-1], knot_of)[0]

    def _spline_plan(self, points: np.ndarray, spline: SplineSections, a0: np.ndarray, knot_of: np.ndarray) -> Trajectory | None:
        """Ruckig from the current state onto the spline's second knot, the spline's interior sections, and
        Ruckig from its last knot to rest; None when Ruckig fails on an end or a sample leaves the position
        limits (the caller then plans every section with Ruckig)."""
        v, acc = spline.v, spline.a
        pool = self._pool
        while len(pool) < 2:
            pool.append(ruckig.Trajectory(6))
        inp, rest = self._inp, np.zeros(6)
        ends = ((points[0], v[:, 0], a0, points[1], v[:, 1], acc[:, 1]),
                (points[-2], v[:, -2], acc[:, -1], points[-1], rest, rest))
        for k, (p0, v0, a0_, p1, v1, a1) in enumerate(ends):
            inp.current_position, inp.current_velocity, inp.current_acceleration = p0.tolist(), v0.tolist(), a0_.tolist()
            inp.target_position, inp.target_velocity, inp.target_acceleration = p1.tolist(), v1.tolist(), a1.tolist()
            if int(self._otg.calculate(inp, pool[k])) not in _RUCKIG_OK:
                return None
        first, last = pool[0], pool[1]
        n = len(points) - 1
        knots = np.empty(n + 1)  # the time each knot is passed
        knots[0] = 0.0
        knots[1] = first.duration
        np.add.accumulate(spline.h[1:-1], out=knots[2:-1])
        knots[2:-1] += knots[1]
        knots[-1] = knots[-2] + last.duration
        table = np.empty((5, 6, 2 + 7 + (n - 2) + 7))  # brake, first section, the spline's interior sections, last
        a_start = np.empty((6, 2))
        a_start[:, 0], a_start[:, 1] = a0, acc[:, -1]
        self._ruckig_phases([first, last], points[[0, -2]].T, v[:, [0, -2]], a_start, knots[[0, -2]], table, last_at_end=True)
        spline_table = table[:, :, 9:7 + n]  # one constant-jerk phase per interior section
        spline_table[0] = knots[1:-2]
        spline_table[1] = points[1:-2].T
        spline_table[2] = v[:, 1:-2]
        spline_table[3] = acc[:, 1:-1]
        spline_table[4] = spline.j[:, 1:-1]
        trajectory, lowest, highest = self._evaluate(table, knots, points[-1], knot_of)
        if not (np.less_equal(self._lower, lowest).all() and np.less_equal(highest, self._upper).all()):
            return None
        return trajectory

    def _ruckig_phases(self, sections: list, p0: np.ndarray, v0: np.ndarray, a0: np.ndarray, starts: np.ndarray,
                       table: np.ndarray, last_at_end: bool = False) -> None:
        """Fill `table` (5, 6, W) with [start, p, v, a, j] per joint and phase, in time order, of m Ruckig
        sections that start at `starts` (m,) from the states p0, v0, a0 (6, m): columns 0–1 the first
        section's brake (zero-length unless Ruckig brakes), then 7 per section. With `last_at_end` (two
        sections: the spline plan's ends) the second section takes the table's last 7 columns and the
        columns between the two are the caller's (the spline's interior sections).

        Only the phase durations and jerks are read from Ruckig (iterated in C into one array); the
        state at each phase start is integrated from the section's start state (reading every
        profile array costs 3× more), in `kernels.integrate_phases`.
        """
        n = len(sections)
        profiles = list(map(_FIRST, map(_PROFILES, sections)))
        tj = np.fromiter(chain.from_iterable(chain.from_iterable(map(_T_J, chain.from_iterable(profiles)))), np.float64, n * 84)
        tj = np.ascontiguousarray(tj.reshape(n, 6, 2, 7).transpose(2, 3, 1, 0))  # (t or j, phase, joint, section)
        table[:, :, :2] = 0.0  # the brake phases, unless Ruckig brakes
        lead = np.zeros(6)
        brakes = list(map(_BRAKE_DURATION, profiles[0]))
        if max(brakes) > 0.0:  # the measured state exceeds a limit: Ruckig brakes first
            p0, v0, a0 = p0.copy(), v0.copy(), a0.copy()
            for j, profile in enumerate(profiles[0]):
                if brakes[j] > 0.0:
                    b = profile.brake
                    lead[j] = b.duration
                    table[:, j, :2] = [[0.0, b.t[0]], b.p, b.v, b.a, b.j]
                    p0[j, 0], v0[j, 0], a0[j, 0] = profile.p[0], profile.v[0], profile.a[0]
        columns = np.array([2, table.shape[2] - 7]) if last_at_end else 2 + 7 * np.arange(n)
        p0, v0, a0 = (np.ascontiguousarray(x, dtype=np.float64) for x in (p0, v0, a0))
        kernels.integrate_phases(tj[0], tj[1], p0, v0, a0, np.ascontiguousarray(starts, dtype=np.float64), lead, table, columns)

    def _evaluate(self, table: np.ndarray, knots: np.ndarray, end: np.ndarray, knot_of: np.ndarray) -> tuple[Trajectory, np.ndarray, np.ndarray]:
        """Sample a phase table (5, 6, W) on the 100 Hz grid up to knots[-1] (`kernels.sample`); also each
        joint's lowest and highest sampled position (6,)."""
        dt = self.settings.dt_s
        n_samples = int(round(float(knots[-1]) / dt)) + 1
        out = np.empty((3, n_samples, 6))  # position, velocity, acceleration per sample and joint
        lowest, highest = np.empty(6), np.empty(6)
        kernels.sample(table, n_samples, dt, np.ascontiguousarray(end, dtype=np.float64), out, lowest, highest)
        times = np.arange(n_samples, dtype=np.float64) * dt
        knot_sample = np.rint(knots / dt).astype(np.int64)
        return Trajectory(times, out[0], out[1], out[2], knot_sample[knot_of], dt), lowest, highest


def plan_trajectory(
    waypoints: object,
    current_position: object,
    current_velocity: object | None = None,
    limits: KinematicLimits | None = None,
    settings: PlannerSettings = PlannerSettings(),
) -> Trajectory:
    """One-shot `TrajectoryPlanner(limits, settings).plan(...)`; keep a planner to plan repeatedly."""
    return TrajectoryPlanner(limits, settings).plan(waypoints, current_position, current_velocity)
