"""The planner's inner loops, compiled with numba: waypoint checks, spline stretching, phase integration, sampling.

Why compiled: a 20-waypoint plan is arithmetic on 6×20 arrays and ~7 000 samples, where numpy's
per-call overhead (~1 µs a call, ~300 calls a plan) outweighed the arithmetic: the numpy version
took 0.65–0.90 ms a plan (median) on the 2-core VM, its p99 over the 1 ms goal whenever the VM ran
slow. The loops are the same algorithms written element by element (`planner.py`'s docstring
describes them); numba compiles them once per install and CPU (the machine code is cached beside
this file in ``__pycache__``, or under ``NUMBA_CACHE_DIR``; where neither is writable, once per
process) and the planning service calls ``TrajectoryPlanner.warm_up`` before it reports ready, so
no plan pays the compilation.

The tridiagonal system of the clamped spline is solved by the Thomas algorithm: it is strictly
diagonally dominant (2(h_{i-1} + h_i) against h_i + h_{i-1}), so elimination without pivoting is
stable and performs the operations LAPACK's dgtsv (which the numpy version called) performs on it.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from numba import njit

log = logging.getLogger("mimic.trajectory-planning")
_OPTIONS = dict(nogil=True, fastmath=False, error_model="numpy")


def _compiled(function):
    """``njit`` with the machine code cached on disk; where no cache folder is writable (a read-only
    install without a home, no NUMBA_CACHE_DIR) numba refuses to cache, and the kernel is compiled
    in each process instead (~4 s at the planner's warm-up), with a warning that says how to avoid it."""
    try:
        return njit(cache=True, **_OPTIONS)(function)
    except RuntimeError as exc:  # numba: "cannot cache function ...: no locator available for file ..."
        log.warning("planner kernel %s compiles in every process (%s); set NUMBA_CACHE_DIR to a writable folder "
                    "to compile it once", function.__name__, exc)
        return njit(cache=False, **_OPTIONS)(function)


@_compiled
def _knot_velocities(h: np.ndarray, delta: np.ndarray, v: np.ndarray, c: np.ndarray, r: np.ndarray) -> bool:
    """v[:, 1:-1] of the C² cubic spline through the knots, clamped to v[:, 0] and v[:, -1] = 0
    (de Boor's row i: h_i·v[i-1] + 2(h_{i-1} + h_i)·v[i] + h_{i-1}·v[i+1] = 3(h_i·δ_{i-1} + h_{i-1}·δ_i)).
    c and r are scratch (n,). False when a pivot vanishes (cannot happen for h > 0)."""
    n = h.shape[0]
    m = n - 1  # interior knots
    if m == 0:
        return True
    for k in range(delta.shape[0]):
        # forward sweep: c[i] the modified super-diagonal, r[i] the modified right-hand side
        for i in range(m):
            hl, hr = h[i], h[i + 1]
            rhs = 3.0 * (hr * delta[k, i] + hl * delta[k, i + 1])
            if i == 0:
                rhs -= hr * v[k, 0]
            b = 2.0 * (hl + hr)
            if i > 0:
                sub = hr  # coefficient of v[i-1] in row i
                b -= sub * c[i - 1]
                rhs -= sub * r[i - 1]
            if b == 0.0:
                return False
            c[i] = hl / b  # coefficient of v[i+1] in row i, divided by the pivot
            r[i] = rhs / b
        v[k, m] = r[m - 1]
        for i in range(m - 2, -1, -1):
            v[k, i + 1] = r[i] - c[i] * v[k, i + 2]
    return True


@_compiled
def spline_sections(d: np.ndarray, v_start: np.ndarray, inv_v: np.ndarray, inv_a: np.ndarray, inv_j: np.ndarray,
                    dt: float, min_section_s: float, iterations: int, power: float):
    """Stretch the clamped spline through knots with deltas d (6, n) until its interior sections are within
    the limits (1/limit per joint in inv_v, inv_a, inv_j). Returns (ok, h (n,), v (6, n+1), a (6, n), j (6, n)):
    section times in whole periods dt, knot velocities, each section's start acceleration and jerk; ok is
    False when `iterations` solves did not get there (or the system was singular)."""
    joints, n = d.shape
    h = np.empty(n)
    for i in range(n):
        worst = 0.0
        for k in range(joints):
            worst = max(worst, abs(d[k, i]) * inv_v[k])
        h[i] = max(worst, min_section_s)
    v = np.empty((joints, n + 1))
    a = np.empty((joints, n))
    j = np.empty((joints, n))
    delta = np.empty((joints, n))
    ratio = np.empty(n)
    c = np.empty(n)
    r = np.empty(n)
    for k in range(joints):
        v[k, 0] = v_start[k]
        v[k, n] = 0.0
    exponent = 1.0  # the first stretch by the ratio itself; then by ratio ** power
    inv_dt = 1.0 / dt
    for _ in range(iterations):
        for i in range(n):
            h[i] = math.ceil(h[i] * inv_dt - 1e-9) * dt
        for k in range(joints):
            for i in range(n):
                delta[k, i] = d[k, i] / h[i]
        if not _knot_velocities(h, delta, v, c, r):
            return False, h, v, a, j
        worst_interior = 0.0
        for i in range(n):
            hi = h[i]
            speed = 0.0
            accel = 0.0
            jerk = 0.0
            for k in range(joints):
                dl, m0, m1 = delta[k, i], v[k, i], v[k, i + 1]
                ai = (6.0 * dl - 4.0 * m0 - 2.0 * m1) / hi
                ae = (-6.0 * dl + 2.0 * m0 + 4.0 * m1) / hi
                ji = (-12.0 * dl + 6.0 * m0 + 6.0 * m1) / (hi * hi)
                a[k, i], j[k, i] = ai, ji
                # |v| peaks at an end, or at the vertex m0 − a²/(2j) when the acceleration changes sign
                vertex = m0 - ai * ai / (2.0 * ji) if ai * ae < 0.0 else m0
                s = max(abs(m0), abs(m1), abs(vertex)) * inv_v[k]
                speed = max(speed, s)
                accel = max(accel, max(abs(ai), abs(ae)) * inv_a[k])
                jerk = max(jerk, abs(ji) * inv_j[k])
            ratio[i] = max(speed, math.sqrt(accel), np.cbrt(jerk))
            if 0 < i < n - 1:
                worst_interior = max(worst_interior, ratio[i])
        if worst_interior <= 1.0:
            return True, h, v, a, j
        for i in range(n):
            h[i] *= max(ratio[i], 1.0) ** exponent
        exponent = power
    return False, h, v, a, j


@_compiled
def integrate_phases(t: np.ndarray, jk: np.ndarray, p0: np.ndarray, v0: np.ndarray, a0: np.ndarray,
                     starts: np.ndarray, lead: np.ndarray, table: np.ndarray, columns: np.ndarray) -> None:
    """Write m Ruckig sections' constant-jerk phases into the table (5, 6, W) as (start, p, v, a, j) per
    joint, section s in columns[s] … columns[s] + 6: phase durations t and jerks jk (7, 6, m), each
    section from the state p0, v0, a0 (6, m) at time starts[s] (+ lead[joint] for the first: its brake)."""
    phases, joints, m = t.shape
    for s in range(m):
        for k in range(joints):
            p, v, acc = p0[k, s], v0[k, s], a0[k, s]
            clock = starts[s] + (lead[k] if s == 0 else 0.0)
            for q in range(phases):
                col = columns[s] + q
                tq, jq = t[q, k, s], jk[q, k, s]
                table[0, k, col] = clock
                table[1, k, col] = p
                table[2, k, col] = v
                table[3, k, col] = acc
                table[4, k, col] = jq
                jt = jq * tq
                p += tq * (v + tq * (0.5 * acc + jt / 6.0))
                v += tq * (acc + 0.5 * jt)
                acc += jt
                clock += tq


@_compiled
def sample(table: np.ndarray, n_samples: int, dt: float, end: np.ndarray, out: np.ndarray, lowest: np.ndarray, highest: np.ndarray) -> None:
    """Evaluate the phase table (5, 6, W) on the grid k·dt, k < n_samples, into out (3, n_samples, 6)
    (position, velocity, acceleration); the last sample is `end` at rest. A sample belongs to the last
    phase starting at or before it (phase starts rounded up to samples, the first phase from sample 0).
    lowest and highest (6,) get each joint's extreme positions."""
    joints, width = table.shape[1], table.shape[2]
    for k in range(joints):
        w = 0
        lo, hi = np.inf, -np.inf
        next_first = n_samples
        if width > 1:
            next_first = min(math.ceil(table[0, k, 1] / dt - 1e-9), n_samples)
        for s in range(n_samples - 1):
            while s >= next_first:
                w += 1
                next_first = n_samples if w + 1 >= width else min(math.ceil(table[0, k, w + 1] / dt - 1e-9), n_samples)
            tau = s * dt - table[0, k, w]
            pp, vv, aa, jj = table[1, k, w], table[2, k, w], table[3, k, w], table[4, k, w]
            tjk = tau * jj
            out[2, s, k] = aa + tjk
            out[1, s, k] = vv + (tjk / 2.0 + aa) * tau
            q = pp + ((aa / 2.0 + tjk / 6.0) * tau + vv) * tau
            out[0, s, k] = q
            lo = min(lo, q)
            hi = max(hi, q)
        last = n_samples - 1
        out[0, last, k] = end[k]
        out[1, last, k] = 0.0
        out[2, last, k] = 0.0
        lowest[k] = min(lo, end[k])
        highest[k] = max(hi, end[k])


@_compiled
def check_path(w: np.ndarray, start: np.ndarray, lower: np.ndarray, upper: np.ndarray, continuous: np.ndarray,
               winding: float, max_start_step: float, max_step: float, points: np.ndarray, step: np.ndarray) -> bool:
    """The usual case of `validate.validated_path` in one pass: waypoints w (N, 6) within [lower, upper]
    (NaN fails), continuous joints unwrapped to within π of the waypoint before (the first: of `start`)
    and within ±winding, no step over its bound. Fills points (6, N + 1), joint-major: `start`, then the
    unwrapped waypoints, and step (N,) the largest joint change into each waypoint. False when any of it
    does not hold: the caller then runs the full checks, which name the fault (or fit the winding)."""
    n = w.shape[0]
    two_pi = 2.0 * np.pi
    for k in range(6):
        points[k, 0] = start[k]
    for i in range(n):
        step[i] = 0.0
    for k in range(6):
        lo, hi = lower[k], upper[k]
        previous = start[k]  # the unwrapped value before (continuous) or the raw one
        raw_previous = start[k]
        turned = 0.0  # the turns so far; added to start last, in numpy's order (same bits as unwrap_continuous)
        for i in range(n):
            x = w[i, k]
            if not (lo <= x <= hi):
                return False
            if continuous[k]:
                turn = np.mod(x - raw_previous + np.pi, two_pi) - np.pi  # in [-π, π)
                turned += turn
                value = turned + start[k]
                if abs(value) > winding:
                    return False
            else:
                value = x
            raw_previous = x
            points[k, i + 1] = value
            step[i] = max(step[i], abs(value - previous))
            previous = value
    if n > 0 and step[0] > max_start_step:
        return False
    for i in range(1, n):
        if step[i] > max_step:
            return False
    return True
