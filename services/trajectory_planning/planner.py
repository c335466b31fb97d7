"""Time-parameterise Jaco2 waypoints into a jerk-limited trajectory sampled at 100 Hz, with Ruckig per segment.

Why Ruckig, per segment, and not TOPP-RA: the velocity-controlled Kinova joints want a setpoint
stream whose velocity is the derivative of its position and whose acceleration changes smoothly, so
the trajectory must be jerk-limited; TOPP-RA (toppra) limits velocity and acceleration only (its
acceleration is piecewise constant on the path grid) and takes ~35–55 ms (median) for 20 waypoints
here, against ~1.3–1.5 ms median, ~1.6–1.7 ms p99 CPU for this planner on the shared 2-core
machine under load (~0.9 ms median when it was quiet; scripts/bench_planning.py, same process, same
waypoints). Ruckig's community version computes intermediate waypoints only through its cloud API
(checked: "could not reach cloud API server") — a control host must not depend on that — so each
waypoint-to-waypoint section is a separate
state-to-state Ruckig problem, time-synchronised across the six joints, with a duration rounded up
to whole 10 ms periods so every waypoint falls exactly on a sample.

The pass-through states (velocity, acceleration at each waypoint) are hand-written because Ruckig
needs them and no library supplies them: a clamped C² cubic spline through the waypoints (starting at
the measured velocity, ending at rest) on section times that are stretched until the spline's
velocity, acceleration and jerk stay within fractions of the limits; Ruckig then connects those
states exactly within the full limits. The trajectory's samples are evaluated in numpy from Ruckig's
constant-jerk phases (faster than one `at_time` call per sample).

Where the time goes (callgrind, 300 bench cases): the 20 Ruckig solves are ~27 % of a plan and
reading their phase durations and jerks back into Python ~22 %; both are fixed by the library.
The rest is numpy on 6×20 arrays, where each call's overhead outweighs its arithmetic, so the code
counts calls: joint-major (6, K) layouts (reductions over joints run over the outer axis), one
matrix product for all cubic coefficients, in-place ufuncs, cheap whole-array guards in validation
that fall back to the row-by-row search only to name an error, and Python floats for 6-vectors.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import chain
from operator import attrgetter, itemgetter
from typing import NamedTuple

import numpy as np
import ruckig
from scipy.linalg.lapack import dgtsv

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
    v[:, 0] and v[:, -1] = 0 at the ends; h (K,) are the section times, delta (6, K) the sections' mean
    slopes (joint-major, so each joint's right-hand side is one contiguous LAPACK column).

    Row i: h_i·v[i-1] + 2(h_{i-1} + h_i)·v[i] + h_{i-1}·v[i+1] = 3(h_i·δ_{i-1} + h_{i-1}·δ_i) (de Boor),
    solved with LAPACK's tridiagonal solver directly, because scipy's solve_banded costs ~30× more
    for this size. (The end velocity is zero, so its term on the right-hand side vanishes.)
    """
    if len(h) == 1:
        return
    hl, hr = h[:-1], h[1:]  # left and right section of interior knots 1..K-1
    rhs = np.multiply(hr, delta[:, :-1])
    rhs += hl * delta[:, 1:]
    rhs *= 3.0
    rhs[:, 0] -= hr[0] * v[:, 0]
    diagonal = hl + hr
    diagonal *= 2.0
    if len(h) == 2:  # one interior knot: scipy's dgtsv wrapper refuses empty off-diagonals
        np.divide(rhs[:, 0], diagonal[0], out=v[:, 1])
        return
    *_, x, info = dgtsv(hr[1:], diagonal, hl[:-1], rhs.T, overwrite_d=1, overwrite_b=1)
    if info != 0:
        times = np.concatenate([[0.0], np.cumsum(h)])
        raise SolverError(f"the pass-through spline system is singular (LAPACK dgtsv info={info})", problem=times)
    v[:, 1:-1] = x.T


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
        self._pool: list[ruckig.Trajectory] = []  # one Ruckig trajectory per section, reused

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
        if len(points) == 1:
            return self._hold(q0, len(path) - 1)
        v, a = pass_through_states(points, v0, self.limits, self.settings)
        a[0] = a0
        sections, v, a = self._sections(points, v, a)
        return self._sample(sections, points, v, a, knot_of)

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
        """Evaluate the sections' constant-jerk phases on the sample grid (vectorised over joints and samples).

        Only the phase durations and jerks are read from Ruckig (iterated in C into one array); the
        state at each phase start is integrated from the section's start state (reading every
        profile array costs 3× more), phase-major so numpy's cumulative sums run over the outer axis.
        Per joint, a table of [2 brake phases, then n×7 phases] in time order is repeated onto the
        samples each phase covers (one np.repeat: samples are uniform, so the phase of each sample
        follows from the first sample at or after each phase start), and the cubic is evaluated in
        place into one (3, 6, samples) block.
        """
        dt, n = self.settings.dt_s, len(sections)
        profiles = list(map(_FIRST, map(_PROFILES, sections)))
        tj = np.fromiter(chain.from_iterable(chain.from_iterable(map(_T_J, chain.from_iterable(profiles)))), np.float64, n * 84)
        tj = np.ascontiguousarray(tj.reshape(n, 6, 2, 7).transpose(2, 3, 1, 0))  # (t or j, phase, joint, section)
        t, jk = tj[0], tj[1]
        starts = np.empty(n + 1)
        starts[0] = 0.0
        np.add.accumulate(np.fromiter(map(_DURATION, sections), np.float64, n), out=starts[1:])
        width = 2 + 7 * n
        table = np.empty((5, 6, width))  # start, p, v, a, j per joint and phase, in time order
        table[:, :, :2] = 0.0  # the brake phases, unless Ruckig brakes
        p0, v0, a0 = points[:-1].T, v[:-1].T, a[:-1].T  # (6, n): each section's start state
        lead = None
        brakes = list(map(_BRAKE_DURATION, profiles[0]))
        if max(brakes) > 0.0:  # the measured state exceeds a limit: Ruckig brakes first
            lead = np.zeros(6)
            p0, v0, a0 = p0.copy(), v0.copy(), a0.copy()
            for j, profile in enumerate(profiles[0]):
                if brakes[j] > 0.0:
                    b = profile.brake
                    lead[j] = b.duration
                    table[:, j, :2] = [[0.0, b.t[0]], b.p, b.v, b.a, b.j]
                    p0[j, 0], v0[j, 0], a0[j, 0] = profile.p[0], profile.v[0], profile.a[0]
        # Constant jerk per phase: integrate the start state over the phases with exclusive cumsums.
        phase = np.empty((5, 7, 6, n))  # start, p, v, a, j
        jt = jk * t
        acc = np.add.accumulate(jt, axis=0, out=phase[3])
        acc += a0
        acc -= jt
        dv = t * (acc + 0.5 * jt)
        vel = np.add.accumulate(dv, axis=0, out=phase[2])
        vel += v0
        vel -= dv
        dp = t * (vel + t * (0.5 * acc + jt / 6.0))
        pos = np.add.accumulate(dp, axis=0, out=phase[1])
        pos += p0
        pos -= dp
        offset = np.add.accumulate(t, axis=0, out=phase[0])
        offset -= t
        if lead is not None:
            offset[:, :, 0] += lead
        offset += starts[:-1]
        phase[4] = jk
        table[:, :, 2:].reshape(5, 6, n, 7)[...] = phase.transpose(0, 2, 3, 1)
        n_samples = int(round(float(starts[-1]) / dt)) + 1
        times = np.arange(n_samples, dtype=np.float64) * dt
        first = np.ceil(table[0] / dt - 1e-9)  # phase starts are ≥ 0: no lower clip needed
        np.minimum(first, n_samples, out=first)
        bounds = np.empty((6, width + 1), dtype=np.int64)
        bounds[:, :width] = first
        bounds[:, 0] = 0
        bounds[:, width] = n_samples
        counts = bounds[:, 1:] - bounds[:, :-1]
        start, pp, vv, aa, jj = np.repeat(table.reshape(5, -1), counts.ravel(), axis=1).reshape(5, 6, n_samples)
        out = np.empty((3, 6, n_samples))  # position, velocity, acceleration per joint and sample
        tau = np.subtract(times, start, out=start)
        tjk = np.multiply(tau, jj, out=jj)
        np.add(aa, tjk, out=out[2])
        term = tjk / 2.0
        term += aa
        term *= tau
        np.add(vv, term, out=out[1])
        np.divide(aa, 2.0, out=term)
        term += tjk / 6.0
        term *= tau
        term += vv
        term *= tau
        np.add(pp, term, out=out[0])
        positions, velocities, accelerations = out[0].T, out[1].T, out[2].T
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
